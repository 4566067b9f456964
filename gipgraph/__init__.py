"""gipgraph: multi-person motion capture from body-worn IMUs and UWB ranges, fused in a factor graph.

The Python API, for notebooks and scripts (each name is imported on first use, so `import
gipgraph` stays light):

- `solve_session(session_or_path, people=None, prior="network", method="graph", config=None)
  -> Result` (gipgraph.pipeline) and `evaluate(result, truth) -> dict` (gipgraph.evaluation);
- `read_session`, `write_session` (gipgraph.io.session), `read_result`, `write_result`, `Result`
  (gipgraph.io.result);
- `GroupTracker` for live tracking (gipgraph.graph.tracker), fed `PriorFrame`s (gipgraph.priors)
  or by `LivePriors` (gipgraph.net.live);
- `SolverConfig`, `load_solver_config` (gipgraph.graph.config), `PersonPrior` (gipgraph.priors).
"""

__version__ = "0.1.0"

_LAZY = {
    "solve_session": ("gipgraph.pipeline", "solve_session"),
    "evaluate": ("gipgraph.evaluation", "evaluate_result"),
    "read_session": ("gipgraph.io.session", "read_session"),
    "write_session": ("gipgraph.io.session", "write_session"),
    "read_result": ("gipgraph.io.result", "read_result"),
    "write_result": ("gipgraph.io.result", "write_result"),
    "Result": ("gipgraph.io.result", "Result"),
    "GroupTracker": ("gipgraph.graph.tracker", "GroupTracker"),
    "LivePriors": ("gipgraph.net.live", "LivePriors"),
    "PriorFrame": ("gipgraph.priors", "PriorFrame"),
    "PersonPrior": ("gipgraph.priors", "PersonPrior"),
    "SolverConfig": ("gipgraph.graph.config", "SolverConfig"),
    "load_solver_config": ("gipgraph.graph.config", "load_solver_config"),
}
__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'gipgraph' has no attribute {name!r}")


def __dir__():
    return __all__
