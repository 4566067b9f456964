"""Global search for the unknown start offsets of every person relative to the first.

Each person's prior lives in its own frame (starting at 0). The offset x of person p (its
frame's origin in the shared frame) is scored by the robust between-person range cost over the
first seconds: sum_m huber(||P_p,i(t_m) + x - Q_m|| - d_m), Q_m the partner's sensor in the
shared frame. A coarse grid over the floor plane finds every basin (mirror images included),
then the best few are refined in 3-D by Gauss-Newton with Huber weights. People are placed one
at a time, each against everyone already placed, the best-connected first.
"""

from __future__ import annotations

import numpy as np

from gipgraph.graph.config import OffsetSearchConfig
from gipgraph.graph.ranges import ANCHOR, Ranges, bin_medians, prior_points


def _huber(r: np.ndarray, k: float) -> np.ndarray:
    """Huber cost; with m = min(|r|, k) it is m (|r| - m / 2), cheaper than two branches."""
    a = np.abs(r)
    m = np.minimum(a, k)
    a -= 0.5 * m
    a *= m
    return a


def _pairs_for(p: int, placed: dict[int, np.ndarray], ranges: Ranges, priors, anchors: np.ndarray,
               cfg: OffsetSearchConfig, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Binned ranges between p and placed people/anchors: (own points (M,3), partner points (M,3), d (M,)).

    `ranges` is already cut to the search window starting at t0.
    """
    own_pts, other_pts, dists = [], [], []
    for flip in (False, True):
        pa, ja, pb, jb = (ranges.pb, ranges.jb, ranges.pa, ranges.ja) if flip else (ranges.pa, ranges.ja, ranges.pb, ranges.jb)
        m = (pa == p) & ((pb == ANCHOR) | np.isin(pb, list(placed)))
        if not m.any():
            continue
        keys = np.stack([pb[m], ja[m], jb[m], np.floor((ranges.t[m] - t0) / cfg.bin_s).astype(np.int64)], axis=1)
        times = ranges.t[m]
        # Bin times by the median of their bin, so both ends are taken at one instant.
        ukeys, d, _ = bin_medians(keys, ranges.d[m])
        _, tmed, _ = bin_medians(keys, times)
        own = prior_points(priors[p], tmed, ukeys[:, 1])
        other = np.empty_like(own)
        for q in np.unique(ukeys[:, 0]):
            sel = ukeys[:, 0] == q
            other[sel] = anchors[ukeys[sel, 2]] if q == ANCHOR else prior_points(priors[q], tmed[sel], ukeys[sel, 2]) + placed[q]
        own_pts.append(own), other_pts.append(other), dists.append(d)
    if not dists:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(own_pts), np.concatenate(other_pts), np.concatenate(dists)


def _score(x: np.ndarray, own: np.ndarray, other: np.ndarray, d: np.ndarray, k: float) -> np.ndarray:
    """Robust cost of candidate offsets x (C, 3)."""
    a = own - other  # (M, 3); |a + x|^2 = |a|^2 + 2 a.x + |x|^2, one matrix product for all pairs
    sq = (a * a).sum(1)[None] + 2.0 * x @ a.T + (x * x).sum(1)[:, None]  # (C, M)
    pred = np.sqrt(np.maximum(sq, 0.0))
    return _huber(pred - d[None], k).sum(axis=1)


def _refine(x: np.ndarray, own: np.ndarray, other: np.ndarray, d: np.ndarray, k: float, iters: int = 15) -> np.ndarray:
    """Gauss-Newton with Huber weights from each start x (C, 3), vectorised over starts."""
    x = x.copy()
    for _ in range(iters):
        diff = own[None] + x[:, None] - other[None]  # (C, M, 3)
        dist = np.maximum(np.linalg.norm(diff, axis=2), 1e-6)
        r = dist - d[None]
        w = np.where(np.abs(r) <= k, 1.0, k / np.abs(r))
        jac = diff / dist[..., None]  # dr/dx
        h = np.einsum("cm,cmi,cmj->cij", w, jac, jac) + 1e-6 * np.eye(3)
        g = np.einsum("cm,cmi,cm->ci", w, jac, r)
        x -= np.linalg.solve(h, g[..., None])[..., 0]
    return x


def search_offset(own: np.ndarray, other: np.ndarray, d: np.ndarray, cfg: OffsetSearchConfig) -> np.ndarray:
    """Best offset (3,) for one person, from binned ranges."""
    centre = other.mean(axis=0)
    extent = min(cfg.extent_m, float(d.max()) + 2.0)
    g = np.arange(-extent, extent + 1e-9, cfg.coarse_step_m)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    cand = np.stack([gx.ravel() + centre[0], gy.ravel() + centre[1], np.zeros(gx.size)], axis=1)
    cand[:, 2] = np.median(other[:, 2] - own[:, 2])  # start level with the partners
    # The coarse grid needs no more than ~1000 ranges to rank its basins; the refinement uses all.
    step = max(1, len(d) // cfg.coarse_max_ranges)
    o, q, dd = own[::step], other[::step], d[::step]
    scores = np.concatenate([_score(cand[s:s + 2048], o, q, dd, cfg.huber_m) for s in range(0, len(cand), 2048)])
    best = cand[np.argsort(scores)[: cfg.refine_top]]
    refined = _refine(best, own, other, d, cfg.huber_m)
    return refined[int(np.argmin(_score(refined, own, other, d, cfg.huber_m)))]


def initial_offsets(priors, ranges: Ranges, anchors: np.ndarray, cfg: OffsetSearchConfig) -> np.ndarray:
    """(P, 3) offsets of every person's prior frame in the shared frame; person 0 at the origin
    unless anchors fix the frame, in which case everyone is placed against the anchors too."""
    n = len(priors)
    t0 = min(pr.t[0] for pr in priors)
    ranges = ranges.select((ranges.t <= t0 + cfg.window_s) & (ranges.between | ranges.to_anchor))  # once, not per try
    placed: dict[int, np.ndarray] = {} if len(anchors) else {0: np.zeros(3)}
    offsets = np.zeros((n, 3))
    while len(placed) < n:
        best_p, best_data = None, None
        for p in range(n):
            if p in placed:
                continue
            data = _pairs_for(p, placed, ranges, priors, anchors, cfg, t0)
            if best_data is None or len(data[2]) > len(best_data[2]):
                best_p, best_data = p, data
        if len(best_data[2]) == 0:
            raise ValueError(f"person {best_p} has no ranges to anyone placed in the first "
                             f"{cfg.window_s} s; raise offsets.window_s")
        placed[best_p] = search_offset(*best_data, cfg)
        offsets[best_p] = placed[best_p]
    return offsets
