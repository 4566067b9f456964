"""The paper's Table 3 on our data, with and without a shared UWB channel: persons 1 and 2 of one
scene as more people join (the first n of 6), every pair ranging at 40 Hz or the whole channel
held to a budget (`uwb.budget_hz`, a TDMA round robin: 2000 ranges/s shared by all pairs).
15 s scenes, gipdb, oracle prior, batch graph; rel_rmse of person 2 against person 1 (cm).

    python scripts/group_size.py 20001 20002 ... 20010

Each cell is `gipgraph simulate` of the first n people of `generate_scene(6, 15, S)` with
`--set uwb.budget_hz=B`, then `gipgraph solve --prior oracle` and `gipgraph eval`.
"""

import sys

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.motion import generate_scene
from gipgraph.pipeline import solve_session
from gipgraph.synth import load_noise, simulate_session

COUNTS = (2, 4, 6)
BUDGETS = (0.0, 2000.0)


def main(seeds: list[int]) -> None:
    body = load_body_model()
    rel = {(n, b): [] for n in COUNTS for b in BUDGETS}
    for seed in seeds:
        motions = generate_scene(max(COUNTS), 15.0, seed, room_m=14.0, body=body)
        for n in COUNTS:
            for b in BUDGETS:
                session, _ = simulate_session(motions[:n], load_noise("gipdb", [f"uwb.budget_hz={b}"]), seed, body=body)
                res = solve_session(session, prior="oracle", covariance=False, body=body)
                people = evaluate_result(res, session, body, with_pose=False)["people"]
                rel[(n, b)].append(people[session.people[1].id]["rel_rmse_cm"])
        print(seed, " ".join(f"{v[-1]:.2f}" for v in rel.values()), flush=True)
    print("people  " + "  ".join(f"{'every pair 40 Hz' if b == 0 else f'budget {b:g}/s':>16s}" for b in BUDGETS))
    for n in COUNTS:
        print(f"{n:<6d}  " + "  ".join(f"{np.mean(rel[(n, b)]):7.2f} +- {np.std(rel[(n, b)]):5.2f}" for b in BUDGETS))


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]])
