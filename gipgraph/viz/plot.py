"""`gipgraph plot`: one figure of a result, with its session's truth and ranges where given.

Panels: top down, every person's trajectory with 2-sigma ellipses of its marginal covariance
(every 2 s) and the truth dashed; the distance between each pair of people over time, with the
pair's raw pelvis-to-pelvis UWB ranges as dots, red crosses where a range lies more than 3 of the
solve's range sigmas off the solved sensors (what the robust kernel set aside); and, with truth, each person's error relative
to the first person (what rel_rmse averages) over time. The estimate is drawn in the truth's
frame (shifted so that the first person starts where the truth does), as `gipgraph eval` scores it.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np

from gipgraph.constants import SENSOR_NAMES
from gipgraph.geometry import frames_spanning

PELVIS = SENSOR_NAMES.index("pelvis")


def _ellipse(mean: np.ndarray, cov: np.ndarray, n_sigma: float = 2.0, points: int = 40) -> np.ndarray:
    """(points, 2) outline of the n_sigma ellipse of a 2-D Gaussian."""
    vals, vecs = np.linalg.eigh(cov)
    a = np.linspace(0, 2 * np.pi, points)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1) * n_sigma * np.sqrt(np.maximum(vals, 0.0))
    return mean + circle @ vecs.T


def plot_result(result, png: str | Path, session=None, every_s: float = 2.0) -> None:
    """Draw `result` (a Result) to png; `session` (a Session, optional) adds truth and ranges."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gipgraph.metrics import on_clock, truth_tracks

    people = result.people
    truth = None
    if session is not None and all(p.truth is not None for p in session.people):
        tracks = truth_tracks(session)
        truth = [on_clock(tracks[p.id], p.t).trans for p in people]
    shift = truth[0][0] - people[0].trans[0] if truth else np.zeros(3)
    panels = 3 if truth else 2
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 5))
    top, dist = axes[0], axes[1]
    for k, p in enumerate(people):
        c = f"C{k}"
        est = p.trans + shift
        top.plot(est[:, 0], est[:, 1], color=c, lw=1.5, label=f"{p.id} ({result.method})")
        if truth:
            top.plot(truth[k][:, 0], truth[k][:, 1], color=c, lw=1, ls="--", label=f"{p.id} truth")
        if p.trans_cov is not None and len(p.t) > 1:
            for i in range(0, len(p.t), frames_spanning(p.t, every_s)):
                e = _ellipse(est[i, :2], p.trans_cov[i, :2, :2])
                top.plot(e[:, 0], e[:, 1], color=c, lw=0.6, alpha=0.6)
    top.set_title(f"top down (--prior {result.prior}; ellipses: 2 sigma)")
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.legend(fontsize=7)
    if session is not None:
        from gipgraph.viz.scene import OUTLIER_SIGMAS, range_links

        links = range_links(result, session)
    for n, (a, b) in enumerate(combinations(range(len(people)), 2)):
        c = f"C{n}"
        pa, pb = people[a], people[b]
        m = min(len(pa.t), len(pb.t))
        dist.plot(pa.t[:m], np.linalg.norm(pa.trans[:m] - pb.trans[:m], axis=1), color=c, lw=1.5,
                  label=f"{pa.id}-{pb.id} estimate")
        if truth:
            dist.plot(pa.t[:m], np.linalg.norm(truth[a][:m] - truth[b][:m], axis=1), color=c, lw=1, ls="--",
                      label=f"{pa.id}-{pb.id} truth")
        if session is not None:
            pair = links.pair(a, b, PELVIS)
            fits, off = pair & ~links.outlier, pair & links.outlier
            dist.plot(links.t[fits], links.d[fits], ".", color=c, ms=1.5, alpha=0.4,
                      label=f"{pa.id}-{pb.id} UWB pelvis-pelvis")
            dist.plot(links.t[off], links.d[off], "x", color="red", ms=3, alpha=0.7,
                      label=f"{pa.id}-{pb.id} UWB > {OUTLIER_SIGMAS:g} sigma off the solve ({off.sum()})")
    dist.set_title("distance between people")
    dist.set_xlabel("t (s)")
    dist.set_ylabel("m")
    dist.legend(fontsize=7)
    if truth:
        err = axes[2]
        for k in range(1, len(people)):
            m = min(len(people[k].t), len(people[0].t))
            rel = (people[k].trans[:m] - people[0].trans[:m]) - (truth[k][:m] - truth[0][:m])
            err.plot(people[k].t[:m], 100 * np.linalg.norm(rel, axis=1), color=f"C{k}",
                     label=f"{people[k].id} against {people[0].id}")
        err.set_title("error relative to the first person")
        err.set_xlabel("t (s)")
        err.set_ylabel("cm")
        err.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=80, format="png")
    plt.close(fig)
