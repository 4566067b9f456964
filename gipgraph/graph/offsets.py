"""Global search for the unknown start offsets of every person relative to the first.

Each person's prior lives in its own frame (starting at 0). The offset x of person p (its
frame's origin in the shared frame) is scored by the robust between-person range cost over the
first seconds: sum_m huber(||P_p,i(t_m) + x - Q_m|| - d_m), Q_m the partner's sensor in the
shared frame. A coarse grid over the floor plane finds every basin (mirror images included),
then the best few are refined in 3-D by Gauss-Newton with Huber weights. People are placed one
at a time, each against everyone already placed, the best-connected first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gipgraph.graph.config import OffsetSearchConfig
from gipgraph.graph.ranges import ANCHOR, Ranges, bin_runs, prior_points


def _huber(r: np.ndarray, k: float) -> np.ndarray:
    """Huber cost; with m = min(|r|, k) it is m (|r| - m / 2), cheaper than two branches."""
    a = np.abs(r)
    m = np.minimum(a, k)
    a -= 0.5 * m
    a *= m
    return a


class UnplacedPersonError(ValueError):
    """A person has no ranges to anyone already placed (nor to an anchor) in the search window."""


@dataclass
class _Binned:
    """One person's ranges to other people and anchors, one median per pair and time bin."""

    partner: np.ndarray  # (M,) person index, or ANCHOR
    t: np.ndarray  # (M,) median time of the bin's rows
    own: np.ndarray  # (M, 3) own sensor, own prior frame
    other: np.ndarray  # (M, 3) partner's sensor in the partner's prior frame (an anchor: world)
    d: np.ndarray  # (M,) median range

    def against(self, offsets: np.ndarray, placed: np.ndarray, lo: float = -np.inf, hi: float = np.inf):
        """(own, partner points in the shared frame, d, t) for bins in [lo, hi) with placed partners.

        offsets (P, 3) of every person; placed (P + 1,) bool, its last entry for anchors."""
        m = placed[self.partner] & (self.t >= lo) & (self.t < hi)
        shift = np.where((self.partner[m] == ANCHOR)[:, None], 0.0, offsets[self.partner[m]])
        return self.own[m], self.other[m] + shift, self.d[m], self.t[m]


def _score(x: np.ndarray, own: np.ndarray, other: np.ndarray, d: np.ndarray, k: float) -> np.ndarray:
    """Robust cost of candidate offsets x (C, 3)."""
    a = own - other  # (M, 3); |a + x|^2 = |a|^2 + 2 a.x + |x|^2, one matrix product for all pairs
    sq = (a * a).sum(1)[None] + 2.0 * x @ a.T + (x * x).sum(1)[:, None]  # (C, M)
    pred = np.sqrt(np.maximum(sq, 0.0))
    return _huber(pred - d[None], k).sum(axis=1)


def _refine(x: np.ndarray, own: np.ndarray, other: np.ndarray, d: np.ndarray, k: float, iters: int = 15,
            halvings: int = 4) -> np.ndarray:
    """Gauss-Newton with Huber weights from each start x (C, 3), vectorised over starts.

    A step is kept only where it lowers the robust cost, halved up to `halvings` times where it
    does not: reweighted Gauss-Newton alone can climb. On a development scene whose priors drift
    2 m in a 5 s window (seed 30018, realistic without NLOS persistence) one window's track went
    from a cost of 100 to 305, where the true offset costs 35. Over 24 development scenes (2
    people x 20 s, seeds 30001-30024, the shipped network) graph rel_rmse barely moved: gipdb
    6.96 -> 6.96, realistic 12.67 -> 12.64 cm."""
    x = x.copy()
    cost = _score(x, own, other, d, k)
    for _ in range(iters):
        diff = own[None] + x[:, None] - other[None]  # (C, M, 3)
        dist = np.maximum(np.sqrt(np.einsum("cmi,cmi->cm", diff, diff)), 1e-6)
        r = dist - d[None]
        w = np.where(np.abs(r) <= k, 1.0, k / np.abs(r))
        jac = diff / dist[..., None]  # dr/dx
        wj = jac * w[..., None]
        h = np.swapaxes(wj, 1, 2) @ jac + 1e-6 * np.eye(3)
        g = np.einsum("cmi,cm->ci", wj, r)
        step = np.linalg.solve(h, g[..., None])[..., 0]
        pending = np.ones(len(x), dtype=bool)
        for _ in range(halvings + 1):
            trial = x[pending] - step[pending]
            new = _score(trial, own, other, d, k)
            better = new <= cost[pending]
            idx = np.flatnonzero(pending)[better]
            x[idx], cost[idx] = trial[better], new[better]
            pending[idx] = False
            if not pending.any():
                break
            step[pending] *= 0.5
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
    # Every basin is refined on the coarse subset; the three best of those on all ranges.
    refined = _refine(best, o, q, dd, cfg.huber_m)
    top = refined[np.argsort(_score(refined, o, q, dd, cfg.huber_m))[:3]]
    refined = _refine(top, own, other, d, cfg.huber_m, iters=6) if step > 1 else top
    return refined[int(np.argmin(_score(refined, own, other, d, cfg.huber_m)))]


