"""Online tracking: `GroupTracker`, iSAM2 over keyframes, fed one frame at a time.

The batch solver's graph, grown as the data arrive. For the first `warmup_s` seconds the
tracker only buffers: then it searches the start offsets (as the batch solver does, on what
it has), solves that stretch in one batch (Huber start, then the robust kernel) and hands the
graph to iSAM2. From then on each keyframe is added once the ranges around it have arrived
(half a keyframe interval after it): on that call its rows are moved and reduced, on the
next its ranges, sensor points, offset and motion priors are made into factors, then they go
into iSAM2 in one update, then its estimate is read (no call pays for more than one of the
four steps, `GroupTracker._advance`); its roots start at the previous estimate plus the
prior's motion. Between
keyframes the answer is the latest keyframe's estimate plus the prior's motion since, so every
call returns a position at once.

People come and go: a person whose frames stop (`online_dark_s` behind the newest) does not hold
the others' keyframes back; their steps are blind (no motion prior across the gap, as in the
batch). When they come back, keyframes wait `online_replace_s` for their ranges, then the offset
search places them again (`_replace`) where it explains those ranges better than where the
tracker expected them.

Input per person and frame is a `PriorFrame`, what the per-person estimator emits; the S4
network is causal (windowed inference included), so priors computed live equal those computed
over a whole recording, which is what `gipgraph solve --method isam2` feeds.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import gtsam
import numpy as np

from gipgraph.factors.noise import HUBER_K
from gipgraph.geometry import nearest_index
from gipgraph.graph import keys
from gipgraph.buffers import Growing
from gipgraph.graph.config import SolverConfig, between_stride
from gipgraph.graph.offsets import UnplacedPersonError
from gipgraph.graph.problem import Keyframes, ReducedRanges, active_at, keyframe_factors, keyframe_rows, to_frames
from gipgraph.graph.range_bias import rows_less_bias
from gipgraph.graph.ranges import RANGE_FIELDS, Ranges, ranges_reach
from gipgraph.priors import PRIOR_FIELDS, PersonPrior, PriorFrame


@dataclass
class TrackerJournal:
    """What a GroupTracker was given: its config, people and anchors; per update, the frames
    each person got (counts, the frames stacked per person by PRIOR_FIELDS) and the range rows."""

    config: SolverConfig
    ids: list[str]
    anchors: np.ndarray  # (A, 3)
    frames_per_update: np.ndarray  # (U, P) int
    ranges_per_update: np.ndarray  # (U,) int
    ranges: Ranges  # every update's rows, in order
    frames: list[dict[str, np.ndarray]]  # per person: field -> (N_p, ...)


class _Stream:
    """One person's frames so far (PRIOR_FIELDS columns of a growing buffer); `prior()` is a view."""

    def __init__(self, pid: str) -> None:
        self.pid = pid
        self.frames = Growing({k: (bool if k == "contacts" else np.float64) for k in PRIOR_FIELDS})

    @property
    def n(self) -> int:
        return len(self.frames)

    def field(self, name: str) -> np.ndarray:
        return self.frames.view(name)

    def append(self, f: PriorFrame) -> None:
        if self.n and f.t <= self.frames.last("t"):
            raise ValueError(f"person {self.pid!r}: frame time {f.t} is not after {self.frames.last('t')}")
        self.frames.append(**{k: getattr(f, k) for k in PRIOR_FIELDS})

    def prior(self) -> PersonPrior:
        return PersonPrior(self.pid, **{k: self.frames.view(k) for k in PRIOR_FIELDS})

    def nearest(self, t: float) -> int:
        return int(nearest_index(self.field("t"), np.array([t]))[0])


@dataclass
class _Rows:
    """Range rows not yet given to a keyframe, kept in arrival order and cut by time."""

    parts: list = field(default_factory=list)

    def add(self, r: Ranges) -> None:
        if len(r):
            self.parts.append(r)

    def peek(self, lo: float, hi: float) -> Ranges:
        """Rows with lo <= time < hi, left in the buffer."""
        allr = _concat(self.parts)
        return allr.select((allr.t >= lo) & (allr.t < hi))

    def take_before(self, t: float, due: Callable[[Ranges], np.ndarray] | None = None) -> Ranges:
        """Rows with time < t (removed from the buffer); with `due`, only those it marks, the
        others staying for a later call."""
        allr = _concat(self.parts)
        take = allr.t < t
        if due is not None and take.any():
            take &= due(allr)
        self.parts = [allr.select(~take)] if (~take).any() else []
        return allr.select(take)


