"""Build one factor graph for N people from their priors and every UWB range.

Variables per person p and keyframe k: the root r[p, k] (SMPL translation, shared frame) and,
where ranges touch them, the sensor points s[p, k, j]. Keyframes run at `keyframe_hz` on one
clock for everybody; the priors carry the motion between keyframes.

Each range row is moved to its nearest keyframe with the prior's motion over the gap
(d' = d - u . (dP_a - dP_b), u the unit vector between the two sensors at the initial
estimate), then rows of one pair and keyframe are reduced to their median (config
`range_reduce = "median"`, taking the `range_quantile` of each bin, sigma scaled by 1.25/sqrt(n)) or kept one factor each ("none").

A `Problem` keeps what its factors are built from (rows, offsets, the factors on roots), so the
batch LM takes the range and offset terms as arrays (graph/schur.py) and the gtsam range factors
are built only where a graph is asked for (`Problem.graph`: the online tracker's start, tests).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import gtsam
import numpy as np

from gipgraph.constants import N_SENSORS
from gipgraph.factors import noise as fnoise
from gipgraph.factors.floor import floor_anchor, floor_factor, floor_noise
from gipgraph.factors.priors import contact_prior, displacement_prior, gauge, offset_prior
from gipgraph.factors.range import anchor_prior, sensor_range
from gipgraph.factors.smoothness import second_difference, weighted_sum
from gipgraph.graph import keys
from gipgraph.graph.config import SolverConfig, between_stride
from gipgraph.graph.ranges import ANCHOR, Ranges, bin_runs, frame_positions
from gipgraph.graph.schur import KERNEL_CODES, Estimate, SensorTerms
from gipgraph.inertial import second_difference_weights
from gipgraph.runtime import thread_map


@dataclass
class Keyframes:
    t: np.ndarray  # (K,) shared keyframe times
    frames: list[np.ndarray]  # per person: (K,) index of the prior frame nearest each keyframe


@dataclass(frozen=True)
class RangeFactors:
    """The robust range factors of a graph as arrays (M,): the keys of their two ends, the
    distance each holds, its sigma and its kernel's threshold in sigmas (inf: no kernel)."""

    key_a: np.ndarray
    key_b: np.ndarray
    d: np.ndarray
    sigma: np.ndarray
    k: np.ndarray

    def __len__(self) -> int:
        return len(self.d)

    def outliers(self, values: gtsam.Values) -> int:
        """How many whitened residuals |d - |a - b|| / sigma at `values` lie beyond their threshold."""
        a, b = keys.points_at(values, self.key_a), keys.points_at(values, self.key_b)
        r = np.abs(self.d - np.linalg.norm(a - b, axis=1)) / self.sigma
        return int(np.count_nonzero(r > self.k))