def bin_ranges(priors, ranges: Ranges, anchors: np.ndarray, cfg: OffsetSearchConfig) -> list[_Binned]:
    """Every person's binned ranges to people and anchors, one binning for all; shared by
    `initial_offsets` and `offset_track`."""
    t0 = min(pr.t[0] for pr in priors)
    r = ranges
    columns = [r.pa, r.ja, r.pb, r.jb, np.floor((r.t - t0) / cfg.bin_s).astype(np.int64)]
    # Bin times by the median of their bin, so both ends are taken at one instant. Same-person
    # rows make bins of their own, dropped after (cheaper than a copy of the other rows).
    ukeys, (d, tmed), _ = bin_runs(columns, [r.d, r.t], 0.5, block=4)
    keep = ukeys[:, 0] != ukeys[:, 2]  # anchors are at end b: pa is a person, pb a person or ANCHOR
    ukeys, d, tmed = ukeys[keep], d[keep], tmed[keep]
    pa, ja, pb, jb = ukeys[:, :4].T
    pos_a, pos_b = np.zeros((len(d), 3)), np.zeros((len(d), 3))
    for p, prior in enumerate(priors):
        for people, sensors, pos in ((pa, ja, pos_a), (pb, jb, pos_b)):
            m = people == p
            pos[m] = prior_points(prior, tmed[m], sensors[m])
    anc = pb == ANCHOR
    pos_b[anc] = anchors[jb[anc]] if anc.any() else pos_b[anc]
    out = []
    for p in range(len(priors)):
        ma, mb = pa == p, pb == p  # p at end a (partner b), p at end b (partner a)
        out.append(_Binned(np.concatenate([pb[ma], pa[mb]]), np.concatenate([tmed[ma], tmed[mb]]),
                           np.concatenate([pos_a[ma], pos_b[mb]]), np.concatenate([pos_b[ma], pos_a[mb]]),
                           np.concatenate([d[ma], d[mb]])))
    return out


def search_from(guess: np.ndarray, own: np.ndarray, other: np.ndarray, d: np.ndarray,
                cfg: OffsetSearchConfig) -> np.ndarray:
    """The offset (3,) of the global search (`search_offset`) or `guess` refined locally,
    whichever explains the ranges better: a search that cannot make an estimate worse."""
    found = search_offset(own, other, d, cfg)
    local = _refine(np.asarray(guess, dtype=np.float64)[None], own, other, d, cfg.huber_m)[0]
    scores = _score(np.stack([found, local]), own, other, d, cfg.huber_m)
    return found if scores[0] <= scores[1] else local


def initial_offsets(priors, ranges: Ranges, anchors: np.ndarray, cfg: OffsetSearchConfig,
                    binned: list[_Binned] | None = None) -> np.ndarray:
    """(P, 3) offsets of every person's prior frame in the shared frame; person 0 at the origin
    unless anchors fix the frame, in which case everyone is placed against the anchors too.

    Each person is scored on the first `window_s` seconds in which they have ranges to anyone
    already placed (from the session's start when they have them from the start)."""
    n = len(priors)
    if binned is None:
        binned = bin_ranges(priors, ranges, anchors, cfg)
    placed = np.zeros(n + 1, dtype=bool)  # the last entry: anchors (index ANCHOR = -1)
    placed[ANCHOR] = True
    if not len(anchors):
        placed[0] = True
    offsets = np.zeros((n, 3))
    while not placed[:n].all():
        best_p, best_data = None, None
        for p in np.flatnonzero(~placed[:n]):
            _, _, _, t = binned[p].against(offsets, placed)
            lo = float(t.min()) if len(t) else 0.0
            data = binned[p].against(offsets, placed, lo, lo + cfg.window_s)[:3]
            if best_data is None or len(data[2]) > len(best_data[2]):
                best_p, best_data = int(p), data
        if len(best_data[2]) == 0:
            raise UnplacedPersonError(f"person {best_p} has no ranges to anyone placed (nor to an anchor)")
        offsets[best_p] = search_offset(*best_data, cfg)
        placed[best_p] = True
    return offsets


def offset_track(priors, ranges: Ranges, anchors: np.ndarray, cfg: OffsetSearchConfig, offsets: np.ndarray,
                 binned: list[_Binned] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Offsets that follow the priors' drift: (W,) window centre times and (W, P, 3) offsets.

    The start offsets hold near the start only; a drifting prior moves away from its ranges
    later, and a long session then starts the graph far from its solution (LM needed 11
    iterations for 2 people x 120 s against 4 for 30 s). Window by window (`track_window_s`),
    each person's offset is refined locally (Gauss-Newton with Huber weights, from the previous
    window's offset: no global search, so no jump to a mirror image) against everyone else's
    current offset. Person 0 stays at its offset unless anchors fix the frame.
    """
    n = len(priors)
    t0 = min(pr.t[0] for pr in priors)
    t1 = max(pr.t[-1] for pr in priors)
    width = cfg.track_window_s
    count = max(1, int(np.ceil((t1 - t0) / width)))
    centres, track = t0 + width * (np.arange(count) + 0.5), np.repeat(offsets[None], count, axis=0)
    binned = binned if binned is not None else bin_ranges(priors, ranges, anchors, cfg)
    movable = range(n) if len(anchors) else range(1, n)
    for w in range(count):
        if w:
            track[w] = track[w - 1]
        lo = t0 + w * width
        for p in movable:
            placed = np.ones(n + 1, dtype=bool)
            placed[p] = False
            own, other, d, _ = binned[p].against(track[w], placed, lo, lo + width)
            if len(d) >= 8:  # too few ranges in this window: keep the previous offset
                track[w, p] = _refine(track[w, p][None], own, other, d, cfg.huber_m, iters=8)[0]
    return centres, track
