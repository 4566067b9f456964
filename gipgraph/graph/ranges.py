"""The session's range table, split into person/sensor columns and moved onto prior clocks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gipgraph.constants import ANCHOR
from gipgraph.geometry import interp_rows
from gipgraph.errors import SessionError
from gipgraph.runtime import thread_map


RANGE_FIELDS = ("t", "pa", "ja", "pb", "jb", "d")  # Ranges' columns, in order


def ranges_reach(now: float, newest: float, wait_s: float, on_time_s: float) -> float:
    """The time up to which data that are in up to `now` have their range rows too, the newest
    row given being stamped `newest`. Rows come in stamp order: where the newest is more than
    on_time_s behind `now`, they come late over their own link and are in up to its stamp,
    waited for at most wait_s (0: not at all); closer than that they are on time (rows are
    stamped at their own instants, or in ranging rounds). The online tracker's keyframes and
    the live network's frames both wait so (`online_range_wait_s`)."""
    if wait_s <= 0 or now - newest <= on_time_s:
        return now
    return max(newest, now - wait_s)


@dataclass
class Ranges:
    """Range rows with both ends resolved: person index (ANCHOR for anchors) and sensor/anchor index."""

    t: np.ndarray  # (K,)
    pa: np.ndarray  # (K,) person of end a
    ja: np.ndarray  # (K,) sensor column of end a (anchor index if pa == ANCHOR)
    pb: np.ndarray
    jb: np.ndarray
    d: np.ndarray  # (K,) metres

    def by_time(self) -> "Ranges":
        """The rows in time order (stable); itself, without a copy, where they already are."""
        if np.all(self.t[1:] >= self.t[:-1]):
            return self
        return self.select(np.argsort(self.t, kind="stable"))

    def select(self, mask: np.ndarray) -> "Ranges":
        """The rows of an index or a boolean mask; views, without a copy, where a mask keeps
        one unbroken run of rows (every row, or a span of time: 5 M rows are 250 MB a copy)."""
        if isinstance(mask, np.ndarray) and mask.dtype == bool and len(mask) == len(self):
            count = int(np.count_nonzero(mask))
            first = int(np.argmax(mask)) if count else 0
            if mask[first:first + count].all():
                return self.part(slice(first, first + count))
        return Ranges(*(getattr(self, f)[mask] for f in RANGE_FIELDS))

    def part(self, rows: slice) -> "Ranges":
        """The rows of a slice (views, no copy)."""
        return Ranges(*(getattr(self, f)[rows] for f in RANGE_FIELDS))

    @property
    def between(self) -> np.ndarray:
        return (self.pa != self.pb) & (self.pa != ANCHOR) & (self.pb != ANCHOR)

    @property
    def within(self) -> np.ndarray:
        return (self.pa == self.pb) & (self.pa != ANCHOR)

    @property
    def to_anchor(self) -> np.ndarray:
        return (self.pa == ANCHOR) | (self.pb == ANCHOR)

    def __len__(self) -> int:
        return len(self.t)


def resolve_ranges(session, ids: list[str]) -> Ranges:
    """Rows touching only the tracked people (and anchors), ends resolved by column name
    (`Session.columns`); anchor ends are put in column b. Anchor indices follow /anchors.
    SessionError where a tracked person has no ranges to anybody else (nothing can place them)."""
    oa, ja, ob, jb = session.columns(ids).rows(session.uwb)
    u = session.uwb
    keep = (oa >= ANCHOR) & (ob >= ANCHOR) & ~((oa == ANCHOR) & (ob == ANCHOR))
    oa, ja, ob, jb = oa[keep], ja[keep], ob[keep], jb[keep]
    swap = oa == ANCHOR
    oa[swap], ob[swap] = ob[swap], ANCHOR
    ja[swap], jb[swap] = jb[swap], ja[swap]
    # person and sensor indices in int16 (a person or sensor count beyond 32767 is no session):
    # 8 B a row instead of 32, a third of what an 8-person 2-minute session's rows hold
    oa, ja, ob, jb = (np.asarray(c, dtype=np.int16) for c in (oa, ja, ob, jb))
    r = Ranges(u.t[keep].astype(np.float64), oa, ja, ob, jb, u.d[keep].astype(np.float64))
    _check_connected(r, ids)
    return r


def _check_connected(r: Ranges, ids: list[str]) -> None:
    """Every tracked person needs ranges to another person (or an anchor) to be placed."""
    for p, pid in enumerate(ids):
        linked = ((r.pa == p) | (r.pb == p)) & (r.between | r.to_anchor)
        if len(ids) > 1 and not linked.any():
            raise SessionError("/uwb", f"person {pid!r} has no ranges to another person or anchor; cannot place them")


def prior_points(prior, times: np.ndarray, sensors: np.ndarray) -> np.ndarray:
    """Prior sensor positions (own frame) at arbitrary times: (K, 3), linear in time."""
    return interp_rows(_PriorSensors(prior), frame_positions(prior.t, times), sensors)