def _concat(parts: list) -> Ranges:
    if not parts:
        return Ranges(np.zeros(0), *(np.zeros(0, np.int64) for _ in range(4)), np.zeros(0))
    return Ranges(*(np.concatenate([getattr(p, f) for p in parts]) for f in RANGE_FIELDS))


class _Smoother:
    """iSAM2 over every keyframe (online_lag_s 0), or gtsam's IncrementalFixedLagSmoother, which
    marginalises the roots and sensor points of keyframes older than the lag. Marginalising
    re-eliminates the whole window, so keyframes are stamped with the end of their `chunk`
    (half the lag): they leave a chunk at a time, one costly update every chunk instead of at
    every keyframe, the window holding lag to lag + chunk seconds. The floor and the anchors are
    stamped with the newest time at every update, so they never leave."""

    def __init__(self, cfg: SolverConfig) -> None:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(cfg.isam2_relinearize_threshold)
        params.relinearizeSkip = cfg.isam2_relinearize_skip
        # Marginalising leaves the removed factors' slots empty, and iSAM2 walks every slot:
        # without reusing them an update grew with the session (4 people, 300 s: 1.25 M slots
        # for 16 k factors; the iSAM2 step 6.1 ms in the first minute, 12.2 in the last).
        params.findUnusedFactorSlots = bool(cfg.online_lag_s)
        self.lag = cfg.online_lag_s
        self.chunk = 0.5 * cfg.online_lag_s
        self.engine = gtsam.IncrementalFixedLagSmoother(self.lag, params) if self.lag else gtsam.ISAM2(params)

    def stamp(self, t: float) -> float:
        """The time a keyframe at t (seconds from the start) is stamped with: its chunk's end, so
        that no keyframe leaves younger than the lag."""
        return self.chunk * (np.floor(t / self.chunk + 1e-9) + 1.0)

    def update(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, stamps: dict[int, float]) -> None:
        """stamps: every key's time (new keys, and those to keep alive)."""
        if self.lag:
            self.engine.update(graph, values, stamps)
        else:
            self.engine.update(graph, values)

    def point(self, key: int) -> np.ndarray:
        """The current estimate of one key (the first call after an update back-substitutes)."""
        return self.engine.calculateEstimatePoint3(key)

    def estimate(self) -> gtsam.Values:
        return self.engine.calculateEstimate()

    def covariance(self, key: int) -> np.ndarray:
        return self.engine.marginalCovariance(key)


@dataclass
class _Keyframe:
    """A keyframe on its way into iSAM2: its range rows moved and reduced (`GroupTracker._build`),
    how many rows they came from, then its factors and new values (`_make`)."""

    k: int
    rows: ReducedRanges
    used: int
    graph: gtsam.NonlinearFactorGraph | None = None
    values: gtsam.Values | None = None


