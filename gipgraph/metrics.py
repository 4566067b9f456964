"""Pose and translation metrics of PIP/UIP/GIP (definitions in shared/FORMATS.md).

Pure math on arrays: no files. Units: degrees, centimetres, km/s^3. A metric that cannot be
computed (no partner, sequence too short) is None.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from gipgraph.constants import IGNORED_JOINTS, SIP_JOINTS
from gipgraph.geometry import nearest_index
from gipgraph.rotations import aa_to_matrix, geodesic_deg, global_rotations

DIST_SECONDS = (4, 8, 12, 16, 20)
TRANS_WINDOWS_M = (3, 6)


@dataclass
class Track:
    """One person's motion on a clock: t (N,), pose (N, 24, 3) axis-angle, trans (N, 3)."""

    t: np.ndarray
    pose: np.ndarray
    trans: np.ndarray
    betas: np.ndarray = field(default_factory=lambda: np.zeros(10))


def tracks(people) -> dict[str, "Track"]:
    """Estimates as tracks by person id: anything with id, t, pose, trans (a result's people, priors)."""
    return {p.id: Track(p.t, p.pose, p.trans) for p in people}


def truth_tracks(session) -> dict[str, "Track"]:
    """The ground truth of every person of a session that has one, by person id."""
    return {p.id: Track(p.truth.t, p.truth.pose, p.truth.trans, p.truth.betas) for p in session.people
            if p.truth is not None}


def pose_errors(pose_p: np.ndarray, pose_t: np.ndarray, betas: np.ndarray, body, fps: float) -> dict[str, float]:
    """SIP/angle (deg), joint/vertex (cm), jitter (km/s^3), as PIP's evaluator computes them.

    Ignored joints (and so the root) get identity local rotations in both, bodies are posed at
    zero translation with the truth's shape, so positions are root-aligned.
    """
    from gipgraph.constants import SMPL_PARENTS

    def prepare(pose):
        pose = np.array(pose, dtype=np.float64)
        pose[:, list(IGNORED_JOINTS)] = 0.0
        return pose

    pp, pt = prepare(pose_p), prepare(pose_t)
    gp = global_rotations(aa_to_matrix(pp), SMPL_PARENTS)
    gt = global_rotations(aa_to_matrix(pt), SMPL_PARENTS)
    ang = geodesic_deg(gp, gt)  # (N, 24)
    sp, st = body.forward_np(pp, None, betas), body.forward_np(pt, None, betas)
    jp, jt = sp.joints - sp.joints[:, :1], st.joints - st.joints[:, :1]
    vp, vt = sp.vertices - sp.joints[:, :1], st.vertices - st.joints[:, :1]
    jerk = np.linalg.norm(jp[3:] - 3 * jp[2:-1] + 3 * jp[1:-2] - jp[:-3], axis=-1) * fps**3
    return {
        "sip_err_deg": float(ang[:, list(SIP_JOINTS)].mean()),
        "angle_err_deg": float(ang.mean()),
        "joint_err_cm": float(np.linalg.norm(jp - jt, axis=-1).mean() * 100),
        "vertex_err_cm": float(np.linalg.norm(vp - vt, axis=-1).mean() * 100),
        "jitter_km_s3": float(jerk.mean() / 1000) if len(jerk) else None,
    }


def trans_window_error(trans_p: np.ndarray, trans_t: np.ndarray, window_m: float) -> float | None:
    """PIP's Trans Err @ window_m (cm): displacement error over spans where the truth moved window_m.

    Each start frame s ends at the first frame e(s) by which the true root has travelled
    window_m; like PIP's sweep, each distinct end keeps only its earliest start. The error is
    scaled to exactly window_m of travel.
    """
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(trans_t, axis=0), axis=1))])
    ends = np.searchsorted(travelled, travelled + window_m, side="left")
    starts = np.arange(len(travelled))
    ok = ends < len(travelled)
    if not ok.any():
        return None
    starts, ends = starts[ok], ends[ok]
    _, first = np.unique(ends, return_index=True)  # PIP keeps one pair per end frame: the first start
    starts, ends = starts[first], ends[first]
    moved = travelled[ends] - travelled[starts]
    err = np.linalg.norm((trans_t[ends] - trans_t[starts]) - (trans_p[ends] - trans_p[starts]), axis=1)
    return float(np.mean(err / moved * window_m) * 100)


