"""What the plot, the viewer and the video draw, computed once: bodies, sensors and UWB links of
a result on a common frame grid, with each range's residual against the solved sensors.

The estimate is shown in the truth's frame where the truth is given (shifted so that the first
person starts where the truth does, as `gipgraph eval` scores it); links are the ranges between
people (ranges to anchors are left out), each between the two solved sensor positions nearest its
time, with its residual |d - |a - b|| in the solve's between-person range sigmas.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass

import numpy as np

from gipgraph.geometry import nearest_index

OUTLIER_SIGMAS = 3.0  # a between-person range this far from the solved sensors carries < 1 % weight


@dataclass
class Links:
    """Between-person ranges: time, both ends (person index, sensor column), the solved points
    nearest that time, the measured distance and the residual in sigmas."""

    t: np.ndarray  # (K,)
    pa: np.ndarray  # (K,) int
    ja: np.ndarray
    pb: np.ndarray
    jb: np.ndarray
    a: np.ndarray  # (K, 3)
    b: np.ndarray  # (K, 3)
    d: np.ndarray  # (K,) measured
    residual: np.ndarray  # (K,) |d - |a - b|| / sigma

    @property
    def outlier(self) -> np.ndarray:
        return self.residual > OUTLIER_SIGMAS

    def pair(self, p: int, q: int, sensor: int) -> np.ndarray:
        """Mask of the ranges between person p's and person q's `sensor` (either way round)."""
        return (((self.pa == p) & (self.pb == q)) | ((self.pa == q) & (self.pb == p))) & \
            (self.ja == sensor) & (self.jb == sensor)


@dataclass
class SceneFrames:
    """A result resampled to one clock t (F,), per person (P): joints (P, F, 24, 3), sensors
    (P, F, 6, 3), the truth's joints where given, the root covariance (P, F, 3, 3) or None."""

    ids: list[str]
    t: np.ndarray
    joints: np.ndarray
    sensors: np.ndarray
    truth_joints: np.ndarray | None
    cov: np.ndarray | None
    links: Links | None
    link_frame: np.ndarray | None  # (K,) each link's frame on t
    shift: np.ndarray  # (3,) added to the estimate


def between_sigma(result) -> float:
    """The between-person range sigma the result was solved with (its stored config)."""
    from gipgraph.graph.config import SolverConfig

    try:
        return float(tomllib.loads(result.config)["between"]["sigma"])
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError):
        return SolverConfig().between.sigma


def range_links(result, session, shift: np.ndarray | None = None) -> Links:
    """Every between-person range of the session against the result's solved sensors (plus shift)."""
    from gipgraph.graph.ranges import resolve_ranges

    r = resolve_ranges(session, [p.id for p in result.people])
    keep = r.between
    t, pa, ja, pb, jb, d = r.t[keep], r.pa[keep], r.ja[keep], r.pb[keep], r.jb[keep], r.d[keep]
    a, b = np.empty((len(t), 3)), np.empty((len(t), 3))
    for k, person in enumerate(result.people):
        for end, who, col in ((a, pa, ja), (b, pb, jb)):
            mine = who == k
            end[mine] = person.sensors[nearest_index(person.t, t[mine]), col[mine]]
    if shift is not None:
        a, b = a + shift, b + shift
    residual = np.abs(d - np.linalg.norm(a - b, axis=1)) / between_sigma(result)
    return Links(t, pa, ja, pb, jb, a, b, d, residual)


def scene_frames(result, session=None, fps: float = 30.0, body=None) -> SceneFrames:
    """The result on a clock of `fps` over its first person's span (each person at its nearest frame)."""
    from gipgraph.body import load_body_model
    from gipgraph.metrics import on_clock, truth_tracks

    body = body or load_body_model()
    people = result.people
    t0, t1 = people[0].t[0], people[0].t[-1]
    t = np.arange(t0, t1 + 1e-9, 1.0 / fps)
    truth = None
    if session is not None and all(p.truth is not None for p in session.people):
        tracks = truth_tracks(session)
        truth = [on_clock(tracks[p.id], p.t) for p in people]
    shift = truth[0].trans[0] - people[0].trans[0] if truth else np.zeros(3)
    joints, sensors, truth_joints, covs = [], [], [], []
    for k, p in enumerate(people):
        i = nearest_index(p.t, t)
        joints.append(body.joints_np(p.pose[i], p.trans[i] + shift))
        sensors.append(p.sensors[i] + shift)
        if truth:
            truth_joints.append(body.joints_np(truth[k].pose[i], truth[k].trans[i]))
        covs.append(None if p.trans_cov is None else p.trans_cov[i])
    links = range_links(result, session, shift) if session is not None else None
    return SceneFrames([p.id for p in people], t, np.stack(joints), np.stack(sensors),
                       np.stack(truth_joints) if truth else None,
                       None if any(c is None for c in covs) else np.stack(covs), links,
                       None if links is None else nearest_index(t, links.t), shift)
