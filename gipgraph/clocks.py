"""Each person's IMU clock against the UWB clock, estimated from their own ranges.

A person's IMU device stamps its frames on its own clock; the ranges keep the UWB clock. The
distances between one person's own sensors change with their pose (a swinging arm, a stride),
so the pose a prior reads from the IMUs predicts those distances on the IMU clock, and the
same-person ranges measure them on the UWB clock: the lag that best lines the two up is the
offset between the clocks. `estimate_offsets` finds it per person (a grid over
+-`max_offset_s`, refined; per window where the session is long, and a line through the
windows' lags for a clock that drifts); `synchronised` puts the session on the UWB clock.
Before all that, `regular_stamps` takes the jitter out of each person's frame stamps: an IMU
samples at a steady rate, and stamps that wander around it (arrival times) would otherwise reach
every step the priors integrate.

Cost per candidate lag: the mean absolute residual of the person's same-person rows against the
predicted distances at the lagged time, after each pair's mean residual is taken out (a network
gets a limb length wrong by a constant; that is not a lag). A lag is applied only where it lowers
that cost clearly (`min_gain`): a person standing still predicts the same distance at every lag.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from gipgraph.buffers import Growing
from gipgraph.constants import WORKING_FPS
from gipgraph.graph.config import ClockConfig
from gipgraph.graph.ranges import frame_positions
from gipgraph.runtime import thread_map


@dataclass(frozen=True)
class ClockFit:
    """One person's IMU clock against the UWB clock: t_uwb = t_imu - (offset + drift * t_imu)."""

    offset_s: float = 0.0
    drift: float = 0.0  # s per s
    windows: int = 0  # windows whose lag was clear enough to count (0: nothing applied)

    def lag(self, t: np.ndarray) -> np.ndarray:
        return self.offset_s + self.drift * t

    def largest(self, t: np.ndarray) -> float:
        """The largest |lag| over the span of the clock t (s)."""
        return float(np.abs(self.lag(t[[0, -1]])).max())

    def __add__(self, other: "ClockFit") -> "ClockFit":
        """This fit, then `other` found on the clock it made (lags that small add)."""
        return ClockFit(self.offset_s + other.offset_s, self.drift + other.drift, max(self.windows, other.windows))


