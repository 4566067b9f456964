"""How much the solver's range quantile owes to independent NLOS draws: the between-person NLOS
excess made persistent (`uwb.between.nlos_tau_s`, same mean), 2 people x 30 s, oracle prior,
batch graph, rel_rmse (cm) at the default range_quantile 0.35 and at the median.

    python scripts/nlos_persistence.py 20001 20002 ... 20010

Each cell is `gipgraph simulate --scene 2 --duration 30 --seed S --set uwb.between.nlos_tau_s=TAU`
then `gipgraph solve --prior oracle [--set range_quantile=0.5]` and `gipgraph eval`.
"""

import sys

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.graph.config import load_solver_config
from gipgraph.motion import generate_scene
from gipgraph.pipeline import solve_session
from gipgraph.synth import load_noise, simulate_session

TAUS = (0.0, 0.5, 2.0)
QUANTILES = (0.35, 0.5)


def main(seeds: list[int]) -> None:
    body = load_body_model()
    cfgs = {q: load_solver_config(None, [f"range_quantile={q}"]) for q in QUANTILES}
    rel = {(tau, q): [] for tau in TAUS for q in QUANTILES}
    for seed in seeds:
        motions = generate_scene(2, 30.0, seed, body=body)
        for tau in TAUS:
            session, _ = simulate_session(motions, load_noise("gipdb", [f"uwb.between.nlos_tau_s={tau}"]), seed, body=body)
            for q, cfg in cfgs.items():
                res = solve_session(session, prior="oracle", config=cfg, covariance=False, body=body)
                rel[(tau, q)].append(evaluate_result(res, session, body, with_pose=False)["mean"]["rel_rmse_cm"])
        print(seed, " ".join(f"{v[-1]:.2f}" for v in rel.values()), flush=True)
    print("nlos_tau_s  " + "  ".join(f"quantile {q:<4}" for q in QUANTILES))
    for tau in TAUS:
        print(f"{tau:<10g}  " + "  ".join(f"{np.mean(rel[(tau, q)]):5.2f} +- {np.std(rel[(tau, q)]):4.2f}" for q in QUANTILES))


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]])
