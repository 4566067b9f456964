"""The live pipeline (`solve --method isam2 --live`) on motion a development network never saw,
with and without the live pose fit: rel_rmse and angle error per scene, then mean +- std.

    python scripts/live_fit_dev.py dev.pt kick+spin,crawl+kick,spin+crawl 30001,30002 gipdb "|pose.live_fit=false"

WEIGHTS: a development network (scripts/pose_fit_dev.py's docstring has the recipe); SCENES:
pairs of clips as pose_fit_dev.py makes them (12 s) or `proc`; SEEDS; NOISE: a preset, with
overrides after a colon as in scripts/noise_presets.py; VARIANTS: '|'-separated, each a
';'-separated list of solver KEY=VALUE overrides ('' = the defaults).
"""

import sys
import time

from pose_fit_dev import motions

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.graph.config import load_solver_config
from gipgraph.metrics import mean_std
from gipgraph.pipeline import solve_session
from gipgraph.runtime import configure_torch
from gipgraph.synth import load_noise_spec, simulate_session
from gipgraph.tables import Table


def main(weights: str, scenes: list[str], seeds: list[int], noise: str, variants: list[str]) -> None:
    configure_torch()
    body = load_body_model()
    configs = {v: load_solver_config(None, [o for o in v.split(";") if o]) for v in variants}
    rel: dict[str, list[float]] = {v: [] for v in variants}
    angle: dict[str, list[float]] = {v: [] for v in variants}
    for seed in seeds:
        for scene in scenes:
            session, _ = simulate_session(motions(tuple(scene.split("+")), seed, body), load_noise_spec(noise), seed,
                                          body=body)
            line = []
            for v, cfg in configs.items():
                start = time.perf_counter()
                result = solve_session(session, method="isam2", live=True, config=cfg, body=body, covariance=False,
                                       weights=weights)
                mean = evaluate_result(result, session, body)["mean"]
                rel[v].append(mean["rel_rmse_cm"])
                angle[v].append(mean["angle_err_deg"])
                line.append(f"[{v}] {mean['rel_rmse_cm']:.2f} cm {mean['angle_err_deg']:.2f} deg "
                            f"({time.perf_counter() - start:.1f} s)")
            print(seed, scene, " | ".join(line), flush=True)
    print("\n" + Table(["variant", "rel_rmse cm", "angle err deg"],
                       [[f"[{v}]", mean_std(rel[v]), mean_std(angle[v])] for v in variants]).text())


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2].split(","), [int(s) for s in sys.argv[3].split(",")], sys.argv[4],
         sys.argv[5].split("|") if len(sys.argv) > 5 else [""])