def _pair_distances(sensors: np.ndarray, ja: np.ndarray, jb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The predicted distance series (pairs, N) of each same-person pair (ja, jb) that rows range,
    |sensor a - sensor b| of sensors (N, 6, 3), and each row's pair (index into them)."""
    pairs, inverse = np.unique(ja * 8 + jb, return_inverse=True)
    a, b = pairs // 8, pairs % 8
    return np.linalg.norm(sensors[:, a] - sensors[:, b], axis=2).T, inverse


def _cost(lags: np.ndarray, t_imu: np.ndarray, predicted: np.ndarray, pair: np.ndarray, t: np.ndarray,
          d: np.ndarray) -> np.ndarray:
    """Mean absolute residual, each pair's mean taken out, of the rows (t on the UWB clock, d)
    against the predicted distances at t + lag, for every lag."""
    n_pairs, counts = len(predicted), np.bincount(pair, minlength=len(predicted)).clip(1)
    out = np.empty(len(lags))
    for i, lag in enumerate(lags):
        pos = frame_positions(t_imu, t + lag)
        lo = np.floor(pos).astype(np.int64).clip(0, predicted.shape[1] - 2)
        w = pos - lo
        r = d - ((1 - w) * predicted[pair, lo] + w * predicted[pair, lo + 1])
        r -= (np.bincount(pair, r, minlength=n_pairs) / counts)[pair]
        out[i] = np.abs(r).mean()
    return out


def _best_lag(t_imu, predicted, pair, t, d, cfg: ClockConfig, coarse_stride: int = 1) -> tuple[float, bool]:
    """The lag of least cost (s) on a coarse grid (every `coarse_stride`-th row) then a fine one
    around it, and whether it lowers the cost at lag 0 by at least cfg.min_gain (relative)."""
    coarse = np.arange(-cfg.max_offset_s, cfg.max_offset_s + 1e-9, cfg.coarse_step_s)
    every = slice(None, None, coarse_stride)
    cost = _cost(coarse, t_imu, predicted, pair[every], t[every], d[every])
    centre = coarse[int(np.argmin(cost))]
    fine = centre + np.arange(-cfg.coarse_step_s, cfg.coarse_step_s + 1e-9, cfg.fine_step_s)
    fine_cost = _cost(fine, t_imu, predicted, pair, t, d)
    k = int(np.argmin(fine_cost))
    best = fine[k]
    if 0 < k < len(fine) - 1:  # the parabola through the minimum and its neighbours
        c0, c1, c2 = fine_cost[k - 1:k + 2]
        denom = c0 - 2 * c1 + c2
        if denom > 0:
            best += 0.5 * cfg.fine_step_s * (c0 - c2) / denom
    at_zero = _cost(np.zeros(1), t_imu, predicted, pair, t, d)[0]
    return float(best), bool(fine_cost[k] < (1.0 - cfg.min_gain) * at_zero)


def estimate_offset(t: np.ndarray, sensors: np.ndarray, own: tuple, cfg: ClockConfig) -> ClockFit:
    """One person's clock fit from where their IMUs put their sensors (N, 6, 3) at the frames t
    (the IMU clock) and their same-person ranges own = (t, sensor a, sensor b, d) on the UWB clock
    (`Session.own_ranges`)."""
    row_t, ja, jb, d = own
    if len(row_t) < cfg.min_rows or len(t) < 2:
        return ClockFit()
    predicted, pair = _pair_distances(sensors, ja, jb)
    first, last = float(row_t.min()), float(row_t.max())
    n_windows = max(1, int((last - first) // cfg.window_s)) if cfg.window_s > 0 else 1
    edges = np.linspace(first, last + 1e-9, n_windows + 1)
    centres, lags = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (row_t >= lo) & (row_t < hi)
        if sel.sum() < cfg.min_rows:
            continue
        lag, clear = _best_lag(t, predicted, pair[sel], row_t[sel], d[sel], cfg)
        if clear:
            centres.append(0.5 * (lo + hi))
            lags.append(lag)
    if not lags:
        return ClockFit()
    centres, lags = np.array(centres), np.array(lags)
    if len(lags) < 3:  # too few windows to see a drift: one offset
        return ClockFit(float(np.median(lags)), 0.0, len(lags))
    # a line through the windows' lags, robust to a window that locked onto the wrong lag
    slope, intercept = _theil_sen(centres, lags)
    return ClockFit(float(intercept), float(slope), len(lags))


class LiveClock:
    """One person's IMU clock against the UWB clock as their frames arrive (net/live.LivePriors).

    `stamp` puts each frame pushed on the UWB clock, t - lag. `add` keeps the frames emitted
    since the lag last changed, with where their IMUs put the sensors. Once they span `span_s`,
    and every `every_s` after (the first a fraction `turn` of that later, so that people take
    turns), `refit` finds the lag left over against the same-person rows (estimate_offset's
    cost, over the newest `window_s`) and, where it is clear, aims the lag at it. The lag is
    slewed, at most `slew` of a frame step per frame, so that the stamps stay in order. Refits go
    on, as the network then reads ranges better lined up (the offline estimate's rounds) and a
    drifting clock moves on. A refit takes about 20 ms on a 2-core machine (15 s of frames, 8,500
    rows, every 4th on the coarse grid). `sensors_of`: the sensors (n, 6, 3) of the frames kept,
    from what `add` was given besides their stamps (keywords), worked out at each refit so that
    it can average over them (`ClockConfig.pose_smooth_s`); None: `add` is given the sensors
    (`sensors=`)."""

    def __init__(self, cfg: ClockConfig, span_s: float = 10.0, every_s: float = 5.0, window_s: float = 15.0,
                 turn: float = 0.0, slew: float = 0.25, sensors_of=None) -> None:
        self.cfg, self.span_s, self.every_s, self.window_s, self.turn = cfg, span_s, every_s, window_s, turn
        self.slew = slew
        self.sensors_of = sensors_of or (lambda sensors: sensors)
        self.lag = self.target = 0.0
        self.refits = 0  # refits that moved the target
        self._due = -np.inf
        self._since = -np.inf  # the UWB time from which frames carry the lag that is aimed at
        self._frames = self._empty()

    def _empty(self) -> Growing:
        return Growing({"t": np.float64}, keep_last=int(np.ceil(self.window_s * WORKING_FPS)))

    def stamp(self, t: float, step: float) -> float:
        """The UWB time of a frame stamped t on the IMU clock, step (s) its nominal frame step."""
        if self.lag != self.target:
            move = self.target - self.lag
            self.lag = self.target if abs(move) <= self.slew * step else self.lag + np.sign(move) * self.slew * step
            self._since = np.inf if self.lag != self.target else t - self.lag
        return t - self.lag

    def add(self, t: np.ndarray, **frames: np.ndarray) -> None:
        """Frames emitted (their UWB stamps) and what `sensors_of` makes where their IMUs put the
        sensors of (`sensors=` (n, 6, 3) by default, any common origin: `pose_fit.imu_bone_sensors`);
        those stamped while the lag was still moving are not kept."""
        keep = t >= self._since
        if not keep.any():
            return
        if not len(self._frames):
            self._due = float(t[keep][0]) + self.span_s + self.turn * self.every_s
        self._frames.extend(t=t[keep], **{name: v[keep] for name, v in frames.items()})

    def refit(self, rows: np.ndarray) -> bool:
        """Aim the lag at what the kept frames and rows (R, 4): (t, sensor a, sensor b, d), UWB
        clock, make of it, when due. True where the target moved."""
        if not len(self._frames) or self._frames.last("t") < self._due:
            return False
        cfg = self.cfg
        t = self._frames.view("t")
        self._due = float(t[-1]) + self.every_s
        keep = t >= t[-1] - self.window_s
        t = t[keep]
        # rows whose every candidate lag falls inside the frames
        rows = rows[(rows[:, 0] >= t[0] + cfg.max_offset_s) & (rows[:, 0] <= t[-1] - cfg.max_offset_s)]
        if len(rows) < cfg.min_rows:
            return False
        sensors = self.sensors_of(**{name: self._frames.view(name)[keep] for name in self._frames.data if name != "t"})
        predicted, pair = _pair_distances(sensors, rows[:, 1].astype(np.int64), rows[:, 2].astype(np.int64))
        left, clear = _best_lag(t, predicted, pair, rows[:, 0], rows[:, 3], cfg, coarse_stride=4)
        if not clear:
            return False
        target = self.lag + left if abs(self.lag + left) >= cfg.min_offset_s else 0.0
        if abs(target - self.target) < cfg.fine_step_s:
            return False
        self.target, self.refits, self._since, self._frames = target, self.refits + 1, np.inf, self._empty()
        return True


def _theil_sen(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    from scipy.stats import theilslopes

    slope, intercept, _, _ = theilslopes(y, x)
    return float(slope), float(intercept)


def estimate_offsets(session, sensors: list[np.ndarray], cfg: ClockConfig) -> dict[str, ClockFit]:
    """Each person's ClockFit (by id) from where their IMUs put their sensors (per person (N, 6, 3)
    on their frames, `pose_fit.imu_bone_sensors`) and their same-person ranges; people whose lag
    is not clear, or under cfg.min_offset_s all along, get ClockFit() (nothing applied)."""
    def fit_of(args) -> ClockFit:
        person, where, own = args
        fit = estimate_offset(person.t, where, own, cfg)
        return fit if fit.largest(person.t) >= cfg.min_offset_s else ClockFit()

    # people side by side (`runtime.thread_map`)
    fits = thread_map(fit_of, zip(session.people, sensors, session.own_ranges()))
    return {person.id: fit for person, fit in zip(session.people, fits)}


# A step longer than this many median steps is a gap (frames lost), where a run of steady
# sampling ends; stamps that stray from their run's line by more than _REGULAR_RMS median steps
# (rms) are kept as they are: that stream is not sampled at a steady rate.
# Runs within _STEADY_RMS of their line are steady already, and keep their stamps to the bit.
_GAP_STEPS, _REGULAR_RMS, _STEADY_RMS = 1.9, 0.25, 1e-6


def regular_stamps(t: np.ndarray) -> np.ndarray:
    """The frame stamps t (strictly increasing) with their jitter taken out: within each run of
    frames between gaps, the least-squares line through (frame number, stamp), which keeps a
    clock's offset and drift; a run of fewer than 3 frames, one whose stamps stray from their
    line by more than _REGULAR_RMS median steps, or one already steady keeps its stamps. t
    itself where nothing changes."""
    if len(t) < 3:
        return t
    steps = np.diff(t)
    step = float(np.median(steps))
    out, changed = np.array(t, dtype=np.float64), False
    for run in np.split(np.arange(len(t)), np.flatnonzero(steps > _GAP_STEPS * step) + 1):
        if len(run) < 3:
            continue
        k = np.arange(len(run), dtype=np.float64)
        slope, intercept = np.polyfit(k, out[run], 1)
        line = intercept + slope * k
        stray = np.sqrt(np.mean((out[run] - line) ** 2))
        if _STEADY_RMS * step < stray <= _REGULAR_RMS * step:
            out[run], changed = line, True
    return out if changed and np.all(np.diff(out) > 0) else t


def _restamped(session, stamp):
    """A shallow copy of the session with each person's frame stamps, and their truth's (the
    person's new array where the truth shares their stamps), replaced by stamp(person, t); a
    person for whom stamp returns t itself keeps their arrays."""
    out = copy.copy(session)
    out.people = []
    for p in session.people:
        t = stamp(p, p.t)
        if t is not p.t:
            old, p = p.t, copy.copy(p)
            p.t = t
            if p.truth is not None:
                p.truth = copy.copy(p.truth)
                p.truth.t = t if np.array_equal(p.truth.t, old) else stamp(p, p.truth.t)
        out.people.append(p)
    return out


def regularised(session):
    """A shallow copy of the session whose people's frame stamps (and their truth's) are
    `regular_stamps`; the people whose stamps do not change keep their arrays."""
    return _restamped(session, lambda p, t: regular_stamps(t))


def synchronised(session, fits: dict[str, ClockFit]):
    """A shallow copy of the session whose people (and their truth, on the same clock) are on the
    UWB clock: t - lag(t). People with no fit, or ClockFit(), keep their arrays."""
    def stamp(person, t: np.ndarray) -> np.ndarray:
        fit = fits.get(person.id, ClockFit())
        return t - fit.lag(t) if fit.windows else t

    return _restamped(session, stamp)