class GroupTracker:
    """Track any number of people online. Feed `update` each new frame (one list per person,
    possibly empty) and the range rows measured since the last call; it returns every person's
    current root position (P, 3) in the shared frame, NaN until the warm-up is over.

    `estimate()` returns the smoothed trajectories so far (iSAM2's current solution, mapped to
    every frame); `finish()` adds the keyframes still waiting for ranges and returns that too.
    With `online_lag_s` > 0 the graph keeps the last lag's keyframes only: older ones leave it
    with their last estimate (and marginal covariance, where `covariances`), which is what
    `estimate()` and `root_covariances()` give for them from then on.
    """

    def __init__(self, ids: Sequence[str], cfg: SolverConfig, anchors: np.ndarray | None = None,
                 covariances: bool = True, journal: bool = True) -> None:
        self.ids = list(ids)
        self.covariances = covariances
        self._given_cfg = cfg
        # What `save` writes: per update, how many frames each person got (the frames themselves
        # are the streams' arrays) and the range rows given. Without `journal` (a recording
        # replayed, whose rows are on disk already) neither is kept: 32 B a range row, 100 MB
        # for 4 people x 300 s, and `save` refuses.
        self.keeps_journal = journal
        self._updates = Growing({"frames": np.int64, "ranges": np.int64})
        self._ranges_given = Growing({"t": np.float64, "pa": np.int32, "ja": np.int32, "pb": np.int32,
                                      "jb": np.int32, "d": np.float64})
        # Keyframes join from a predicted start, never from a Huber solve as in the batch, so a
        # redescending kernel would drop the ranges that disagree with a drifting prior:
        # `online_kernel` replaces the between-person kernel (Huber: 6.5 cm rel_rmse where
        # Geman-McClure gave 7.7, 4 people x 30 s).
        kernel = cfg.online_kernel
        k = HUBER_K if kernel == "huber" else cfg.between.k
        self.cfg = dataclasses.replace(cfg, between=dataclasses.replace(cfg.between, kernel=kernel, k=k))
        self.anchors = np.zeros((0, 3)) if anchors is None else np.asarray(anchors, dtype=np.float64).reshape(-1, 3)
        self.streams = [_Stream(i) for i in self.ids]
        self.rows = _Rows()
        self.bias: np.ndarray | None = None  # each radio's range bias from the warm-up solve (range_bias), or None
        self.biased = [False] * len(self.ids)  # per person: has a velocity-bias state (set by the warm-up)
        self.isam: _Smoother | None = None
        self.live_from = 0  # keyframes before this one have left the graph (online_lag_s)
        self.kf_cov = np.zeros((len(self.ids), 0, 3, 3))  # their root covariances, as they left
        # Keyframe k sits at _time(k); these arrays grow by doubling (`_grow`), valid up to kf_count.
        self.kf_count = 0
        self.kf_frames = np.zeros((len(self.ids), 0), dtype=np.int64)  # prior frame nearest each keyframe
        self.roots = np.zeros((len(self.ids), 0, 3))  # latest estimate of every keyframe's roots
        self.sensors = np.zeros((len(self.ids), 0, 6, 3))
        self.update_ms: list[float] = []
        self.rows_used = 0
        self.offsets = np.zeros((len(self.ids), 3))  # start offsets found at the warm-up
        # A keyframe's work not yet done (`_advance`): built (its factors made on the next update)
        # or made (into iSAM2 on the next); or in iSAM2, its estimates read on the next update.
        self._pending: _Keyframe | None = None
        self._unread: int | None = None
        self._retry_at = 0.0  # seconds after the start before which the warm-up is not tried again
        self.warmup_retries = 0  # warm-up solves not kept (`warmup_outlier_share`)
        self._range_t = -np.inf  # the stamp of the newest range row given so far

    # -- public -------------------------------------------------------------------------
    def update(self, frames: Sequence[Sequence[PriorFrame]], ranges: Ranges | None = None) -> np.ndarray:
        """Add new prior frames (one list per person, in `ids` order, possibly empty) and the range
        rows measured since the last call; returns (P, 3) every person's root now in the shared
        frame (NaN until the warm-up's offset search has placed everybody)."""
        start = time.perf_counter()
        if len(frames) != len(self.ids):
            raise ValueError(f"update: {len(frames)} frame lists for {len(self.ids)} people")
        for stream, new in zip(self.streams, frames):
            for f in new:
                stream.append(f)
        given = ranges if ranges is not None else _concat([])
        if self.keeps_journal:
            self._updates.append(frames=[len(new) for new in frames], ranges=len(given))
            if len(given):
                self._ranges_given.extend(**{name: getattr(given, name) for name in RANGE_FIELDS})
        self.rows.add(given)
        if len(given):
            self._range_t = max(self._range_t, float(np.max(given.t)))
        if all(s.n for s in self.streams):
            if self.isam is None:
                now = self._with_ranges(min(s.frames.last("t") for s in self.streams))
                if now - self._t0() >= max(self.cfg.warmup_s, self._retry_at):
                    try:
                        if not self._initialise(now):  # its solve left too many ranges unexplained
                            self._retry_at = now - self._t0() + 0.5 * self.cfg.warmup_s
                    except UnplacedPersonError:  # somebody has no ranges to anyone yet: keep buffering, retry in 1 s
                        self._retry_at = now - self._t0() + 1.0
            else:
                self._advance(self._with_ranges(self._now()))
        out = self.current()
        self.update_ms.append(1000.0 * (time.perf_counter() - start))
        return out

    def current(self) -> np.ndarray:
        """(P, 3) each person's root now: the latest keyframe's estimate plus the prior's motion since."""
        if self.isam is None:
            return np.full((len(self.ids), 3), np.nan)
        k = self.kf_count - 1
        out = np.empty((len(self.ids), 3))
        for p, s in enumerate(self.streams):
            tr = s.field("trans")
            out[p] = self.roots[p, k] + tr[s.n - 1] - tr[self.kf_frames[p, k]]
        return out

    def estimate(self) -> list[np.ndarray]:
        """Smoothed trans (N_p, 3) of every person on every frame so far (NaN before any keyframe)."""
        if self.isam is None:
            return [np.full((s.n, 3), np.nan) for s in self.streams]
        self._flush()
        self._refresh()
        kf_t = self._time(np.arange(self.kf_count))
        return [to_frames(s.prior(), self.kf_frames[p, :self.kf_count], kf_t, self.roots[p, :self.kf_count])
                for p, s in enumerate(self.streams)]

    def finish(self) -> list[np.ndarray]:
        """Add the keyframes that were waiting for their ranges, then `estimate()`."""
        if self.isam is None and all(s.n > 1 for s in self.streams):
            self._initialise(min(s.frames.last("t") for s in self.streams) + self._half())
        elif self.isam is not None:
            self._flush()
            end = self._now()
            while self._time(self.kf_count) <= end + 1e-9:
                self._complete(self._build())
        return self.estimate()

    def journal(self) -> "TrackerJournal":
        """Everything this tracker was given, as arrays: `GroupTracker.replay` of it rebuilds a
        tracker in the same state (gipgraph/io/tracker_file.py writes it)."""
        if not self.keeps_journal:
            raise RuntimeError("this GroupTracker keeps no journal (journal=False): it cannot be saved")
        none = not len(self._updates)
        counts = np.zeros((0, len(self.ids)), np.int64) if none else self._updates.view("frames")
        per_update = np.zeros(0, np.int64) if none else self._updates.view("ranges")
        rows = Ranges(*(self._ranges_given.view(f) for f in RANGE_FIELDS)) if len(self._ranges_given) else _concat([])
        frames = [{k: (s.field(k) if s.n else np.zeros(0)) for k in PRIOR_FIELDS} for s in self.streams]
        return TrackerJournal(self._given_cfg, list(self.ids), self.anchors, counts, per_update, rows, frames)

    @classmethod
    def replay(cls, journal: "TrackerJournal") -> "GroupTracker":
        """A new tracker fed the journal's updates in order: the same state, so its next `update`
        answers as the journal's tracker would have."""
        tracker = cls(journal.ids, journal.config, journal.anchors)
        given = [PersonPrior(pid, **data) for pid, data in zip(journal.ids, journal.frames)]
        done, r0 = np.zeros(len(journal.ids), dtype=np.int64), 0
        for per_person, k in zip(journal.frames_per_update, journal.ranges_per_update):
            frames = [[PriorFrame.of(prior, i) for i in range(done[p], done[p] + n)]
                      for p, (prior, n) in enumerate(zip(given, per_person))]
            done += per_person
            tracker.update(frames, journal.ranges.select(slice(r0, r0 + int(k))))
            r0 += int(k)
        return tracker

    def save(self, path) -> None:
        """`gipgraph.io.tracker_file.save_tracker`: the journal to an HDF5 file, atomically."""
        from gipgraph.io.tracker_file import save_tracker

        save_tracker(self, path)

    @classmethod
    def load(cls, path) -> "GroupTracker":
        """`gipgraph.io.tracker_file.load_tracker`: a saved tracker, replayed."""
        from gipgraph.io.tracker_file import load_tracker

        return load_tracker(path)

    def root_covariances(self) -> list[np.ndarray] | None:
        """(K, 3, 3) marginal covariance of every keyframe root, per person, one keyframe per
        second and the last their own, the others the nearest one's (`_covariances`); None
        before the warm-up, or where keyframes left the graph without theirs (`covariances` False)."""
        if self.isam is None or (self.live_from and not self.covariances):
            return None
        self._flush()
        if self.kf_count > self.live_from:  # those still in the graph, as `_retire` keeps them
            self._covariances(list(range(self.live_from, self.kf_count)))
        return [self.kf_cov[p, :self.kf_count].copy() for p in range(len(self.ids))]

    def solution(self, priors: list[PersonPrior], trans: list[np.ndarray], covariance: bool = True):
        """graph.solve.Solution of `trans` (from `finish`) on the priors' frames: covariances of the
        nearest keyframe roots (with `covariance`), the update times and counts as stats."""
        from gipgraph.graph.solve import Solution, frame_covariances

        covs = [None] * len(priors)
        if covariance and (kf_covs := self.root_covariances()) is not None:
            covs = frame_covariances(priors, self._keyframes(), kf_covs)
        ms = np.asarray(self.update_ms)
        stats = {"keyframes": self.kf_count, "ranges_used": self.rows_used, "updates": len(ms),
                 "update_ms_mean": float(ms.mean()), "update_ms_p95": float(np.percentile(ms, 95)),
                 "update_ms_max": float(ms.max()), "warmup_retries": float(self.warmup_retries)}
        return Solution(trans, covs, self.offsets, stats)

    # -- internals ------------------------------------------------------------------------
    def _t0(self) -> float:
        return max(s.field("t")[0] for s in self.streams)

    def _half(self) -> float:
        return 0.5 / self.cfg.keyframe_hz

    def _time(self, k):  # keyframe index (or array of them) -> time
        return self._t0() + k / self.cfg.keyframe_hz

    def _now(self) -> float:
        """The time up to which everybody's frames are in: the oldest newest frame of the people
        who are not dark (`online_dark_s` behind the newest of all)."""
        newest = np.array([s.frames.last("t") for s in self.streams])
        dark = self.cfg.online_dark_s
        return float(newest[newest >= newest.max() - dark].min()) if dark > 0 else float(newest.min())

    def _with_ranges(self, now: float) -> float:
        """The time up to which the ranges are in as well as the frames (which are in up to
        `now`): `ranges_reach`, rows within half a keyframe step of the frames being on time;
        before any row has come there is nothing to wait for."""
        if not np.isfinite(self._range_t):
            return now
        return ranges_reach(now, self._range_t, self.cfg.online_range_wait_s, self._half())

    def _back_at(self, p: int, k: int) -> float | None:
        """When person p came back from a gap in their frames, if keyframe k is their first
        after it (the step from keyframe k-1 crosses the gap); else None."""
        t = self.streams[p].field("t")
        f0 = self.kf_frames[p, k - 1]
        f1 = self.streams[p].nearest(self._time(k))
        if f1 <= f0:
            return None
        steps = np.diff(t[f0:f1 + 1])
        gap = int(np.argmax(steps))
        return float(t[f0 + gap + 1]) if steps[gap] > self.cfg.gap_s else None

    def _returns(self, k: int) -> list[float | None]:
        """Per person, when they came back from a gap if keyframe k is their first after it
        (`_back_at`); all None when nobody is searched for again (online_replace_s 0)."""
        if self.cfg.online_replace_s <= 0:
            return [None] * len(self.ids)
        return [self._back_at(p, k) for p in range(len(self.ids))]

    def _waiting(self, back: list[float | None], now: float) -> bool:
        """Whether the next keyframe waits: somebody back from a gap at it (`back`, from
        `_returns`) has not yet been back `online_replace_s`, so their ranges cannot place them yet."""
        times = [b for b in back if b is not None]
        return bool(times) and now < max(times) + self.cfg.online_replace_s

    def _keyframes(self) -> Keyframes:
        return Keyframes(self._time(np.arange(self.kf_count)), list(self.kf_frames[:, :self.kf_count]))

    def _grow(self, k: int) -> None:
        if k >= self.roots.shape[1]:
            cap = max(64, 2 * k)
            more = cap - self.roots.shape[1]
            self.kf_frames = np.concatenate([self.kf_frames, np.zeros((len(self.ids), more), dtype=np.int64)], axis=1)
            self.roots = np.concatenate([self.roots, np.zeros((len(self.ids), more, 3))], axis=1)
            self.sensors = np.concatenate([self.sensors, np.zeros((len(self.ids), more, 6, 3))], axis=1)
            self.kf_cov = np.concatenate([self.kf_cov, np.zeros((len(self.ids), more, 3, 3))], axis=1)

    def _initialise(self, now: float) -> bool:
        """Offset search and one batch solve on the buffered stretch, then iSAM2 takes over;
        False (nothing kept, the rows left buffered) where the solve leaves more than
        `warmup_outlier_share` of the between-person ranges beyond their kernel's threshold and
        `warmup_max_s` has not yet passed."""
        from gipgraph.graph.solve import between_outliers, full_values, local_solve, start_positions
        from gipgraph.runtime import one_blas_thread

        priors = [s.prior() for s in self.streams]
        count = int(np.floor((now - self._half() - self._t0()) * self.cfg.keyframe_hz)) + 1
        if count < 3:
            raise ValueError("GroupTracker: the warm-up needs at least three keyframes; raise warmup_s")
        cut = self._time(count - 1) + self._half()
        ranges = self.rows.peek(-np.inf, cut)
        # Keyframes 0..count-1 exactly: cut the priors at the last keyframe's nearest frame.
        ends = [min(s.nearest(self._time(count - 1)) + 2, s.n) for s in self.streams]  # one frame past it
        batch = [pr.cut(0, e) for pr, e in zip(priors, ends)]
        with one_blas_thread():  # as the batch solve (solve.solve_graph): small blocks, faster on one
            start, self.offsets = start_positions(batch, ranges, self.anchors, self.cfg)
            local = local_solve(batch, ranges, start, self.anchors, self.cfg)
            share = between_outliers(local) if self.cfg.warmup_outlier_share > 0 else 0.0
        if share > self.cfg.warmup_outlier_share and now - self._t0() < self.cfg.warmup_max_s:
            self.warmup_retries += 1
            return False
        self.rows.take_before(cut)
        problem, result = local.problem, full_values(local.result)
        self.bias = local.bias  # taken off every later row too (`_build`)
        # who has a velocity-bias state: as the warm-up's problem had it, for the whole session
        self.biased = [result.exists(keys.velocity_bias(p, 0)) for p in range(len(self.ids))]
        kf = problem.keyframes
        self._grow(len(kf.t))
        self.kf_count = len(kf.t)  # make_keyframes puts keyframe k at _time(k) too
        self.kf_frames[:, :self.kf_count] = np.stack(kf.frames)
        self.isam = _Smoother(self.cfg)
        stamps = {key: self._stamp(k) for key in result.keys() if (k := keys.keyframe_of(key)) is not None}
        self.isam.update(problem.graph, result, {**stamps, **self._kept(self._stamp(self.kf_count - 1))})
        self.rows_used += problem.n_rows
        self._refresh(result)
        return True

    def _stamp(self, k: int) -> float:
        """Keyframe k's stamp in the smoother (seconds from the start, chunked)."""
        return self.isam.stamp(self._time(k) - self._t0()) if self.isam.lag else 0.0

    def _kept(self, now: float) -> dict[int, float]:
        """The keys that never leave the graph (floor, anchors), stamped `now`: the newest
        keyframe's stamp, which is what the smoother takes for the current time."""
        if not self.isam.lag:
            return {}
        kept = [keys.anchor(a) for a in range(len(self.anchors))]
        if self.cfg.floor_sigma > 0:
            kept.append(keys.floor())
        return {key: now for key in kept}

    def _retire(self, now: float) -> None:
        """Keep the last estimate (and covariance) of the keyframes that the next update, whose
        newest stamp is `now`, marginalises: those stamped more than the lag before it
        (covariances: `_covariances`)."""
        leaving = []
        while self.live_from < self.kf_count and self._stamp(self.live_from) < now - self.isam.lag:
            leaving.append(self.live_from)
            self.live_from += 1
        if not leaving:
            return
        values = self.isam.estimate()
        for k in leaving:
            for p in range(len(self.ids)):
                self.roots[p, k] = values.atPoint3(keys.root(p, k))
        if self.covariances:
            self._covariances(leaving)

    def _covariances(self, ks: list[int]) -> None:
        """The root covariances of keyframes ks (in the graph, ascending) into kf_cov. A marginal
        covariance deep in the window costs milliseconds (16-18 ms for 8 people), so one keyframe
        per second and the last get their own and the others between take the nearest one's."""
        every = max(1, int(round(self.cfg.keyframe_hz)))
        sampled = sorted({k for k in ks if k % every == 0} | {ks[-1]})
        for k in sampled:
            for p in range(len(self.ids)):
                self.kf_cov[p, k] = self.isam.covariance(keys.root(p, k))
        near = np.asarray(sampled)[nearest_index(np.asarray(sampled, dtype=np.float64), ks)]
        self.kf_cov[:, ks] = self.kf_cov[:, near]

    def _due(self, now: float) -> bool:
        """Whether the ranges around the next keyframe (kf_count) are all in by `now`."""
        return self._time(self.kf_count) + self._half() <= now

    def _advance(self, now: float) -> None:
        """Bring the graph up to `now`. Fed frame by frame (a keyframe every 12 frames at 60 Hz),
        each keyframe's work is spread over four calls, one step each: on the call where its
        ranges are in, its roots are predicted and its rows moved and reduced (`_build`); on the
        next its factors are made (`_make`), then they go into iSAM2 (`_apply`), then its roots'
        estimates are read (`_read`, a back-substitution), so no call pays for more than one step.
        Where a keyframe is due before the last one is done (frames fed in blocks, a return from a
        gap) the call catches up: every due keyframe is done at once but the newest, which is
        built and waits. The graph and every estimate are the same as doing it all at once;
        `current()` sees a new keyframe three calls later (until then it is the last one's
        estimate plus the prior's motion, as between keyframes)."""
        if self._step() and not self._due(now):
            return
        self._flush()
        while self._due(now):
            back = self._returns(self.kf_count)
            if self._waiting(back, now):
                return
            built = self._build(back)
            if not self._due(now):
                self._pending = built
                return
            self._complete(built)

    def _complete(self, built: "_Keyframe") -> None:
        """All of a built keyframe's remaining steps at once."""
        self._make(built)
        self._apply(built)
        self._read()

    def _step(self) -> bool:
        """One step of the keyframe `_advance` left unfinished (make its factors, apply them, or
        read its estimate); whether there was one."""
        if self._pending is not None:
            if self._pending.graph is None:
                self._make(self._pending)
            else:
                built, self._pending = self._pending, None
                self._apply(built)
            return True
        if self._unread is not None:
            self._read()
            return True
        return False

    def _flush(self) -> None:
        """Finish the keyframe that `_advance` left unfinished, if any."""
        while self._step():
            pass

    def _build(self, back: list[float | None] | None = None) -> "_Keyframe":
        """Keyframe k = kf_count: its roots predicted (the last estimate plus the prior's motion,
        or placed again after a gap), its sensor points, its range rows moved and reduced; `back`:
        `_returns(k)` where the caller has it. `_make` and `_apply` then put it into iSAM2."""
        k = self.kf_count
        self._grow(k + 1)
        self.kf_count += 1
        priors = [s.prior() for s in self.streams]
        back = back if back is not None else self._returns(k)
        for p, s in enumerate(self.streams):
            self.kf_frames[p, k] = s.nearest(self._time(k))
            f0, f1 = self.kf_frames[p, k - 1], self.kf_frames[p, k]
            self.roots[p, k] = self.roots[p, k - 1] + priors[p].trans[f1] - priors[p].trans[f0]
        for p in [p for p, b in enumerate(back) if b is not None]:
            self.roots[p, k] = self._replace(p, k, priors, back[p], back)
        for p in range(len(self.ids)):
            self.sensors[p, k] = self.roots[p, k] + priors[p].sensor_offsets[self.kf_frames[p, k]]
        # With a between-person stride a pair has a factor at every stride-th keyframe only: its
        # rows wait in the buffer for that keyframe and are moved to it there, as in the batch.
        stride = between_stride(self.cfg, len(self.ids))
        rows = self.rows.take_before(self._time(k) + self._half(),
                                     (lambda r: active_at(r, k, stride)) if stride > 1 else None)
        reduced, used = keyframe_rows(priors, rows, self._keyframes(), k, self.sensors, self.anchors, self.cfg)
        if self.bias is not None:
            reduced = rows_less_bias(reduced, self.bias, len(self.ids))
        return _Keyframe(k, reduced, used)

    def _make(self, built: "_Keyframe") -> None:
        """The factors and new values of a built keyframe, from its rows."""
        priors = [s.prior() for s in self.streams]
        built.graph, built.values = keyframe_factors(priors, built.rows, self._keyframes(), built.k, self.roots,
                                                     self.sensors, self.cfg, self.biased)

    def _apply(self, built: "_Keyframe") -> None:
        """A built keyframe into iSAM2 (the keyframes older than the lag leave first); `_read`
        then takes its roots' estimates."""
        now = self._stamp(built.k)
        if self.isam.lag:
            self._retire(now)
        self.isam.update(built.graph, built.values, {**{key: now for key in built.values.keys()}, **self._kept(now)})
        self.rows_used += built.used
        self._unread = built.k

    def _read(self) -> None:
        """The estimates of the roots of the keyframe last applied into the arrays."""
        k, self._unread = self._unread, None
        for p in range(len(self.ids)):
            self.roots[p, k] = self.isam.point(keys.root(p, k))

    def _replace(self, p: int, k: int, priors: list[PersonPrior], since: float, back: list) -> np.ndarray:
        """Person p's root at keyframe k, their first after a gap: where the offset search over
        their ranges of the `online_replace_s` since `since` to the people placed (not coming
        back themselves) and to anchors puts it, where that explains those ranges better than the
        tracker's own guess (roots[p, k]) refined on them; that refined guess otherwise."""
        from gipgraph.graph.offsets import search_from
        from gipgraph.graph.ranges import ANCHOR, prior_points

        r = self.rows.peek(since, since + self.cfg.online_replace_s)
        mine = (r.pa == p) | (r.pb == p)
        r = r.select(mine & ~((r.pa == p) & (r.pb == p)))  # to other people and anchors
        partner = np.where(r.pa == p, r.pb, r.pa)
        own_j, other_j = np.where(r.pa == p, r.ja, r.jb), np.where(r.pa == p, r.jb, r.ja)
        usable = np.array([q == ANCHOR or back[q] is None for q in partner], dtype=bool)
        r, partner, own_j, other_j = r.select(usable), partner[usable], own_j[usable], other_j[usable]
        guess = self.roots[p, k]
        if len(r) < 8:
            return guess
        f = self.kf_frames[p, k]
        own = prior_points(priors[p], r.t, own_j) - priors[p].trans[f]  # sensors relative to the root at keyframe k
        other = np.empty((len(r), 3))
        for q in np.unique(partner):
            m = partner == q
            if q == ANCHOR:
                other[m] = self.anchors[other_j[m]]
            else:  # q as the tracker has it now: its latest keyframe plus its prior's motion since
                fq = self.kf_frames[q, k - 1]
                other[m] = self.roots[q, k - 1] - priors[q].trans[fq] + prior_points(priors[q], r.t[m], other_j[m])
        return search_from(guess, own, other, r.d, self.cfg.offsets)

    def _refresh(self, values: gtsam.Values | None = None) -> None:
        """Copy the current solution of every keyframe root still in the graph into the arrays."""
        values = values if values is not None else self.isam.estimate()
        for p in range(len(self.ids)):
            for k in range(self.live_from, self.kf_count):
                self.roots[p, k] = values.atPoint3(keys.root(p, k))
