"""UWB range synthesis: every sensor pair, scheduled at its own slots, with NLOS through bodies."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from gipgraph.geometry import BODY_CAPSULES, interp_rows, point_segment_distance2, segment_segment_distance
from gipgraph.runtime import thread_map
from gipgraph.synth.draws import Draws
from gipgraph.synth.noise import RangeNoise, UwbNoise

# Rows tested against the bodies at a time: small enough that the tests' temporaries (rows x
# people, near pairs x capsules) reuse a few MB; the first touch of fresh memory costs ~5 ms per
# MB on these VMs (16 people x 10 s: 200,000 rows a chunk 38 s, 16,384 30 s; with the capsules'
# reach 18 s).
_BLOCKED_ROWS = 1 << 14
_NEAR_M = 1.2  # a body whose pelvis is farther than this from a path is taken not to block it
TRIM_M = 0.06  # the first and last 6 cm of a path: the sensors sit on (or just inside) the capsules


@dataclass
class RangeRows:
    """One row per ranging event: time, sensor indices (global columns), distance, flags."""

    t: np.ndarray  # (K,) float64
    a: np.ndarray  # (K,) int32
    b: np.ndarray  # (K,) int32
    d: np.ndarray  # (K,) float32, measured
    d_true: np.ndarray  # (K,) float64
    nlos: np.ndarray  # (K,) bool: the path passes through a body
    outlier: np.ndarray  # (K,) bool: a gross error was added (noise outlier_rate)


def sensor_pairs(n_people: int, n_sensors: int = 6) -> np.ndarray:
    """(M, 2) global sensor indices: all within-person pairs, then all between-person pairs."""
    within = [(p * n_sensors + i, p * n_sensors + j) for p in range(n_people)
              for i, j in combinations(range(n_sensors), 2)]
    between = [(p * n_sensors + i, q * n_sensors + j) for p, q in combinations(range(n_people), 2)
               for i in range(n_sensors) for j in range(n_sensors)]
    return np.array(within + between, dtype=np.int32).reshape(-1, 2)


# The capsules' quick test runs in float32; its bound is widened by this much, so that it never
# drops a capsule that the exact float64 test would find: the squared reach grows by >= 3e-4 m^2
# (the smallest capsule's reach is ~0.15 m), float32 rounding of a squared distance in a room
# 10 m from the origin is ~1e-6 m^2 (and ~4e-5 m^2 a kilometre out).
_QUICK_MARGIN_M = 1e-3


@dataclass(frozen=True)
class Bodies:
    """Everybody's capsules, per frame: end points (F, P, C, 2, 3), radii (C,), and for the
    quick test, in float32, each capsule's midpoint (F, P, C, 3) and squared reach (F, P, C):
    half its length plus its radius (and _QUICK_MARGIN_M), so that no point of it lies farther
    than that from its midpoint."""

    capsules: np.ndarray
    radii: np.ndarray
    mid: np.ndarray
    reach2: np.ndarray

    @classmethod
    def of(cls, capsules: np.ndarray, radii: np.ndarray) -> "Bodies":
        axis = capsules[..., 1, :] - capsules[..., 0, :]
        reach = 0.5 * np.sqrt(np.einsum("...i,...i->...", axis, axis)) + radii + _QUICK_MARGIN_M
        return cls(capsules, radii, capsules.mean(axis=-2).astype(np.float32), (reach**2).astype(np.float32))


def blocked(pa: np.ndarray, pb: np.ndarray, capsules: np.ndarray | Bodies, radii: np.ndarray | None = None,
            frame: np.ndarray | None = None) -> np.ndarray:
    """(K,) whether the path pa->pb (trimmed at both ends) passes through any capsule.

    capsules: (K, P, C, 2, 3) capsule end points of P people at the events' times with radii
    (C,), or the Bodies of F frames and `frame` (K,), row k at frame[k] (no per-row copy of
    every body). A person counts where the pelvis end of their first capsule lies within
    _NEAR_M of the path. Each path is tested first against its nearest such person (most often
    a radio's own wearer), then against the others while it is not yet blocked; of a person,
    only the capsules whose midpoint is within their reach of the path get the exact
    segment-capsule test.
    """
    bodies = capsules if isinstance(capsules, Bodies) else Bodies.of(capsules, radii)
    capsules, radii = bodies.capsules, bodies.radii
    direction = pb - pa
    length = np.linalg.norm(direction, axis=1, keepdims=True)
    trim = np.minimum(TRIM_M, 0.45 * length) / np.maximum(length, 1e-9)
    s0, s1 = pa + trim * direction, pb - trim * direction
    frame = np.arange(len(pa)) if frame is None else frame
    out = np.zeros(len(pa), dtype=bool)
    quick0, quick1 = s0.astype(np.float32)[:, None], s1.astype(np.float32)[:, None]

    def test(row: np.ndarray, person: np.ndarray) -> None:
        f = frame[row]
        close = point_segment_distance2(bodies.mid[f, person], quick0[row], quick1[row]) < bodies.reach2[f, person]
        i, cap = np.nonzero(close)
        caps = capsules[f[i], person[i], cap]  # (m, 2, 3)
        d = segment_segment_distance(s0[row[i]], s1[row[i]], caps[:, 0], caps[:, 1])
        out[row[i[d < radii[cap]]]] = True

    gap2 = point_segment_distance2(capsules[frame, :, 0, 0], s0[:, None], s1[:, None])  # (K, P)
    near = gap2 < _NEAR_M**2
    rows = np.arange(len(pa))
    nearest = np.argmin(np.where(near, gap2, np.inf), axis=1)
    first = near[rows, nearest]
    test(rows[first], nearest[first])
    near[rows, nearest] = False
    test(*np.nonzero(near & ~out[:, None]))
    return out


def pair_rate(noise: UwbNoise, n_pairs: int) -> float:
    """Ranging events per second of each pair: rate_hz, or the channel's round-robin share."""
    return min(noise.rate_hz, noise.budget_hz / n_pairs) if noise.budget_hz > 0 else noise.rate_hz


def persistent_gaussians(n_pairs: int, n_slots: int, step_s: float, tau_s: float,
                         rng: np.random.Generator) -> np.ndarray:
    """(n_pairs, n_slots) standard normals, each row an AR(1) over slots step_s apart with time
    constant tau_s: z_s = rho z_(s-1) + sqrt(1 - rho^2) e_s, rho = exp(-step_s / tau_s), started
    from its stationary law."""
    from scipy.signal import lfilter

    rho = float(np.exp(-step_s / tau_s))
    e = rng.normal(size=(n_pairs, max(n_slots, 1)))
    e[:, 0] /= np.sqrt(1.0 - rho**2)  # z_0 ~ N(0, 1)
    return lfilter([np.sqrt(1.0 - rho**2)], [1.0, -rho], e, axis=1)


def _measure(d_true: np.ndarray, nlos: np.ndarray, noise: RangeNoise, draw: Draws, kind: str,
             z: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Measured distances and the rows given a gross outlier, for the pairs of `kind` (same,
    between). z: per row, the standard normal whose quantile is the NLOS excess (persistent,
    `nlos_tau_s`); None draws it per row."""
    from scipy.special import log_ndtr

    d = d_true + draw(f"uwb.{kind}.sigma").normal(0.0, noise.sigma, size=d_true.shape)
    k = int(nlos.sum())
    if k:
        if noise.nlos_bias_mean <= 0:
            bias = 0.0
        elif z is None:
            bias = draw(f"uwb.{kind}.nlos_bias").exponential(noise.nlos_bias_mean, size=k)
        else:  # the exponential quantile of Phi(z): -mean log(1 - Phi(z)) = -mean log Phi(-z)
            bias = -noise.nlos_bias_mean * log_ndtr(-z[nlos])
        d[nlos] += bias + draw(f"uwb.{kind}.nlos_sigma").normal(0.0, noise.nlos_sigma, size=k)
    outlier = np.zeros(len(d), dtype=bool)
    if noise.outlier_rate > 0:  # no draws otherwise, so sessions without outliers stay as they were
        outlier = draw(f"uwb.{kind}.outliers").uniform(size=len(d)) < noise.outlier_rate
        d[outlier] += draw(f"uwb.{kind}.outliers").uniform(noise.outlier_min_m, noise.outlier_max_m, size=int(outlier.sum()))
    return np.maximum(d, 0.01), outlier


def nearest_first(points: np.ndarray, pairs: np.ndarray, fps: float, n_slots: int, noise: UwbNoise,
                  period_s: float = 1.0) -> np.ndarray:
    """(pairs, slots) which of every pair's rate_hz slots the channel grants under a nearest-first
    schedule: each period_s the budget (budget_hz) is shared in proportion to 1 / distance (at
    least 0.5 m) at the period's start, no pair over rate_hz (water-filling); a pair granted a
    share q of its slots takes every slot where its running sum of q crosses an integer."""
    per = max(1, int(round(period_s * noise.rate_hz)))
    starts = np.arange(0, n_slots, per)
    frames = np.minimum(np.rint(starts / noise.rate_hz * fps).astype(np.int64), len(points) - 1)
    d = np.linalg.norm(points[frames][:, pairs[:, 0]] - points[frames][:, pairs[:, 1]], axis=2)  # (periods, pairs)
    share = np.stack([_water_fill(1.0 / np.maximum(row, 0.5), noise.budget_hz / noise.rate_hz) for row in d])
    q = np.repeat(share, per, axis=0)[:n_slots].T  # (pairs, slots), granted fraction of each slot
    total = np.cumsum(q, axis=1)
    return np.floor(total) > np.floor(total - q)


def _water_fill(weight: np.ndarray, budget: float) -> np.ndarray:
    """Shares min(1, lam * weight) summing to budget (all 1 where the budget covers everybody)."""
    if budget >= len(weight):
        return np.ones(len(weight))
    w = np.sort(weight)[::-1]
    # with the k largest capped at 1, lam = (budget - k) / (the rest's weights); the first k whose
    # largest uncapped share lam w[k] stays within 1 is the consistent one
    rest = np.cumsum(w[::-1])[::-1]  # rest[k] = sum of w[k:]
    lam = (budget - np.arange(len(w))) / rest
    k = int(np.argmax(lam * w <= 1.0))
    return np.minimum(1.0, lam[k] * weight)


def in_bursts(t: np.ndarray, duration: float, per_min: float, mean_s: float, rng: np.random.Generator) -> np.ndarray:
    """(K,) whether each time falls in a loss burst: a Poisson number of them over the duration
    (per_min a minute), each starting uniformly and lasting an exponential time of mean mean_s."""
    n = rng.poisson(per_min * duration / 60.0)
    start = rng.uniform(0.0, duration, size=n)
    stop = start + rng.exponential(mean_s, size=n)
    order = np.argsort(start)
    start, reach = start[order], np.maximum.accumulate(stop[order])  # the latest end of any burst begun by then
    last = np.searchsorted(start, t, side="right") - 1
    return (last >= 0) & (t < reach[np.maximum(last, 0)]) if n else np.zeros(len(t), dtype=bool)


def synthesize_ranges(points: np.ndarray, joints: np.ndarray, fps: float, noise: UwbNoise,
                      rng: Draws | np.random.Generator, n_sensors: int = 6) -> RangeRows:
    """Ranges between all sensors of all people.

    points: (T, P*6, 3) sensor positions; joints: (T, P, 24, 3), on one clock at `fps`.
    Each pair ranges at rate_hz (within the channel's budget_hz: a round robin, `pair_rate`, or
    nearest first, `nearest_first`) from its own random phase; events are dropped at random and
    beyond max_range_m. Rows come out sorted by time.
    """
    draw = Draws.of(rng)
    n_frames, n_people = joints.shape[0], joints.shape[1]
    duration = (n_frames - 1) / fps
    pairs = sensor_pairs(n_people, n_sensors)
    nearest = noise.scheduler == "nearest" and noise.budget_hz > 0
    rate = noise.rate_hz if nearest else pair_rate(noise, len(pairs))
    slots = np.arange(0.0, duration * rate) / rate  # (S,)
    phase = draw("uwb.phase").uniform(0.0, 1.0 / rate, size=len(pairs))
    t = (slots[None, :] + phase[:, None]).ravel()
    t = t + draw("uwb.timing_jitter").normal(0.0, noise.timing_jitter_s, size=t.shape) if noise.timing_jitter_s > 0 else t
    pair_id = np.repeat(np.arange(len(pairs)), len(slots))
    slot_id = np.tile(np.arange(len(slots)), len(pairs))
    keep = (t >= 0) & (t <= duration)
    if nearest:
        keep &= nearest_first(points, pairs, fps, len(slots), noise).ravel()
    t, pair_id, slot_id = t[keep], pair_id[keep], slot_id[keep]
    a, b = pairs[pair_id, 0], pairs[pair_id, 1]
    same = (a // n_sensors) == (b // n_sensors)
    drop = draw("uwb.dropout").uniform(size=len(t)) < np.where(same, noise.same.dropout, noise.between.dropout)
    t, a, b, same, pair_id, slot_id = t[~drop], a[~drop], b[~drop], same[~drop], pair_id[~drop], slot_id[~drop]
    ends = np.array([[c[0], c[1]] for c in BODY_CAPSULES])
    radii = np.array([c[2] for c in BODY_CAPSULES]) * noise.body_radius_scale
    bodies = Bodies.of(joints[:, :, ends], radii)  # capsules (T, P, C, 2, 3)
    d_true, nlos = np.empty(len(t)), np.zeros(len(t), dtype=bool)

    def measure(lo: int) -> None:  # both ends interpolated a chunk at a time
        sl = slice(lo, lo + _BLOCKED_ROWS)
        at = t[sl] * fps
        pa, pb = interp_rows(points, at, a[sl]), interp_rows(points, at, b[sl])
        d_true[sl] = np.linalg.norm(pa - pb, axis=1)
        nlos[sl] = blocked(pa, pb, bodies, frame=np.clip(np.rint(at).astype(np.int64), 0, n_frames - 1))

    thread_map(measure, range(0, len(t), _BLOCKED_ROWS))  # chunks side by side, each its own rows
    d, outlier = np.empty(len(t)), np.zeros(len(t), dtype=bool)
    for label, kind, rows in (("same", noise.same, same), ("between", noise.between, ~same)):
        z = None
        if kind.nlos_tau_s > 0:  # no draws otherwise, so sessions without persistence stay as they were
            z = persistent_gaussians(len(pairs), len(slots), 1.0 / rate, kind.nlos_tau_s, draw(f"uwb.{label}.nlos_bias"))
            z = z[pair_id[rows], slot_id[rows]]
        d[rows], outlier[rows] = _measure(d_true[rows], nlos[rows], kind, draw, label, z)
    keep = d_true <= noise.max_range_m
    # Draws below only where their keys are set, so that sessions without them stay as they were.
    if noise.radio_bias_m > 0:
        bias = draw("uwb.radio_bias").normal(0.0, noise.radio_bias_m / np.sqrt(2.0), size=points.shape[1])
        d = np.maximum(d + bias[a] + bias[b], 0.01)
    if noise.burst_per_min > 0:
        keep &= ~in_bursts(t, duration, noise.burst_per_min, noise.burst_s, draw("uwb.bursts"))
    if noise.report_jitter_s > 0:  # the true distance stays the event's; its reported time errs
        t = t + draw("uwb.report_jitter").normal(0.0, noise.report_jitter_s, size=t.shape)
    order = np.argsort(t[keep], kind="stable")
    sel = lambda x: x[keep][order]
    return RangeRows(sel(t), sel(a).astype(np.int32), sel(b).astype(np.int32), sel(d).astype(np.float32),
                     sel(d_true), sel(nlos), sel(outlier))
