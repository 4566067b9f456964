"""rel_rmse of procedural scenes under noise presets, per prior and fusion method (issue 12's
realistic-against-gipdb check).

    python scripts/noise_presets.py --seeds 20001-20010 --duration 20 --people 2 \
        --presets gipdb,realistic --priors oracle,network --methods graph,lbfgs

Each cell is `gipgraph simulate --scene P --duration D --seed S --noise PRESET`, `gipgraph solve
--prior PRIOR --method METHOD` and `gipgraph eval`; the table gives mean +- std over the seeds.
Method `live` is `--method isam2 --live` (network prior only: the network stepped as the
frames arrive). A preset may carry noise overrides after a colon: `realistic:imu.mount_rot_deg=0;uwb.radio_bias_m=0`;
`--set KEY=VALUE` (repeatable) sets a solver key for every solve (`--set pose.enabled=false`).
"""

from __future__ import annotations

import argparse


def seed_list(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi) + 1)) if hi else [int(s) for s in text.split(",")]


def main() -> None:
    from gipgraph.body import load_body_model
    from gipgraph.evaluation import evaluate_result
    from gipgraph.graph.config import load_solver_config
    from gipgraph.motion import generate_scene
    from gipgraph.pipeline import solve_session
    from gipgraph.runtime import configure_torch
    from gipgraph.studies import mean_std
    from gipgraph.synth import load_noise_spec, simulate_session
    from gipgraph.tables import table

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="30001-30003")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--people", type=int, default=2)
    ap.add_argument("--presets", default="gipdb,realistic")
    ap.add_argument("--priors", default="oracle,network")
    ap.add_argument("--methods", default="graph,lbfgs")
    ap.add_argument("--weights", default=None, help="network checkpoint (default: the shipped weights)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a solver key for every solve")
    args = ap.parse_args()
    configure_torch()
    body = load_body_model()
    cfg = load_solver_config(None, args.set)
    presets, priors, methods = args.presets.split(","), args.priors.split(","), args.methods.split(",")
    runs: dict[tuple[str, str, str], list[float]] = {}
    for seed in seed_list(args.seeds):
        motions = generate_scene(args.people, args.duration, seed, body=body)
        for preset in presets:
            session, _ = simulate_session(motions, load_noise_spec(preset), seed, body=body)
            for prior in priors:
                for method in methods:
                    live = method == "live"
                    result = solve_session(session, prior=prior, method="isam2" if live else method, config=cfg,
                                           covariance=False, weights=args.weights, live=live, body=body)
                    rel = evaluate_result(result, session, body)["mean"]["rel_rmse_cm"]
                    runs.setdefault((preset, prior, method), []).append(rel)
                    print(f"seed {seed} {preset} {prior} {method}: rel_rmse {rel:.2f} cm", flush=True)
    rows = [[preset, prior] + [mean_std(runs[(preset, prior, m)]) for m in methods] for preset in presets for prior in priors]
    print(table(["noise", "prior"] + [f"{m} rel_rmse cm" for m in methods], rows))


if __name__ == "__main__":
    main()
