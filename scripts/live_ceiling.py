"""Where the live pipeline loses against the batch: rel_rmse and angle error per scene of the
live pipeline and of four sets of priors, each into the offline tracker (`--method isam2`):

    python scripts/live_ceiling.py dev.pt kick+spin,crawl+kick,spin+crawl 30001,30002 gipdb
    python scripts/live_ceiling.py gipgraph/net/weights/default.pt proc 30001,30002,30003,30004 gipdb

Columns: `live` the live pipeline itself (`solve --method isam2 --live`); `live priors` what it
emitted (live network, live fit); `live raw + batch fit` the live network's poses without the
IMU bones (`pose.live_fit=false`, `pose.imu_bones=false`) fitted by the batch fit
(`pose_fit.fitted_priors`, the solver's `[pose]` settings); `... plain` the same fit without
the accelerations' term and torso; `... lag fit` the batch fit run as a fixed lag would run it
(`lag_fit`: each hop of 10 frames fitted with BEFORE frames before it and AFTER after it, the
optional fifth argument BEFORE,AFTER, default 45,16); `offline` the offline pipeline (`--method
isam2`).
WEIGHTS: a network checkpoint (scripts/pose_fit_dev.py's docstring has the development one);
SCENES: pairs of clips as pose_fit_dev.py makes them (12 s) or `proc` (procedural, 2 people x
20 s); SEEDS; NOISE: a preset, with overrides after a colon as in scripts/noise_presets.py. The
fitted priors go into `pipeline.solve` on the session as recorded, without the offline clock
estimate (`synchronised_priors`), so compare them under a preset whose clocks agree (gipdb):
under realistic's only the `live` and `offline` columns have their clocks handled.
"""

import dataclasses
import sys

import numpy as np

from pose_fit_dev import motions

from gipgraph.body import load_body_model
from gipgraph.constants import SMPL_PARENTS
from gipgraph.evaluation import evaluate_result
from gipgraph.graph.config import load_solver_config
from gipgraph.metrics import mean_std
from gipgraph.motion import generate_scene
from gipgraph.pipeline import Method, make_result, solve, solve_live, solve_session
from gipgraph.pose_fit import (fit_joints, fitted_corrections, fitted_priors, shape_basis, to_local, torso_shares,
                               with_imu_bones, with_pose)
from gipgraph.rotations import aa_to_matrix, global_rotations, matrix_to_aa, quat_to_matrix
from gipgraph.runtime import configure_torch
from gipgraph.synth import load_noise_spec, simulate_session
from gipgraph.tables import Table


HOP = 10  # LivePriors' default


def lag_fit(prior, person, own, shape, cfg, body, before: int, after: int):
    """The prior with its raw pose (no IMU bones) fitted as a fixed lag would fit it: the shape
    from the first 2 s (`fit_joints` with a free shape), then each hop refitted with `before`
    frames before it and `after` after (those frames dropped again; the random walk from the
    frame before the span as it was emitted), the torso's gate as the batch fit takes it (its
one-second mean reaches half a second past a frame: 20 frames further than the lag)."""
    ori = quat_to_matrix(np.asarray(person.ori, dtype=np.float64))
    raw, t = aa_to_matrix(np.asarray(prior.pose, dtype=np.float64)), prior.t
    acc, rt = np.asarray(person.acc), np.asarray(own[0])
    gate = torso_shares(raw, ori, t, cfg)
    guess = global_rotations(with_imu_bones(raw, ori), SMPL_PARENTS)

    def span(lo, hi):  # the rows, accelerations and gate of frames lo .. hi - 1
        rows = (rt >= t[lo]) & (rt <= t[hi - 1])
        return dict(ranges=tuple(np.asarray(x)[rows] for x in own), acc=acc[lo:hi],
                    torso_scale=None if gate is None else gate[lo:hi])

    first = int(np.searchsorted(t, t[0] + 2.0))
    one = span(0, first)
    betas = fit_joints(guess[:first], t[:first], one.pop("ranges"), shape, cfg, **one)[1]
    out, corrections = guess.copy(), [None] * len(t)
    for a in range(0, len(t), HOP):
        lo, hi, b = max(0, a - before), min(len(t), a + HOP + after), min(a + HOP, len(t))
        walk = None if lo == 0 else (corrections[lo - 1], float(t[lo - 1]))
        part = span(lo, hi)
        out[a:b] = fit_joints(guess[lo:hi], t[lo:hi], part.pop("ranges"), shape, cfg, betas=betas, walk_from=walk,
                              **part)[0][a - lo:b - lo]
        corrections[a:b] = fitted_corrections(guess[a:b], out[a:b], cfg.torso_sigma_deg > 0)
    return with_pose(prior, matrix_to_aa(to_local(out)), body, sensor_offsets=shape.sensors(out, betas),
                     offset_sigma=prior.offset_sigma * cfg.fitted_offset_sigma)


def main(weights: str, scenes: list[str], seeds: list[int], noise: str, before: int = 45, after: int = 16) -> None:
    configure_torch()
    body = load_body_model()
    shape = shape_basis(body)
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
            lagged = [lag_fit(prior, person, own, shape, cfg.pose, body, before, after)
                      for prior, person, own in zip(raw, session.people, session.own_ranges())]
            batch = fitted_priors(raw, session, body, cfg.pose)
            for name, priors in (("live priors", live), ("live raw + batch fit", batch),
                                 ("... plain", fitted_priors(raw, session, body, plain)), ("... lag fit", lagged)):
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
    rows = [[name, mean_std([r for r, _ in v]), mean_std([a for _, a in v])] for name, v in runs.items()]
    print("\n" + Table(["priors", "rel_rmse cm", "angle err deg"], rows).text())


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2].split(","), [int(s) for s in sys.argv[3].split(",")], sys.argv[4],
         *(int(x) for x in (sys.argv[5] if len(sys.argv) > 5 else "45,16").split(",")))