def _frame_at(track: Track, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of the frame of `track` nearest each time t, whether it lies within half a frame
    step of t): a person whose stream has a gap has no frame there."""
    idx = nearest_index(track.t, t, later_on_tie=True)
    step = float(np.median(np.diff(track.t))) if len(track.t) > 1 else np.inf
    return idx, np.abs(track.t[idx] - t) <= 0.5 * step + 1e-9


def dist_error_at(p1: Track, p2: Track, t1: Track, t2: Track, seconds: float) -> float | None:
    """|‖T1 − T2‖_pred − ‖T1 − T2‖_truth| (cm) at `seconds` after the first person's start (each
    track pairs with its own truth on its own clock); None if either has no frame then."""
    target = np.array([t1.t[0] + seconds])
    (i,), (ok1,) = _frame_at(t1, target)
    (j,), (ok2,) = _frame_at(t2, target)
    if not (ok1 and ok2):
        return None
    d_pred = np.linalg.norm(p1.trans[i] - p2.trans[j])
    d_true = np.linalg.norm(t1.trans[i] - t2.trans[j])
    return float(abs(d_pred - d_true) * 100)


def on_clock(track: Track, t: np.ndarray) -> Track:
    """The frames of `track` nearest to times t."""
    idx, _ = _frame_at(track, t)
    return Track(t, track.pose[idx], track.trans[idx], track.betas)


def mean_of(values) -> float | None:
    """Mean of the values that are not None (metrics that could not be computed); None if none are."""
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def mean_std(values) -> tuple[float | None, float | None]:
    """(mean, std) of the values that are not None; (None, None) if none are."""
    vals = [v for v in values if v is not None]
    return (float(np.mean(vals)), float(np.std(vals))) if vals else (None, None)


def evaluate(pred: dict[str, Track], truth: dict[str, Track], body, fps: float,
             with_pose: bool = True) -> dict:
    """Metrics per person and their mean, as `gipgraph eval --json` writes them."""
    ids = list(pred)
    missing = [i for i in ids if i not in truth]
    if missing:
        raise KeyError(f"no truth for person {missing[0]!r}")
    truth = {i: on_clock(truth[i], pred[i].t) for i in ids}
    first = ids[0]
    shift = truth[first].trans[0] - pred[first].trans[0]
    people = {}
    for i in ids:
        p, t = pred[i], truth[i]
        m = pose_errors(p.pose, t.pose, t.betas, body, fps) if with_pose else {}
        for w in TRANS_WINDOWS_M:
            m[f"trans_err_{w}m_cm"] = trans_window_error(p.trans, t.trans, w)
        err = np.linalg.norm(p.trans + shift - t.trans, axis=1)
        m["rmse_cm"], m["mae_cm"] = float(np.sqrt(np.mean(err**2)) * 100), float(err.mean() * 100)
        j, both = _frame_at(pred[first], p.t)  # the first person's frames at this person's times
        rel = ((p.trans - pred[first].trans[j]) - (t.trans - truth[first].trans[j]))[both]
        m["rel_rmse_cm"] = None if i == first or not len(rel) else float(np.sqrt(np.mean(np.sum(rel**2, axis=1))) * 100)
        m["dist_err_cm"] = {str(s): mean_of(dist_error_at(pred[a], pred[b], truth[a], truth[b], s)
                                          for a, b in combinations(ids, 2) if i in (a, b))
                            for s in DIST_SECONDS}
        people[i] = m
    keys = [k for k in people[first] if k != "dist_err_cm"]
    mean = {k: mean_of(people[i][k] for i in ids) for k in keys}
    mean["dist_err_cm"] = {str(s): mean_of(dist_error_at(pred[a], pred[b], truth[a], truth[b], s)
                                         for a, b in combinations(ids, 2)) for s in DIST_SECONDS}
    return {"people": people, "mean": mean}
