"""Check each person's prior against the ranges: per-window noise scales from residuals.

A prior that is wrong where its sigmas say it is right (a network far from its training data,
an inertial velocity that drifts faster than it claims) makes the graph trust it over the
ranges, which then look like outliers. After a solve, the prior factors' whitened residuals
tell how far off each person's prior was in each window of `window_s`: with chi2 the sum of
squared whitened residuals (against the prior's own sigmas) of that person's offset priors (or
displacement priors) in the window, divided by their redundancy, the window's sigmas are scaled by

    scale = clip(sqrt(chi2), 1, max_scale)    where chi2 fails a chi-square test at `significance`
                                              and sqrt(chi2) >= min_scale

(variance component estimation, one component per person, window and prior kind), and the
problem is solved again with the scaled sigmas, up to `rounds` times (fewer once the scales
settle: graph/solve.local_solve). A window that the last solve rescaled takes its new estimate
whether or not it passes the test: the test and min_scale decide whether a prior is worth a
re-solve, not where a re-solve's estimate may land (a window at 1.6 whose estimate falls to
1.4 goes to 1.4, not back to 1, and the rounds settle).

A prior's redundancy is the part of its degrees of freedom that the solution does not take
from it: a residual at the solution is smaller than the prior's error by what the solution
followed the prior. For a displacement prior with sigma s (as the solve
weighted it) it is 3 - tr Cov(r_k+1 - r_k) / s^2, from the roots' covariance under the stage
that gave the residuals (graph/covariance.root_moments); without it (`redundancy` off, or a
singular system) and for the offset priors, whose sensor points many ranges hold, it is taken as
3. Dividing by 3 where the solution took much of a prior underestimates the scale, and the
rounds then creep towards theirs. A person with a velocity-bias state (`vel_bias_tau_s`) has
each step's residual net of dt times the solved bias; its redundancy still counts the roots'
covariance only. Honest sigmas give chi2 near 1 and pass the test, so a right
prior keeps its weight and costs no re-solve; only a prior the ranges contradict loses it.
Scales never go below 1: the check only ever trusts a prior less than it says.
"""

from __future__ import annotations

import gtsam
import numpy as np

from gipgraph.graph import keys
from gipgraph.graph.config import PriorCheckConfig
from gipgraph.graph.schur import Estimate


def _window_scale(chi2: np.ndarray, dof: np.ndarray, window: np.ndarray, n_windows: int,
                  check: PriorCheckConfig, rescaled: np.ndarray | None = None) -> np.ndarray:
    """Per window: clip(sqrt(sum chi2 / sum dof), 1, max_scale) where that chi2 exceeds its
    `significance` quantile for the window's degrees of freedom (a prior as good as it says
    passes this test in all but 1 - significance of its windows) and the scale reaches
    min_scale, or where `rescaled` (n_windows,) says the last solve rescaled it; else 1."""
    from scipy.special import gammaincinv  # chi2.ppf(q, k) = 2 gammaincinv(k / 2, q); scipy.stats takes 3 s to import

    num = np.bincount(window, weights=chi2, minlength=n_windows)
    den = np.bincount(window, weights=dof, minlength=n_windows)
    testable = den >= 1.0  # less than one degree of freedom in a window: the ranges cannot tell
    ratio = np.where(testable, num / np.maximum(den, 1.0), 1.0)
    limit = np.where(testable, 2.0 * gammaincinv(np.maximum(den, 1.0) / 2.0, check.significance) / np.maximum(den, 1.0),
                     np.inf)
    scale = np.sqrt(ratio)
    test = (ratio > limit) & (scale >= check.min_scale)
    if rescaled is not None:  # a window the last solve rescaled takes its estimate, test or not
        test |= rescaled & testable
    return np.where(test, np.clip(scale, 1.0, check.max_scale), 1.0)


def displacement_redundancy(cov: np.ndarray, following: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """(K-1,) redundancy of each displacement prior r_k+1 - r_k with (isotropic) sigma (K-1,) as
    the solve weighted it: 3 - tr(Cov(r_k+1 - r_k)) / sigma^2, from the roots' covariance
    cov (K, 3, 3) and following (K-1, 3, 3) = Cov(r_k, r_k+1). 3 where the ranges fix both roots,
    0 where the prior alone sets the step."""
    trace = np.trace(cov[1:], axis1=1, axis2=2) + np.trace(cov[:-1], axis1=1, axis2=2) \
        - 2.0 * np.trace(following, axis1=1, axis2=2)
    return np.clip(3.0 - trace / sigma**2, 0.0, 3.0)


def prior_scales(priors, problem, result: "gtsam.Values | Estimate", motion_sigmas, check: PriorCheckConfig,
                 moments=None, used=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per person: (offset scale (K,), displacement scale (K,)) at each keyframe, from the
    residuals of that person's prior factors at `result`.

    motion_sigmas(prior, frames) -> (displacements (K-1, 3), sigmas (K-1,)): the displacement
    priors exactly as the problem holds them (problem.motion_terms). moments: per person the
    roots' (Cov(r_k) (K, 3, 3), Cov(r_k, r_k+1) (K-1, 3, 3)) at `result` under the stage that
    gave it, or None; with them a window's displacement chi2 is measured against the priors'
    redundancy (`displacement_redundancy`) instead of 3 per prior. used: the scales the problem
    was built with (None: all 1).
    """
    kf = problem.keyframes
    n_k = len(kf.t)
    dt = (kf.t[1] - kf.t[0]) if n_k > 1 else 1.0
    window = (np.arange(n_k) * dt / check.window_s).astype(np.int64)
    n_w = int(window.max()) + 1
    needed = problem.sensor_points  # (M, 3) person, keyframe, sensor
    rest = result.rest if isinstance(result, Estimate) else result
    all_sensors = problem.sensors_at(result)  # (M, 3), in the order of `needed`
    all_roots = keys.points_at(rest, problem.root_keys().ravel()).reshape(len(priors), n_k, 3)
    out = []
    for p, prior in enumerate(priors):
        f = kf.frames[p]
        roots = all_roots[p]  # (K, 3)
        is_mine = needed[:, 0] == p
        mine, sens = needed[is_mine], all_sensors[is_mine]  # (m, 3) each
        off = prior.sensor_offsets[f[mine[:, 1]], mine[:, 2]]  # (m, 3)
        sig = prior.offset_sigma[f[mine[:, 1]], mine[:, 2]]  # (m,)
        chi_off = np.sum((sens - roots[mine[:, 1]] - off) ** 2, axis=1) / sig**2
        before = (None, None)  # the windows that the last solve rescaled, per prior kind
        if used is not None:
            before = tuple(np.bincount(window, weights=u - 1.0, minlength=n_w) > 0 for u in used[p])
        off_scale = _window_scale(chi_off, np.full(len(mine), 3.0), window[mine[:, 1]], n_w, check, before[0])
        disp, dsig = motion_sigmas(prior, f)
        step = np.diff(roots, axis=0) - disp
        if rest.exists(keys.velocity_bias(p, 0)):  # the step carries the bias at its start (problem._add_motion)
            bias = keys.points_at(rest, [keys.velocity_bias(p, k) for k in range(n_k - 1)])
            step -= np.diff(kf.t)[:, None] * bias
        chi_disp = np.sum(step**2, axis=1) / dsig**2
        dof = np.full(len(disp), 3.0)
        if moments is not None:
            dof = displacement_redundancy(*moments[p], dsig * (1.0 if used is None else used[p][1][1:]))
        disp_scale = _window_scale(chi_disp, dof, window[1:], n_w, check, before[1])
        out.append((off_scale[window], disp_scale[window]))
    return out