@dataclass(frozen=True)
class ReducedRanges:
    """Range rows reduced to one per sensor pair and keyframe (or kept one by one), each a
    factor to be: its ends (person pa, sensor ja; person pb or ANCHOR, sensor or anchor jb), its
    keyframe k, distance d (the range_quantile of the rows, motion-corrected) and row count."""

    pa: np.ndarray
    ja: np.ndarray
    pb: np.ndarray
    jb: np.ndarray
    k: np.ndarray
    d: np.ndarray
    count: np.ndarray

    def __len__(self) -> int:
        return len(self.d)

    def select(self, mask: np.ndarray) -> "ReducedRanges":
        return ReducedRanges(*(getattr(self, f.name)[mask] for f in dataclasses.fields(self)))

    @property
    def between(self) -> np.ndarray:
        return (self.pa != self.pb) & (self.pb != ANCHOR)

    def sensor_points(self) -> np.ndarray:
        """(M, 3) the distinct (person, keyframe, sensor) variables these rows touch, keyframe-major
        (by keyframe, then person, then sensor)."""
        person = self.pb != ANCHOR
        p = np.concatenate([self.pa, self.pb[person]]).astype(np.int64)
        k = np.concatenate([self.k, self.k[person]]).astype(np.int64)
        j = np.concatenate([self.ja, self.jb[person]]).astype(np.int64)
        if not len(p):
            return np.zeros((0, 3), dtype=np.int64)
        span = int(p.max()) + 1  # one int per (keyframe, person, sensor), in their lexicographic order
        key = np.unique((k * span + p) * N_SENSORS + j)
        return np.stack([key // N_SENSORS % span, key // (span * N_SENSORS), key % N_SENSORS], axis=1)


@dataclass(frozen=True)
class Stage:
    """What one LM solve of a problem takes: its range rows (the problem's own rows and its
    between-person rows, thinned or not) with each row's sigma, kernel (schur.KERNEL_CODES)
    and kernel threshold k in sigmas, and whether the floor factors join."""

    rows: ReducedRanges
    sigma: np.ndarray
    kernel: np.ndarray
    k: np.ndarray
    floor: bool


@dataclass(frozen=True)
class BuiltRows:
    """The reduced range rows of a problem as `build_problem` made them, without its factors,
    start or stages: what a rebuild takes (`build_problem`'s rows_of) and the radio-bias rounds
    read (graph/range_bias.py), held without keeping the rest of that problem alive (at 8 people x
    120 s the first problem's stages and factor graphs were ~60 MB of the solve's peak)."""

    keyframes: Keyframes
    n_rows: int
    own: ReducedRanges
    between: ReducedRanges
    sensor_points: np.ndarray


@dataclass
class Problem:
    """One batch problem, kept as what its factors are built from, so that each stage of the
    solve takes the ones it needs and the whole gtsam graph is built only where it is asked for.

    rest: the factors on roots alone (motion priors, gauge or anchor priors, the floor's own
    prior); floor: each root's height above the floor (it joins after the convex stage);
    sensor_points (M, 3) person, keyframe, sensor of every sensor variable (keyframe-major), with
    its offset prior: offsets (M, 3), offset_sigma (M,); own: the reduced within-person and anchor
    rows, between: the reduced between-person rows; cfg: the noise of each kind of row; anchors
    (A, 3): the fixed anchors' positions."""

    keyframes: Keyframes
    start: Estimate  # the initial values: roots, floor and anchors as gtsam Values, sensor points as an array
    n_rows: int  # range rows used
    rest: gtsam.NonlinearFactorGraph
    floor: gtsam.NonlinearFactorGraph
    sensor_points: np.ndarray
    offsets: np.ndarray
    offset_sigma: np.ndarray
    own: ReducedRanges
    between: ReducedRanges
    cfg: SolverConfig
    anchors: np.ndarray  # (A, 3) fixed anchor positions
    motion: gtsam.NonlinearFactorGraph | None = None  # the motion priors among rest (`build_problem`'s motion_of)

    def stage(self, cfg: SolverConfig | None = None, thin: int = 1, floor: bool = True) -> Stage:
        """The rows under cfg's noise (default: the problem's), every thin-th between-person
        row (staggered over pairs and keyframes), with or without the floor."""
        rows = self.between
        if thin > 1:
            rows = rows.select((_pair_phase(rows.pa, rows.ja, rows.pb, rows.jb) + rows.k) % thin == 0)
        rows = concat_rows(self.own, rows)
        return Stage(rows, *row_noise(rows, cfg or self.cfg), floor)

    @functools.cached_property
    def initial(self) -> gtsam.Values:
        """The initial values as one gtsam Values (gtsam's LM, the tracker's start, tests)."""
        return self.start.values()

    @functools.cached_property
    def final(self) -> Stage:
        return self.stage()

    def built_rows(self) -> BuiltRows:
        return BuiltRows(self.keyframes, self.n_rows, self.own, self.between, self.sensor_points)

    def factor_graph(self, stage: Stage) -> tuple[gtsam.NonlinearFactorGraph, RangeFactors]:
        """The stage as gtsam factors: rest, floor (if the stage has it), offset priors and one
        robust RangeFactor3 per row."""
        graph = gtsam.NonlinearFactorGraph()
        graph.push_back(self.rest)
        _add_offset_priors(graph, self.sensor_points, self.offsets, self.offset_sigma)
        ranges = _add_range_factors(graph, stage)
        if stage.floor:
            graph.push_back(self.floor)
        return graph, ranges

    @functools.cached_property
    def _final_graph(self) -> tuple[gtsam.NonlinearFactorGraph, RangeFactors]:
        return self.factor_graph(self.final)

    @property
    def graph(self) -> gtsam.NonlinearFactorGraph:
        """The whole graph of the final stage as gtsam factors (the online tracker starts from it)."""
        return self._final_graph[0]

    @property
    def range_factors(self) -> RangeFactors:
        return self._final_graph[1]

    def sensor_terms(self, stage: Stage) -> SensorTerms:
        """The stage's offset priors and ranges as arrays (graph/schur.py), the anchors fixed."""
        rows = stage.rows
        order = np.argsort(rows.k, kind="stable")
        rows = rows.select(order)
        a, b, far = self.row_ends(rows)
        return SensorTerms(self.sensor_points, self.offsets, self.offset_sigma, a, b, far, rows.d,
                           stage.sigma[order], stage.kernel[order], stage.k[order])

    def row_ends(self, rows: ReducedRanges) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each row's ends: a, the index in sensor_points of end a; b, that of end b, or -1 where
        it is an anchor; far (M, 3), that anchor's position (zeros elsewhere)."""
        anchor_end = rows.pb == ANCHOR
        far = np.zeros((len(rows), 3))
        far[anchor_end] = self.anchors[rows.jb[anchor_end]]
        a = self._point_index(rows.pa, rows.k, rows.ja)
        b = np.where(anchor_end, -1, self._point_index(np.where(anchor_end, 0, rows.pb), rows.k, rows.jb))
        return a, b, far

    def sensors_at(self, values: "gtsam.Values | Estimate") -> np.ndarray:
        """(M, 3) a solution's sensor points, in the order of sensor_points."""
        if isinstance(values, Estimate):
            return values.sensors
        return keys.points_at(values, keys.sensor_array(*self.sensor_points.T))

    def _point_index(self, p: np.ndarray, k: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Index in sensor_points of each (person, keyframe, sensor)."""
        people = len(self.keyframes.frames)
        code = lambda pp, kk, jj: (kk.astype(np.int64) * people + pp) * N_SENSORS + jj  # noqa: E731 keyframe-major
        sp = self.sensor_points
        return np.searchsorted(code(sp[:, 0], sp[:, 1], sp[:, 2]), code(p, k, j))

    @property
    def factor_count(self) -> int:
        """Factors of the final stage's graph, counted without building it."""
        return self.rest.size() + self.floor.size() + len(self.sensor_points) + len(self.final.rows)

    def root_keys(self) -> np.ndarray:
        """(P, K) the gtsam key of each root."""
        return np.array([[keys.root(p, k) for k in range(len(self.keyframes.t))]
                         for p in range(len(self.keyframes.frames))], dtype=np.uint64)

    def bias_keys(self) -> np.ndarray:
        """(B, K) the gtsam key of each velocity bias, one row per person who has the state
        (`has_bias_state`: at every keyframe or none), in person order."""
        k_count = len(self.keyframes.t)
        people = [p for p in range(len(self.keyframes.frames)) if self.start.rest.exists(keys.velocity_bias(p, 0))]
        return np.array([[keys.velocity_bias(p, k) for k in range(k_count)] for p in people],
                        dtype=np.uint64).reshape(len(people), k_count)


def make_keyframes(priors, hz: float) -> Keyframes:
    t0 = max(p.t[0] for p in priors)
    t1 = min(p.t[-1] for p in priors)
    if t1 <= t0:
        raise ValueError("the people's IMU streams do not overlap in time")
    n = max(2, int(np.floor((t1 - t0) * hz)) + 1)
    t = t0 + np.arange(n) / hz
    t = t[t <= t1 + 1e-9]
    frames = [np.clip(np.rint(np.interp(t, p.t, np.arange(len(p.t)))).astype(np.int64), 0, len(p.t) - 1) for p in priors]
    return Keyframes(t, frames)


def to_frames(prior, frames: np.ndarray, kf_t: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Solved roots at keyframes (times kf_t, nearest prior frames `frames`) -> trans (N, 3) on
    every prior frame: the prior's motion plus the keyframes' correction, linear in time."""
    corr = roots - prior.trans[frames]  # (K, 3)
    return prior.trans + np.stack([np.interp(prior.t, kf_t, corr[:, i]) for i in range(3)], axis=1)


def _initial_points(priors, start: list[np.ndarray], kf: Keyframes) -> tuple[np.ndarray, np.ndarray]:
    """Initial roots (P, K, 3) and sensors (P, K, 6, 3) in the shared frame."""
    roots = np.stack([s[f] for s, f in zip(start, kf.frames)])
    sensors = np.stack([r[:, None] + p.sensor_offsets[f] for p, r, f in zip(priors, roots, kf.frames)])
    return roots, sensors


def _pair_phase(pa: np.ndarray, ja: np.ndarray, pb: np.ndarray, jb: np.ndarray) -> np.ndarray:
    """An integer per sensor pair that staggers the pairs thinned by a stride (`between_stride`,
    `reweighted(thin=...)`), so that each keyframe keeps an even share of them."""
    return 6 * ja + jb + 7 * (pa + pb)


def active_at(ranges: Ranges, k: int, stride: int) -> np.ndarray:
    """(R,) whether each row's pair has a factor at keyframe k under a between-person stride:
    rows within people and to anchors always, a between-person pair at every stride-th keyframe
    (phases staggered as `_moved_ranges` staggers them)."""
    if stride <= 1:
        return np.ones(len(ranges), dtype=bool)
    phase = _pair_phase(ranges.pa, ranges.ja, ranges.pb, ranges.jb) % stride
    return ~ranges.between | ((k + phase) % stride == 0)


def _usable(ranges: Ranges, cfg: SolverConfig) -> np.ndarray:
    """Rows the graph takes: between people, to anchors, and within people unless switched off."""
    return ranges.between | ranges.to_anchor | (ranges.within if cfg.within_ranges else False)


def _moved_ranges(ranges: Ranges, priors, kf: Keyframes, sensors0: np.ndarray, anchors: np.ndarray,
                  between_stride: int = 1, to: int | None = None):
    """Each row at its nearest keyframe (or at keyframe `to`, all of them), its distance
    corrected for the motion over the gap.

    With between_stride m > 1, a between-person sensor pair is active at every m-th keyframe
    only, the pairs' phases staggered so that every keyframe keeps 1/m of them; each row goes to
    its pair's nearest active keyframe (no row is dropped)."""
    k, d = np.empty(len(ranges), dtype=np.int64), np.empty(len(ranges))
    # A batch with more rows than frames makes every sensor point once. A tracker's keyframe
    # (`to`) never does: its priors are the whole streams so far, and at 8 people the rows of
    # one keyframe outnumber the first 18 s of frames, where making them all (fresh memory
    # each time) took 4-35 ms a keyframe against 4 ms row by row.
    batch = to is None and len(ranges) >= sum(len(pr.t) for pr in priors)
    flat = [pr.sensors.reshape(-1, 3) for pr in priors] if batch else None

    def move(lo: int) -> None:
        rows = slice(lo, lo + _ROW_CHUNK)
        part = ranges.part(rows)
        if to is not None:
            k[rows] = to
        else:
            at = frame_positions(kf.t, part.t)
            if between_stride > 1:
                between = part.between
                phase = np.where(between, _pair_phase(part.pa, part.ja, part.pb, part.jb) % between_stride, 0)
                step = np.where(between, between_stride, 1)
                at = np.rint((at + phase) / step) * step - phase
            k[rows] = np.clip(np.rint(at), 0, len(kf.t) - 1)
        d[rows] = _moved_chunk(part, k[rows], priors, kf, sensors0, anchors, flat)

    thread_map(move, range(0, len(ranges), _ROW_CHUNK))  # chunks side by side, each its own rows
    return k, d


# Rows taken at a time where every row costs a few arrays: this VM's first touch of fresh memory
# costs ~5 ms per MB, and chunks this size reuse the same few MB (16 people x 15 s, 2.6 M rows:
# moving them 5.7 -> 1.4 s).
_ROW_CHUNK = 1 << 16


def _moved_chunk(ranges: Ranges, k: np.ndarray, priors, kf: Keyframes, sensors0: np.ndarray,
                 anchors: np.ndarray, flat: list[np.ndarray] | None = None) -> np.ndarray:
    """`_moved_ranges`' distances for rows at keyframes k; flat: each prior's sensors (N * 6, 3),
    where the caller has them (else read row by row: `PersonPrior.sensors_at`)."""
    # Both ends of every row at once (a then b): an end's point at the row's time (linear
    # between the prior's frames, as prior_points) less its point at the keyframe's frame, read
    # from the rows' frames only (a tracker's prior is its whole stream).
    n = len(ranges)
    person, sensor = np.concatenate([ranges.pa, ranges.pb]), np.concatenate([ranges.ja, ranges.jb])
    kk, times = np.concatenate([k, k]), np.concatenate([ranges.t, ranges.t])
    move = np.zeros((2 * n, 3))
    ends = np.zeros((2 * n, 3))  # the end's current estimate at the keyframe
    for p, prior in enumerate(priors):
        mine = np.flatnonzero(person == p)
        j, kp = sensor[mine], kk[mine]
        f = frame_positions(prior.t, times[mine])
        lo = np.clip(np.floor(f).astype(np.int64), 0, max(len(prior.t) - 2, 0))
        hi, w = np.minimum(lo + 1, len(prior.t) - 1), (f - lo)[:, None]
        at_key = kf.frames[p][kp]
        point = prior.sensors_at if flat is None else (lambda f, col, pts=flat[p]: pts[f * N_SENSORS + col])
        move[mine] = point(lo, j) * (1 - w) + point(hi, j) * w - point(at_key, j)
        ends[mine] = sensors0[p, kp, j]
    anchor = np.flatnonzero(person == ANCHOR)
    ends[anchor] = anchors[sensor[anchor]] if len(anchor) else ends[anchor]
    u = ends[:n] - ends[n:]
    u /= np.maximum(np.sqrt(np.einsum("ki,ki->k", u, u)), 1e-9)[:, None]
    return ranges.d - np.einsum("ki,ki->k", u, move[:n] - move[n:])


def _reduce(ranges: Ranges, k: np.ndarray, d: np.ndarray, how: str, q: float) -> ReducedRanges:
    """The rows at keyframes k with distances d, one per pair and keyframe (their q-quantile) or,
    with how "none", each on its own."""
    columns = [ranges.pa, ranges.ja, ranges.pb, ranges.jb, k]
    if how == "none":
        return ReducedRanges(*columns, d, np.ones(len(d), dtype=np.int64))
    rows, (d,), counts = bin_runs(columns, [d], q, block=4)
    return ReducedRanges(*rows.T, d, counts)


def concat_rows(*parts: ReducedRanges) -> ReducedRanges:
    return ReducedRanges(*(np.concatenate([getattr(r, f.name) for r in parts]) for f in dataclasses.fields(ReducedRanges)))


def row_noise(rows: ReducedRanges, cfg: SolverConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: (sigma, kernel code, kernel threshold k in sigmas; inf where there is no
    kernel) from cfg's noise for its kind (same person, between people, to an anchor); a row
    reduced from n > 1 rows has its sigma scaled by 1.25 / sqrt(n)."""
    kind = np.where(rows.pb == ANCHOR, 2, np.where(rows.pa == rows.pb, 0, 1))
    configs = (cfg.same, cfg.between, cfg.anchor)
    base = np.array([c.sigma for c in configs])[kind]
    sigma = base * np.where(rows.count > 1, 1.25 / np.sqrt(np.maximum(rows.count, 1)), 1.0)
    code = np.array([KERNEL_CODES[c.kernel] for c in configs])[kind]
    k = np.array([c.k if c.kernel != "none" else np.inf for c in configs])[kind]
    return sigma, code, k


_KERNEL_NAMES = {code: name for name, code in KERNEL_CODES.items()}


def _add_range_factors(graph, stage: Stage) -> RangeFactors:
    """One robust RangeFactor3 per row of the stage; returns them as a RangeFactors."""
    rows = stage.rows
    anchor_end = rows.pb == ANCHOR
    key_a = keys.sensor_array(rows.pa, rows.k, rows.ja)
    key_b = keys.sensor_array(np.where(anchor_end, 0, rows.pb), rows.k, rows.jb)
    for i in np.flatnonzero(anchor_end):
        key_b[i] = keys.anchor(int(rows.jb[i]))
    cache = {}
    for ka, kb, d, sigma, code, k in zip(key_a, key_b, rows.d.tolist(), stage.sigma.tolist(), stage.kernel.tolist(),
                                          stage.k.tolist()):
        if (sigma, code, k) not in cache:  # k is inf where the kernel is none, which reads no k
            cache[(sigma, code, k)] = fnoise.robust(1, sigma, _KERNEL_NAMES[code], k)
        graph.add(sensor_range(ka, kb, d, cache[(sigma, code, k)]))
    return RangeFactors(np.array(key_a, dtype=np.uint64), np.array(key_b, dtype=np.uint64),
                        np.asarray(rows.d, dtype=np.float64), stage.sigma, stage.k)


def _add_ranges(graph, rows: ReducedRanges, cfg: SolverConfig) -> RangeFactors:
    """One robust RangeFactor3 per reduced row under cfg's noise (the online tracker's)."""
    return _add_range_factors(graph, Stage(rows, *row_noise(rows, cfg), floor=False))


def blind_steps(prior, frames: np.ndarray, gap_s: float) -> np.ndarray:
    """(K-1,) whether the step between keyframes k-1 and k crosses a gap in the person's IMU
    stream: both keyframes fall on one frame (they lie inside the gap), or a frame step between
    them is longer than gap_s. There the prior knows nothing of the motion."""
    step = np.append(np.diff(prior.t), 0.0)  # step[n]: frame n -> n+1 (the last frame's: none)
    # the longest step over frames[k] .. frames[k+1]-1, per k (steps of equal frames are blind anyway)
    longest = np.maximum.reduceat(step, frames)[:-1] if len(frames) > 1 else np.zeros(0)
    return (np.diff(frames) == 0) | (longest > gap_s)


def motion_terms(prior, frames: np.ndarray, cfg: SolverConfig, blind: np.ndarray | None = None,
                 white: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """The displacement priors of one person between consecutive keyframes (frames (K,)):
    (displacements (K-1, 3), sigmas (K-1,)). disp_sigma[n] is the sigma of the displacement
    into frame n, so the step k-1 -> k sums frames f[k-1]+1 .. f[k] (their variances; the
    persistent error vel_bias_sigma * dt, at most `white` m/s of it where the graph's
    velocity-bias state carries the rest (`step_white`), linearly, then in quadrature); the
    sigma grows by drift fraction of the distance (the prior's own at the step's end frame, at
    least the solver's drift_fraction), plus 1 mm. Across a gap in the stream (`blind_steps`)
    the displacement is zero with sigma gap_speed times the keyframe step: whatever the person
    did (`blind`: those steps, where the caller has them already)."""
    disp = np.diff(prior.trans[frames], axis=0)
    step_sum = lambda per_frame: np.diff(np.concatenate([[0.0], np.cumsum(per_frame)])[frames + 1])  # noqa: E731
    var = np.maximum(step_sum(prior.disp_sigma**2), 0.0)
    bias = step_sum(np.minimum(prior.vel_bias_sigma, white) * np.diff(prior.t, prepend=prior.t[0]))
    drift = np.maximum(prior.drift_fraction[frames[1:]], cfg.drift_fraction)
    sigma = np.sqrt(var + bias**2) + drift * np.linalg.norm(disp, axis=1) + 1e-3
    blind = blind_steps(prior, frames, cfg.gap_s) if blind is None else blind
    disp[blind], sigma[blind] = 0.0, cfg.gap_speed / cfg.keyframe_hz
    return disp, sigma


def has_bias_state(prior, cfg: SolverConfig) -> bool:
    """Whether the person gets a velocity-bias state: cfg.vel_bias_tau_s > 0 and a prior whose
    persistent velocity sigma exceeds cfg.vel_bias_white somewhere."""
    return cfg.vel_bias_tau_s > 0 and bool(np.any(prior.vel_bias_sigma > cfg.vel_bias_white))


def step_white(has_state: bool, cfg: SolverConfig) -> float:
    """m/s, the most of a prior's persistent velocity sigma that its displacement priors state
    as independent per step (`motion_terms`' white): cfg.vel_bias_white where the person has a
    velocity-bias state (has_state: `has_bias_state`, or what a tracker's warm-up decided), all
    of it (inf) where not."""
    return cfg.vel_bias_white if has_state else np.inf


# m/s, the least sigma of a velocity-bias state (where the prior's sigma is within the white part)
_MIN_BIAS_SIGMA = 1e-3


def _add_bias_walk(graph, p: int, k: int, dt: float, sigma: float, cfg: SolverConfig) -> None:
    """The velocity bias v[p, k] from v[p, k-1] (first-order Gauss-Markov: v[k] = phi v[k-1] +
    w, phi = exp(-dt / tau), w of variance sigma^2 (1 - phi^2), sigma the stationary sigma), or
    its prior N(0, sigma^2) at k = 0."""
    if k == 0:
        graph.add(gtsam.PriorFactorPoint3(keys.velocity_bias(p, 0), np.zeros(3), fnoise.isotropic(3, sigma)))
        return
    phi = float(np.exp(-dt / cfg.vel_bias_tau_s))
    graph.add(weighted_sum((keys.velocity_bias(p, k - 1), keys.velocity_bias(p, k)), (-phi, 1.0), np.zeros(3),
                           sigma * float(np.sqrt(1.0 - phi * phi)), (np.zeros(3), np.zeros(3))))


def _second_difference(prior, frames: np.ndarray, root_keys: tuple, x0: tuple, cfg: SolverConfig,
                       blind: bool = False):
    """The second-difference factor on three keyframe roots (prior frames `frames`): from the
    IMUs' root (imu_trans) where it is known and the frames are distinct, at the sigma the prior
    states for it (imu_sigma) or else the solver's (cfg.imu_sigma; 0 switches the IMUs' off),
    else from the prior's trans at accel_sigma; across a gap (blind) zero at gap_accel_sigma (the
    motion through the gap as smooth as the ranges there let it be)."""
    if blind:
        return second_difference(root_keys, np.zeros(3), cfg.gap_accel_sigma, x0)
    tt = prior.t[frames]
    if cfg.imu_sigma > 0 and tt[0] < tt[1] < tt[2] and np.isfinite(prior.imu_trans[frames]).all():
        w = second_difference_weights(*tt)
        own = prior.imu_sigma[frames[1]]
        return second_difference(root_keys, w @ prior.imu_trans[frames], own if own > 0 else cfg.imu_sigma, x0, w)
    x = prior.trans[frames]
    return second_difference(root_keys, x[0] - 2 * x[1] + x[2], cfg.accel_sigma, x0)


def _add_motion(graph, priors, kf: Keyframes, roots0: np.ndarray, cfg: SolverConfig, biased: list[bool],
                first: int = 1, scales: list | None = None) -> None:
    """Motion priors into keyframes first..K-1: displacement and contacts on each step k-1 -> k,
    the second difference on each triple ending at k, and where the person has a velocity-bias
    state (biased: per person, `has_bias_state`; a tracker keeps what its warm-up had) its walk
    into k (and its prior at keyframe 0, with first <= 1), each displacement carrying the bias
    at the step's start. scales: per person (offset, displacement) sigma scales per keyframe
    (`prior_check`), or None. Only the prior's frames from keyframe first-2 on are read, so that
    a tracker adding one keyframe to a long stream pays for one."""
    contact_noise = fnoise.isotropic(3, cfg.contact_sigma)
    lo = max(first - 2, 0)  # local index i = k - lo
    for p, prior in enumerate(priors):
        f = kf.frames[p][lo:]
        has_state = biased[p]
        white = step_white(has_state, cfg)
        if lo:
            prior, f = prior.cut(int(f[0])), f - f[0]
        blind = blind_steps(prior, f, cfg.gap_s)
        disp, sigma = motion_terms(prior, f, cfg, blind, white)
        if scales is not None:
            sigma = sigma * scales[p][1][lo + 1:]
        if has_state:
            # the state's stationary sigma: what the steps do not state, in quadrature
            bias_sigma = np.sqrt(np.maximum(prior.vel_bias_sigma[f] ** 2 - white**2, _MIN_BIAS_SIGMA**2))
            if first <= 1:
                _add_bias_walk(graph, p, 0, 0.0, float(bias_sigma[0]), cfg)
        for i in range(max(first, 1) - lo, len(f)):
            k = i + lo
            dt = float(kf.t[k] - kf.t[k - 1])
            if has_state and not blind[i - 1]:
                graph.add(weighted_sum((keys.root(p, k - 1), keys.root(p, k), keys.velocity_bias(p, k - 1)),
                                       (-1.0, 1.0, -dt), disp[i - 1], float(sigma[i - 1]),
                                       (roots0[p, k - 1], roots0[p, k], np.zeros(3))))
            else:
                graph.add(displacement_prior(keys.root(p, k - 1), keys.root(p, k), disp[i - 1],
                                             fnoise.isotropic(3, float(sigma[i - 1]))))
            if has_state:
                _add_bias_walk(graph, p, k, dt, float(bias_sigma[i]), cfg)
            for foot in range(2):
                if not blind[i - 1] and prior.contacts[f[i - 1]:f[i] + 1, foot].all():
                    graph.add(contact_prior(keys.root(p, k - 1), keys.root(p, k), prior.foot_offsets[f[i - 1], foot],
                                            prior.foot_offsets[f[i], foot], contact_noise))
            if i >= 2:
                graph.add(_second_difference(prior, f[i - 2:i + 1], (keys.root(p, k - 2), keys.root(p, k - 1), keys.root(p, k)),
                                             (roots0[p, k - 2], roots0[p, k - 1], roots0[p, k]), cfg,
                                             bool(blind[i - 2] or blind[i - 1])))


def _add_floor(graph, priors, kf: Keyframes, cfg: SolverConfig, first: int = 0) -> None:
    """Every root of keyframes first.. at its prior's height above the shared floor."""
    if cfg.floor_sigma <= 0:
        return
    noise = floor_noise(cfg.floor_sigma)
    for p, prior in enumerate(priors):
        for k in range(first, len(kf.frames[p])):
            graph.add(floor_factor(keys.floor(), keys.root(p, k), float(prior.floor_height[kf.frames[p][k]]), noise))


def initial_floor(priors, kf: Keyframes, roots0: np.ndarray) -> np.ndarray:
    """Start of the floor variable: (0, 0, median over everybody's keyframes of root z - height)."""
    below = [roots0[p, :, 2] - prior.floor_height[kf.frames[p]] for p, prior in enumerate(priors)]
    return np.array([0.0, 0.0, float(np.median(np.concatenate(below)))])


def _add_offset_priors(graph, needed: np.ndarray, offsets: np.ndarray, sigmas: np.ndarray) -> None:
    """One offset prior per sensor point needed (M, 3: person, keyframe, sensor)."""
    for (p, kk, j), offset, sigma in zip(needed.tolist(), offsets, sigmas.tolist()):
        graph.add(offset_prior(keys.root(p, kk), keys.sensor(p, kk, j), offset, fnoise.isotropic(3, sigma)))


def offset_terms(priors, kf: Keyframes, needed: np.ndarray, cfg: SolverConfig,
                 scales: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The offset prior of each sensor point needed (M, 3: person, keyframe, sensor): (sigma (M,),
    offset from the root (M, 3)) at its keyframe's prior frame; scales: per person (offset (K,),
    displacement (K,)) sigma scales (`prior_check`), or None. A keyframe inside a gap in the
    person's stream (its nearest frame more than half of cfg.gap_s away) has no pose of its own:
    the nearest frame's offsets at cfg.gap_offset_sigma at least (whatever the person did there,
    their live radios still range)."""
    sigma, offset = np.empty(len(needed)), np.empty((len(needed), 3))
    for p, prior in enumerate(priors):
        mine = np.flatnonzero(needed[:, 0] == p)
        kk, j = needed[mine, 1], needed[mine, 2]
        frame = kf.frames[p][kk]
        sigma[mine] = prior.offset_sigma[frame, j] * (1.0 if scales is None else scales[p][0][kk])
        in_gap = np.abs(prior.t[frame] - kf.t[kk]) > 0.5 * cfg.gap_s
        sigma[mine] = np.where(in_gap, np.maximum(sigma[mine], cfg.gap_offset_sigma), sigma[mine])
        offset[mine] = prior.sensor_offsets[frame, j]
    return sigma, offset


def keyframe_rows(priors, ranges: Ranges, kf: Keyframes, k: int, sensors0: np.ndarray, anchors: np.ndarray,
                  cfg: SolverConfig) -> tuple[ReducedRanges, int]:
    """The range rows keyframe k (the newest of kf) takes (`ranges`: the rows nearest it, and
    any held for it by a stride or late), moved to it and reduced: (rows, range rows used).
    sensors0 (P, >k+1, 6, 3) holds the current estimates of the keyframes' sensor points up to k."""
    use = _usable(ranges, cfg)
    rng_used = ranges.select(use)
    kk, d = _moved_ranges(rng_used, priors, kf, sensors0, anchors, to=k)
    return _reduce(rng_used, kk, d, cfg.range_reduce, cfg.range_quantile), int(use.sum())


def keyframe_factors(priors, rows: ReducedRanges, kf: Keyframes, k: int, roots0: np.ndarray, sensors0: np.ndarray,
                     cfg: SolverConfig, biased: list[bool]) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """What keyframe k (the newest of kf) adds to a growing graph: its range rows (`keyframe_rows`),
    the offset priors of the sensor points they touch, and the motion priors into it. Returns
    (factors, new values: root and sensor points of keyframe k). roots0 (P, >k+1, 3) and sensors0
    (P, >k+1, 6, 3) hold the current estimates of the keyframes up to k; biased: per person
    whether they have a velocity-bias state (`has_bias_state` of the graph's first keyframes)."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    _add_ranges(graph, rows, cfg)
    needed = rows.sensor_points()
    sigmas, offsets = offset_terms(priors, kf, needed, cfg)
    _add_offset_priors(graph, needed, offsets, sigmas)
    _add_motion(graph, priors, kf, roots0, cfg, biased, first=k)
    _add_floor(graph, priors, kf, cfg, first=k)
    for p in range(len(priors)):
        values.insert(keys.root(p, k), roots0[p, k])
        if biased[p]:
            values.insert(keys.velocity_bias(p, k), np.zeros(3))
    for p, kk_, j in needed.tolist():
        values.insert(keys.sensor(p, kk_, j), sensors0[p, kk_, j])
    return graph, values


def build_problem(priors, ranges: Ranges, start: list[np.ndarray], anchors: np.ndarray, cfg: SolverConfig,
                  keyframe_hz: float | None = None, scales: list | None = None,
                  rows_of: "Problem | BuiltRows | None" = None, motion_of: Problem | None = None) -> Problem:
    """The whole problem, keyframes at keyframe_hz (default cfg's), initial values from `start`:
    per person, the trans (N, 3) in the shared frame on the prior's frames. scales: per person
    (offset (K,), displacement (K,)) sigma scales from `prior_check`, or None. rows_of: a problem
    (or its `built_rows`) of the same priors, ranges and keyframes whose reduced range rows this
    one takes as they are (moved to their keyframes along the directions of that problem's start)
    instead of moving and reducing `ranges` again. motion_of: a problem of the same priors,
    keyframes and scales whose motion priors this one takes as they are (they are linear in the
    roots, so exact from any start; building them was 0.18 s a rebuild of 8 people x 120 s)."""
    kf = make_keyframes(priors, keyframe_hz or cfg.keyframe_hz)
    roots0, sensors0 = _initial_points(priors, start, kf)
    if rows_of is None:
        use = _usable(ranges, cfg)
        half = 0.5 * (kf.t[1] - kf.t[0]) if len(kf.t) > 1 else 0.0
        use &= (ranges.t >= kf.t[0] - half) & (ranges.t <= kf.t[-1] + half)
        n_rows = int(use.sum())
        rng_used = ranges.select(use)
        k, d = _moved_ranges(rng_used, priors, kf, sensors0, anchors, between_stride(cfg, len(priors)))
        rows = _reduce(rng_used, k, d, cfg.range_reduce, cfg.range_quantile)
        own, between = rows.select(~rows.between), rows.select(rows.between)
        needed = rows.sensor_points()
    else:
        n_rows, own, between, needed = rows_of.n_rows, rows_of.own, rows_of.between, rows_of.sensor_points
    offset_sigma, offsets = offset_terms(priors, kf, needed, cfg, scales)
    biased = [has_bias_state(prior, cfg) for prior in priors]
    motion = None if motion_of is None else motion_of.motion
    if motion is None:
        motion = gtsam.NonlinearFactorGraph()
        _add_motion(motion, priors, kf, roots0, cfg, biased, scales=scales)
    rest = gtsam.NonlinearFactorGraph()
    rest.push_back(motion)
    initial = gtsam.Values()  # the rest's: roots, velocity biases, anchors, floor (the sensor points stay an array)
    for p in range(len(priors)):
        for kk in range(len(kf.t)):
            initial.insert(keys.root(p, kk), roots0[p, kk])
            if biased[p]:
                initial.insert(keys.velocity_bias(p, kk), np.zeros(3))
    if len(anchors):
        for a, pos in enumerate(anchors):
            rest.add(anchor_prior(keys.anchor(a), pos))
            initial.insert(keys.anchor(a), np.asarray(pos, dtype=float))
    else:
        rest.add(gauge(keys.root(0, 0), roots0[0, 0]))
    # The floor joins after the convex (Huber) stage, which solves without it: a start metres
    # off escapes through the vertical, which the floor would close (a 4-person scene from real
    # clips ended 6 m off with the floor in that stage, 0.3 m without it).
    floor = gtsam.NonlinearFactorGraph()
    if cfg.floor_sigma > 0:
        floor0 = initial_floor(priors, kf, roots0)
        rest.add(floor_anchor(keys.floor(), floor0))
        initial.insert(keys.floor(), floor0)
        _add_floor(floor, priors, kf, cfg)
    start = Estimate(initial, sensors0[needed[:, 0], needed[:, 1], needed[:, 2]], needed)
    return Problem(kf, start, n_rows, rest, floor, needed, offsets, offset_sigma, own, between, cfg,
                   np.asarray(anchors, dtype=float), motion)
