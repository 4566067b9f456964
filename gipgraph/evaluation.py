"""Result + truth -> tracks -> metrics -> tables: what `gipgraph eval`, the studies and the
notebooks report, computed in one place (the metrics themselves are gipgraph/metrics.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gipgraph.errors import SessionError
from gipgraph.metrics import Track, evaluate, tracks, truth_tracks

# (metric, column heading) of the tables `gipgraph eval` prints
METRIC_COLUMNS = [("sip_err_deg", "SIP°"), ("angle_err_deg", "ang°"), ("joint_err_cm", "joint"),
                  ("vertex_err_cm", "vert"), ("jitter_km_s3", "jitter"), ("trans_err_3m_cm", "T@3m"),
                  ("trans_err_6m_cm", "T@6m"), ("rel_rmse_cm", "rel_rmse"), ("rmse_cm", "rmse"),
                  ("mae_cm", "mae")]


def evaluate_result(result, truth, body=None, with_pose: bool = True) -> dict:
    """Metrics of a result (a `Result` or a result file's path) against the truth of a session
    (a `Session` or its path), as `gipgraph eval --json` writes them (shared/FORMATS.md).
    SessionError for a person of the result that has no truth in the session."""
    from gipgraph.body import load_body_model
    from gipgraph.constants import WORKING_FPS
    from gipgraph.geometry import clock_rate
    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session

    result = read_result(result) if isinstance(result, (str, Path)) else result
    truth = truth_tracks(read_session(truth) if isinstance(truth, (str, Path)) else truth)
    pred = tracks(result.people)
    missing = [pid for pid in pred if pid not in truth]
    if missing:
        raise SessionError(f"/people/{missing[0]}/truth", "missing: cannot evaluate this person")
    fps = clock_rate(result.people[0].t, WORKING_FPS)
    return evaluate(pred, truth, body or load_body_model(), fps, with_pose)


def evaluate_priors(priors, session, body) -> dict:
    """`evaluate`'s metrics of priors alone (the network's pose and integrated trans, before any
    fusion) against the session's truth."""
    from gipgraph.constants import WORKING_FPS
    from gipgraph.geometry import clock_rate

    return evaluate(tracks(priors), truth_tracks(session), body, clock_rate(priors[0].t, WORKING_FPS))


def online_rel_rmse_cm(online: list[np.ndarray], session) -> float:
    """The mean rel_rmse (cm) of what the tracker answered live (`Solution.online`: each frame's
    estimate when it arrived), on the frames where everybody had an answer (after the warm-up).
    People share the first person's clock here, as the replayed procedural sessions do."""
    ready = np.all([np.isfinite(o[:, 0]) for o in online], axis=0)
    blank = np.zeros((int(ready.sum()), 24, 3))  # poses are not scored here
    pred = {p.id: Track(p.t[ready], blank, o[ready]) for p, o in zip(session.people, online)}
    return evaluate(pred, truth_tracks(session), None, 0.0, with_pose=False)["mean"]["rel_rmse_cm"]


def calibration(err: np.ndarray, sigma: np.ndarray) -> tuple[float, float]:
    """Fractions of |error| inside 1 and 2 stated sigmas, per element (Gaussian: 0.683, 0.954)."""
    z = np.abs(err) / sigma
    return float(np.mean(z <= 1.0)), float(np.mean(z <= 2.0))


def prior_calibration(prior, person, body, cfg=None) -> dict[str, tuple[float, float]]:
    """How honest a prior's sigmas are, per axis: the fractions (inside 1, inside 2 sigma) of its
    sensor offsets' errors (sensor minus trans, world) against offset_sigma ("off"), and of its
    root displacements between the graph's keyframes (SolverConfig cfg, default the solver's)
    against the sigmas the graph gives them (`problem.motion_terms`: the per-frame sigmas, the
    persistent velocity error and the drift fraction; "vel"): what the graph is told, against
    what the person's truth says."""
    from gipgraph.graph.config import load_solver_config
    from gipgraph.graph.problem import make_keyframes, motion_terms

    cfg = cfg or load_solver_config()
    tr = person.truth
    idx = np.clip(np.searchsorted(tr.t, prior.t), 0, len(tr.t) - 1)
    trans = tr.trans[idx].astype(np.float64)
    st = body.forward_np(tr.pose[idx].astype(np.float64), trans, tr.betas.astype(np.float64), mesh=False)
    off_err = prior.sensor_offsets - (st.sensors - trans[:, None])  # (N, 6, 3)
    frames = make_keyframes([prior], cfg.keyframe_hz).frames[0]
    disp, sigma = motion_terms(prior, frames, cfg)
    return {"off": calibration(off_err, prior.offset_sigma[:, :, None]),
            "vel": calibration(disp - np.diff(trans[frames], axis=0), sigma[:, None])}


def metrics_table(metrics: dict, title: str) -> str:
    """`evaluate`'s metrics as `gipgraph eval` prints them: a row per person, their mean, and the
    Dist Err line."""
    from gipgraph.tables import table

    rows = [[pid] + [m.get(k) for k, _ in METRIC_COLUMNS] for pid, m in metrics["people"].items()]
    rows.append(["mean"] + [metrics["mean"].get(k) for k, _ in METRIC_COLUMNS])
    dist = metrics["mean"]["dist_err_cm"]
    dist_line = "Dist Err (cm): " + "  ".join(f"{s}s {dist[s]:.1f}" if dist[s] is not None else f"{s}s -" for s in dist)
    return f"{title}\n" + table(["person"] + [h for _, h in METRIC_COLUMNS], rows) + "\n" + dist_line