def frame_positions(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Fractional index of each of `times` on the sorted clock t (clamped to its ends): what
    np.interp(times, t, arange(len(t))) gives, without building that arange (O(len(times)
    log len(t)), so a long stream costs nothing per call)."""
    if len(t) < 2:
        return np.zeros(len(times))
    i = np.searchsorted(t, times, side="right").clip(1, len(t) - 1)
    pos = (i - 1) + (times - t[i - 1]) / (t[i] - t[i - 1])
    return np.clip(pos, 0.0, len(t) - 1.0)


class _PriorSensors:
    """`prior.sensors` indexed lazily: [frames, columns] -> trans[frames] + sensor_offsets[frames,
    columns], so that a few rows cost a few rows, not the (N, 6, 3) array (the online tracker asks
    for a handful at every keyframe of a long stream)."""

    def __init__(self, prior) -> None:
        self.prior = prior

    def __len__(self) -> int:
        return len(self.prior.t)

    def __getitem__(self, index):
        return self.prior.sensors_at(*index)


def _group_ids(keys: np.ndarray) -> np.ndarray:
    """One int64 per key row, ordered like the rows (mixed radix over the columns' ranges)."""
    shifted = keys - keys.min(axis=0)
    radix = shifted.max(axis=0) + 1
    if np.prod(radix.astype(float)) >= 2.0**62:  # too wide to pack: fall back to a sort of the rows
        return np.unique(keys, axis=0, return_inverse=True)[1].ravel()
    gid = np.zeros(len(keys), dtype=np.int64)
    for col, r in zip(shifted.T, radix):
        gid = gid * int(r) + col
    return gid


def _group_order(gid: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Order that makes groups contiguous (ascending gid) and sorts values inside each.

    One argsort of gid + (values scaled into [0, 0.5]) where float64 resolves both (8x faster
    than np.lexsort on 300k rows; the order of equal values within a group is left open), else
    np.lexsort; where the values already never decrease
    (times of rows in time order), a stable sort of gid alone, a radix sort where gid fits 16
    bits (7x faster again on 64k rows).
    """
    if np.all(values[1:] >= values[:-1]):
        return np.argsort(gid.astype(np.uint16) if gid.max() < 2**16 else gid, kind="stable")
    lo, hi = float(values.min()), float(values.max())
    if gid.max() < 2**31 and np.isfinite(lo) and np.isfinite(hi):
        # unstable: rows tied in the key hold one group's equal values, in any order (numpy's
        # vectorised quicksort is 5x its stable sort on 64k rows)
        return np.argsort(gid + 0.5 * (values - lo) / (hi - lo + 1e-12))
    return np.lexsort((values, gid))


def bin_medians(keys: np.ndarray, values: np.ndarray, q: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quantile q (0.5: the median) of values per distinct key row: (unique keys, quantiles, counts).

    Unique keys come in lexicographic order; quantiles interpolate linearly between order
    statistics, as numpy.quantile's default.
    """
    return _group_quantiles(keys, _group_ids(keys) if len(keys) else None, values, q)


def _group_quantiles(keys: np.ndarray, gid: np.ndarray | None, values: np.ndarray,
                     q: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`bin_medians` with the key rows' group ids (`_group_ids`; None for no rows) already made."""
    if len(values) == 0:
        return keys[:0], values[:0], np.zeros(0, dtype=np.int64)
    order = _group_order(gid, values)
    g, v = gid[order], values[order]
    new = np.ones(len(g), dtype=bool)
    new[1:] = g[1:] != g[:-1]
    starts = np.flatnonzero(new)
    counts = np.diff(np.append(starts, len(g)))
    pos = q * (counts - 1)
    lo = np.floor(pos).astype(np.int64)
    frac = pos - lo
    hi = np.minimum(lo + 1, counts - 1)
    return keys[order[starts]], (1 - frac) * v[starts + lo] + frac * v[starts + hi], counts


_BIN_ROWS = 1 << 16  # rows binned at a time by `bin_runs` (this VM's first touch of fresh memory is slow)


def bin_runs(columns: list[np.ndarray], values: list[np.ndarray], q: float,
             block: int) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """`bin_medians` of each of `values` over the key rows (R, C) stacked from `columns`, taken
    in runs of about _BIN_ROWS rows cut where columns[block] (a time bin, a keyframe) changes:
    where that column never decreases, no group spans two runs and the groups are bin_medians'
    own, ordered by run (then lexicographically); where it does decrease, one run of all rows.
    Returns (unique keys (G, C), the quantile of each of `values` per group, counts)."""
    b = columns[block]
    n = len(b)
    cuts = [0, n]
    if n > _BIN_ROWS and np.all(b[1:] >= b[:-1]):
        cuts = np.unique(np.concatenate([[0], np.searchsorted(b, b[np.arange(_BIN_ROWS, n, _BIN_ROWS)]), [n]])).tolist()

    def run(span: tuple[int, int]):
        lo, hi = span
        rows = np.stack([c[lo:hi] for c in columns], axis=1)
        gid = _group_ids(rows) if hi > lo else None  # the keys' grouping, once for every value
        parts = [_group_quantiles(rows, gid, v[lo:hi], q) for v in values]
        return parts[0][0], [med for _, med, _ in parts], parts[0][2]

    runs = thread_map(run, zip(cuts[:-1], cuts[1:]))  # runs side by side
    return (np.concatenate([k for k, _, _ in runs]), [np.concatenate([r[1][i] for r in runs]) for i in range(len(values))],
            np.concatenate([c for _, _, c in runs]))
