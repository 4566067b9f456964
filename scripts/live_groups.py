"""The live pipeline on larger groups: `solve --method isam2 --live` (network prior) on procedural
scenes of N people in a room of 10 + N metres (the bench's kind of scene), one per seed. Prints
per seed the rel_rmse, the network's and the tracker's seconds and how often the warm-up was
solved again (`warmup_outlier_share`), then the mean +- std.

    python scripts/live_groups.py --people 8 --duration 30 --seeds 30001-30008 --noise realistic
    python scripts/live_groups.py --people 8 --seeds 30001-30004 --noise gipdb --set warmup_outlier_share=0

`--noise` takes a preset with overrides after a colon (`realistic:uwb.budget_hz=0`). Under
`realistic` the channel's 2640 ranges a second are shared by every sensor pair (8 people: 2.3 a
second each; docs/live.md, "Sparse same-person ranges"). Development seeds only: nothing here is
tuned on the evaluation seeds.
"""

import argparse

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.graph.config import load_solver_config
from gipgraph.motion import generate_scene
from gipgraph.pipeline import solve_session
from gipgraph.runtime import configure_memory, configure_torch
from gipgraph.synth import simulate_session
from gipgraph.synth.noise import load_noise_spec
from noise_presets import seed_list  # scripts/ is on the path when run as a script


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=8)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--seeds", default="30001-30004")
    ap.add_argument("--noise", default="realistic")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE")
    args = ap.parse_args()
    configure_torch()
    configure_memory()
    body = load_body_model()
    cfg = load_solver_config(None, args.overrides)
    rel = []
    for seed in seed_list(args.seeds):
        scene = generate_scene(args.people, args.duration, seed, room_m=10.0 + args.people, body=body)
        session, _ = simulate_session(scene, load_noise_spec(args.noise), seed, body=body)
        r = solve_session(session, prior="network", method="isam2", config=cfg, covariance=False, live=True, body=body)
        rel.append(evaluate_result(r, session, body, with_pose=False)["mean"]["rel_rmse_cm"])
        tm = r.timings
        print(f"seed {seed}: rel_rmse {rel[-1]:.2f} cm, network {tm['network_s']:.2f} s, graph {tm['graph_s']:.2f} s, "
              f"warm-up retries {tm.get('warmup_retries', 0):.0f}", flush=True)
    print(f"{args.people} people x {args.duration:g} s, {args.noise}: rel_rmse {np.mean(rel):.2f} +- {np.std(rel):.2f} cm")


if __name__ == "__main__":
    main()
