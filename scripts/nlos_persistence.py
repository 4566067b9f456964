"""How much the solver's range quantile owes to independent NLOS draws: the between-person NLOS
excess made persistent (`uwb.between.nlos_tau_s`, same mean), 2 people x 30 s, oracle prior,
batch graph, rel_rmse (cm) at the default range_quantile 0.35 and at the median.

    python scripts/nlos_persistence.py 20001 20002 ... 20010

Each cell is `gipgraph simulate --scene 2 --duration 30 --seed S --set uwb.between.nlos_tau_s=TAU`
then `gipgraph solve --prior oracle [--set range_quantile=0.5]` and `gipgraph eval`.
"""

import sys

from gipgraph.graph.config import load_solver_config
from gipgraph.studies import noise_sweep, sweep_table

CONDITIONS = {f"{tau:g}": [f"uwb.between.nlos_tau_s={tau}"] for tau in (0.0, 0.5, 2.0)}
SOLVERS = {f"quantile {q}": ("oracle", "graph", load_solver_config(None, [f"range_quantile={q}"])) for q in (0.35, 0.5)}

if __name__ == "__main__":
    runs = noise_sweep(CONDITIONS, SOLVERS, [int(s) for s in sys.argv[1:]])
    print(sweep_table(runs, "rel_rmse_cm", "nlos_tau_s"))
