"""gipgraph: multi-person motion capture from body-worn IMUs and UWB ranges, fused in a factor graph.

`from gipgraph import GroupTracker, PriorFrame` for live tracking (gipgraph.graph.tracker, gipgraph.priors);
imported on first use, so `import gipgraph` stays light.
"""

__version__ = "0.1.0"

_LAZY = {"GroupTracker": "gipgraph.graph.tracker", "PriorFrame": "gipgraph.priors"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gipgraph' has no attribute {name!r}")
