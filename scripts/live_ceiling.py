"""Where the live pipeline loses against the batch: rel_rmse and angle error per scene of the
live pipeline and of four sets of priors, each into the offline tracker (`--method isam2`):

    python scripts/live_ceiling.py dev.pt kick+spin,crawl+kick,spin+crawl 30001,30002 gipdb
    python scripts/live_ceiling.py gipgraph/net/weights/default.pt proc 30001,30002,30003,30004 gipdb

Columns: `live` the live pipeline itself (`solve --method isam2 --live`); `live priors` what it
emitted (live network, live fit); `live raw + batch fit` the live network's poses without the
IMU bones (`pose.live_fit=false`, `pose.imu_bones=false`) fitted by the batch fit
(`pose_fit.fitted_priors`, the solver's `[pose]` settings); `... plain` the same fit without
the accelerations' term and torso; `offline` the offline pipeline (`--method isam2`).
WEIGHTS: a network checkpoint (scripts/pose_fit_dev.py's docstring has the development one);
SCENES: pairs of clips as pose_fit_dev.py makes them (12 s) or `proc` (procedural, 2 people x
20 s); SEEDS; NOISE: a preset, with overrides after a colon as in scripts/noise_presets.py.
"""

import dataclasses
import sys

from pose_fit_dev import motions

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.graph.config import load_solver_config
from gipgraph.metrics import mean_std
from gipgraph.motion import generate_scene
from gipgraph.pipeline import Method, make_result, solve, solve_live, solve_session
from gipgraph.pose_fit import fitted_priors
from gipgraph.runtime import configure_torch
from gipgraph.synth import load_noise_spec, simulate_session
from gipgraph.tables import Table


def main(weights: str, scenes: list[str], seeds: list[int], noise: str) -> None:
    configure_torch()
    body = load_body_model()
    cfg = load_solver_config()
    raw_cfg = load_solver_config(None, ["pose.live_fit=false", "pose.imu_bones=false"])
    plain = dataclasses.replace(cfg.pose, acc_sigma_m=0.0, torso_sigma_deg=0.0, iterations=60)
    runs: dict[str, list[tuple[float, float]]] = {}
    for seed in seeds:
        for scene in scenes:
            moving = generate_scene(2, 20.0, seed, body=body) if scene == "proc" else \
                motions(tuple(scene.split("+")), seed, body)
            session, _ = simulate_session(moving, load_noise_spec(noise), seed, body=body)
            scores = {}
            live, sol, _, _ = solve_live(session, body, cfg, weights, covariance=False)
            scores["live"] = evaluate_result(make_result(live, sol, Method.ISAM2, cfg, "network"), session, body)
            raw = solve_live(session, body, raw_cfg, weights, covariance=False)[0]
            for name, priors in (("live priors", live), ("live raw + batch fit", fitted_priors(raw, session, body, cfg.pose)),
                                 ("... plain", fitted_priors(raw, session, body, plain))):
                sol = solve(session, priors, Method.ISAM2, cfg, covariance=False)
                scores[name] = evaluate_result(make_result(priors, sol, Method.ISAM2, cfg, "network"), session, body)
            offline = solve_session(session, method="isam2", config=cfg, body=body, covariance=False, weights=weights)
            scores["offline"] = evaluate_result(offline, session, body)
            line = []
            for name, score in scores.items():
                mean = score["mean"]
                runs.setdefault(name, []).append((mean["rel_rmse_cm"], mean["angle_err_deg"]))
                line.append(f"{name} {mean['rel_rmse_cm']:.2f} cm {mean['angle_err_deg']:.2f} deg")
            print(seed, scene, " | ".join(line), flush=True)
    print("\n" + Table(["priors", "rel_rmse cm", "angle err deg"],
                       [[name, mean_std([r for r, _ in v]), mean_std([a for _, a in v])] for name, v in runs.items()]).text())


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2].split(","), [int(s) for s in sys.argv[3].split(",")], sys.argv[4])
