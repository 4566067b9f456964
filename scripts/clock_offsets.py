"""What unsynchronised device clocks do: each person's IMU stamps its frames with its own offset
(`imu.clock_offset_s`, std per person) against the UWB clock. 2 people x 30 s, gipdb, batch graph,
oracle and network prior, rel_rmse (cm) on the true clock of the truth.

    python scripts/clock_offsets.py 20001 20002 ... 20010

Each cell is `gipgraph simulate --scene 2 --duration 30 --seed S --set imu.clock_offset_s=X`, then
`gipgraph solve [--prior oracle]` and `gipgraph eval`.
"""

import sys

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.motion import generate_scene
from gipgraph.pipeline import solve_session
from gipgraph.synth import load_noise, simulate_session

OFFSETS = (0.0, 0.02, 0.05, 0.1)
PRIORS = ("oracle", "network")


def main(seeds: list[int]) -> None:
    body = load_body_model()
    rel = {(o, p): [] for o in OFFSETS for p in PRIORS}
    for seed in seeds:
        motions = generate_scene(2, 30.0, seed, body=body)
        for offset in OFFSETS:
            session, _ = simulate_session(motions, load_noise("gipdb", [f"imu.clock_offset_s={offset}"]), seed, body=body)
            for prior in PRIORS:
                res = solve_session(session, prior=prior, covariance=False, body=body)
                rel[(offset, prior)].append(evaluate_result(res, session, body, with_pose=False)["mean"]["rel_rmse_cm"])
        print(seed, " ".join(f"{v[-1]:.2f}" for v in rel.values()), flush=True)
    print("clock_offset_s  " + "  ".join(f"{p:>14s}" for p in PRIORS))
    for o in OFFSETS:
        print(f"{o:<14g}  " + "  ".join(f"{np.mean(rel[(o, p)]):6.2f} +- {np.std(rel[(o, p)]):4.2f}" for p in PRIORS))


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]])
