"""Check each person's prior against the ranges: per-window noise scales from residuals.

A prior that is wrong where its sigmas say it is right (a network far from its training data,
an inertial velocity that drifts faster than it claims) makes the graph trust it over the
ranges, which then look like outliers. After a solve, the prior factors' whitened residuals
tell how far off each person's prior was in each window of `window_s`: with chi2 the mean
squared whitened residual per degree of freedom of that person's offset priors (or
displacement priors) in the window, the window's sigmas are scaled by

    scale = clip(sqrt(chi2), 1, max_scale)    where chi2 fails a chi-square test at `significance`
                                              and sqrt(chi2) >= min_scale

(variance component estimation, one component per person, window and prior kind), and the
problem is solved again with the scaled sigmas, up to `rounds` times (fewer once a round asks
for the scales the last solve already used: graph/solve.local_solve). Honest sigmas give chi2
near or below 1 (residuals at the solution are smaller than the errors) and pass the test, so a
right prior keeps its weight and costs no re-solve; only a prior the ranges contradict loses it.
Scales never go below 1: the check only ever trusts a prior less than it says.
"""

from __future__ import annotations

import gtsam
import numpy as np

from gipgraph.graph import keys
from gipgraph.graph.config import PriorCheckConfig


def _window_scale(chi2: np.ndarray, dof: np.ndarray, window: np.ndarray, n_windows: int,
                  check: PriorCheckConfig) -> np.ndarray:
    """Per window: clip(sqrt(sum chi2 / sum dof), 1, max_scale) where that chi2 exceeds its
    `significance` quantile for the window's degrees of freedom (a prior as good as it says
    passes this test in all but 1 - significance of its windows) and the scale reaches
    min_scale, else 1."""
    from scipy.special import gammaincinv  # chi2.ppf(q, k) = 2 gammaincinv(k / 2, q); scipy.stats takes 3 s to import

    num = np.bincount(window, weights=chi2, minlength=n_windows)
    den = np.bincount(window, weights=dof, minlength=n_windows)
    ratio = np.where(den > 0, num / np.maximum(den, 1e-12), 1.0)
    limit = np.where(den > 0, 2.0 * gammaincinv(np.maximum(den, 1.0) / 2.0, check.significance) / np.maximum(den, 1.0),
                     np.inf)
    scale = np.sqrt(ratio)
    return np.where((ratio > limit) & (scale >= check.min_scale), np.clip(scale, 1.0, check.max_scale), 1.0)


def prior_scales(priors, problem, result: gtsam.Values, motion_sigmas,
                 check: PriorCheckConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per person: (offset scale (K,), displacement scale (K,)) at each keyframe, from the
    residuals of that person's prior factors at `result`.

    motion_sigmas(prior, frames) -> (displacements (K-1, 3), sigmas (K-1,)): the displacement
    priors exactly as the problem holds them (problem.motion_terms).
    """
    kf = problem.keyframes
    n_k = len(kf.t)
    dt = (kf.t[1] - kf.t[0]) if n_k > 1 else 1.0
    window = (np.arange(n_k) * dt / check.window_s).astype(np.int64)
    n_w = int(window.max()) + 1
    needed = problem.sensor_points  # (M, 3) person, keyframe, sensor
    out = []
    for p, prior in enumerate(priors):
        f = kf.frames[p]
        roots = keys.points_at(result, [keys.root(p, k) for k in range(n_k)])  # (K, 3)
        mine = needed[needed[:, 0] == p]
        sens = keys.points_at(result, [keys.sensor(p, int(k), int(j)) for _, k, j in mine]).reshape(-1, 3)  # (m, 3)
        off = prior.sensor_offsets[f[mine[:, 1]], mine[:, 2]]  # (m, 3)
        sig = prior.offset_sigma[f[mine[:, 1]], mine[:, 2]]  # (m,)
        chi_off = np.sum((sens - roots[mine[:, 1]] - off) ** 2, axis=1) / sig**2
        off_scale = _window_scale(chi_off, np.full(len(mine), 3.0), window[mine[:, 1]], n_w, check)
        disp, dsig = motion_sigmas(prior, f)
        chi_disp = np.sum((np.diff(roots, axis=0) - disp) ** 2, axis=1) / dsig**2
        disp_scale = _window_scale(chi_disp, np.full(len(disp), 3.0), window[1:], n_w, check)
        out.append((off_scale[window], disp_scale[window]))
    return out

