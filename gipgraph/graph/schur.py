"""Levenberg-Marquardt on the batch graph with its sensor points eliminated in numpy.

The batch graph's sensor points s[p, k, j] carry two factor families: the offset prior
(factors/priors.offset_prior: e = (s - r[p, k] - o) / sigma_o, 3-D) and the robust range
(factors/range.py: e = (|s_a - s_b| - d) / sigma, 1-D, de/ds_a = u^T / sigma = -de/ds_b, under
an M-estimator: cost rho(e), whitened system scaled by sqrt(w(e)) as gtsam's Robust model does).
Every range is moved to a keyframe, so a keyframe's sensor points touch only each other, that
keyframe's roots and fixed anchors. Tens of thousands of such factors are most of what gtsam's
LM eliminates (4 people x 30 s: 41,400 ranges over 3,600 points, ~80 ms an elimination).

Here they are `SensorTerms` arrays instead. Each LM step linearises them in numpy (vectorised),
eliminates each keyframe's sensor points by a dense Schur complement
    H_red = H_rr - H_rs (H_ss + lambda I)^-1 H_sr,    g_red = g_r - H_rs (H_ss + lambda I)^-1 g_s
and adds that information on each keyframe's roots to the rest of the graph (motion, floor,
gauge) as gtsam linearises it (its sparse Jacobian); the roots in keyframe order make that system
banded (motion priors reach two keyframes), so a banded Cholesky solves them, with the floor and
anchors as a border of a few variables; the sensor points follow by back-substitution. The cost,
its linearisation and the damping (lambda I on every variable, lambda from 1e-5, x10 / /10, up to
1e5) are gtsam's LM's, so the optimum is the same (the tests compare both); a step is taken where
it lowers the cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
import scipy.linalg
import scipy.sparse as sp

from gipgraph.constants import N_SENSORS
from gipgraph.graph import keys
from gipgraph.lapack import spd_solve
from gipgraph.runtime import thread_map, workers

KERNEL_CODES = {"none": 0, "huber": 1, "cauchy": 2, "geman_mcclure": 3, "tukey": 4}

_LAMBDA0, _LAMBDA_FACTOR, _LAMBDA_MAX = 1e-5, 10.0, 1e5  # gtsam.LevenbergMarquardtParams' defaults
_ABSOLUTE_TOL = 1e-5  # gtsam's absoluteErrorTol
# Keyframes per chunk: about this many floats in its (3N, 3N) blocks, 8 MB, so that each chunk's
# arrays come from memory the C heap has used before (runtime.configure_memory): the first touch
# of fresh memory costs ~5 ms per MB on these VMs. It also bounds the memory of large groups.
_CHUNK_FLOATS, _MIN_CHUNK_FLOATS = 1_000_000, 250_000
_RANGE_ROWS = 1 << 15  # ranges measured at a time (a few MB of temporaries)


def robust_loss(e: np.ndarray, kernel: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cost rho(e), weight w(e)) of whitened residuals e under each row's kernel (KERNEL_CODES)
    with threshold k (in sigmas), as gtsam.noiseModel.mEstimator defines them."""
    a, e2 = np.abs(e), e * e
    rho, w = 0.5 * e2, np.ones_like(e)
    huber, cauchy, gm, tukey = (kernel == c for c in (1, 2, 3, 4))
    out = huber & (a > k)
    rho[out], w[out] = k[out] * a[out] - 0.5 * k[out] ** 2, k[out] / a[out]
    if cauchy.any():  # (the kernels a problem does not use cost nothing)
        c2 = k[cauchy] ** 2
        rho[cauchy], w[cauchy] = 0.5 * c2 * np.log1p(e2[cauchy] / c2), 1.0 / (1.0 + e2[cauchy] / c2)
    if gm.any():
        c2 = k[gm] ** 2
        rho[gm], w[gm] = 0.5 * c2 * e2[gm] / (c2 + e2[gm]), c2**2 / (c2 + e2[gm]) ** 2
    if tukey.any():
        c2, inside = k[tukey] ** 2, a[tukey] <= k[tukey]
        q = 1.0 - e2[tukey] / c2
        rho[tukey] = np.where(inside, c2 / 6.0 * (1.0 - q**3), c2 / 6.0)
        w[tukey] = np.where(inside, q**2, 0.0)
    return rho, w


def far_ends(sensors: np.ndarray, b: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """(R, 3) the far end of each range: sensors[b], or its fixed anchor (R, 3) where b is -1."""
    return np.where((b >= 0)[:, None], sensors[np.maximum(b, 0)], anchor)


@dataclass(frozen=True)
class SensorTerms:
    """The offset priors and ranges on a problem's sensor points, as arrays.

    points (M, 3): person, keyframe, sensor of each sensor point, sorted by keyframe; its offset
    prior: offset (M, 3) from the root, sigma offset_sigma (M,). Ranges (R,), sorted by keyframe:
    ends a (into points) and b (into points, or -1: the fixed position anchor (R, 3)), distance
    d, sigma, kernel (KERNEL_CODES) and its threshold k in sigmas."""

    points: np.ndarray
    offset: np.ndarray
    offset_sigma: np.ndarray
    a: np.ndarray
    b: np.ndarray
    anchor: np.ndarray
    d: np.ndarray
    sigma: np.ndarray
    kernel: np.ndarray
    k: np.ndarray

    def cost(self, roots: np.ndarray, sensors: np.ndarray, ranges=None) -> float:
        """Their share of the graph's error at roots (P, K, 3) and sensor points (M, 3) (ranges:
        what `ranges(sensors)` gives, where the caller has it)."""
        rho, _, _ = self.ranges(sensors) if ranges is None else ranges
        eps = (sensors - roots[self.points[:, 0], self.points[:, 1]] - self.offset) / self.offset_sigma[:, None]
        return float(0.5 * np.sum(eps * eps) + rho.sum())

    def beyond(self, sensors: np.ndarray) -> np.ndarray:
        """(R,) bool: the ranges whose whitened residual at sensor points (M, 3) lies beyond
        their kernel's threshold k."""
        _, _, (_, e) = self.ranges(sensors)
        return np.abs(e) > self.k

    def outliers(self, sensors: np.ndarray) -> int:
        """How many ranges lie `beyond` their kernel's threshold."""
        return int(np.count_nonzero(self.beyond(sensors)))

    def between_outliers(self, sensors: np.ndarray) -> float:
        """The share of the ranges between people that lie `beyond` their kernel's threshold
        (NaN where there are none)."""
        between = (self.b >= 0) & (self.points[self.a, 0] != self.points[np.maximum(self.b, 0), 0])
        return float(np.mean(self.beyond(sensors)[between])) if between.any() else float("nan")

    def ranges(self, sensors: np.ndarray):
        """At sensor points (M, 3), per range: (cost rho, weight w, (whitened Jacobian de/ds_a
        (R, 3), whitened residual e)); _RANGE_ROWS rows at a time, side by side on
        `runtime.workers()` threads."""
        n = len(self.a)
        rho, w, e, jac = np.empty(n), np.empty(n), np.empty(n), np.empty((n, 3))

        def part(lo: int) -> None:
            r = slice(lo, lo + _RANGE_ROWS)
            a, b = self.a[r], self.b[r]
            diff = sensors[a] - far_ends(sensors, b, self.anchor[r])
            dist = np.sqrt(np.einsum("ri,ri->r", diff, diff))
            e[r] = (dist - self.d[r]) / self.sigma[r]
            rho[r], w[r] = robust_loss(e[r], self.kernel[r], self.k[r])
            jac[r] = diff / (np.maximum(dist, 1e-12) * self.sigma[r])[:, None]

        thread_map(part, range(0, n, _RANGE_ROWS))
        return rho, w, (jac, e)


@dataclass(frozen=True)
class Estimate:
    """A batch problem's values as the Schur LM holds them: the rest's (roots, floor, anchors) as
    gtsam Values and the sensor points (M, 3) at `points` (person, keyframe, sensor;
    SensorTerms.points). Every stage of a problem, and its re-solves, share those points, so an
    estimate passes from one stage to the next without a gtsam Values of every sensor point (at
    8 people x 120 s, 29k inserts a stage)."""

    rest: gtsam.Values
    sensors: np.ndarray
    points: np.ndarray

    def values(self) -> gtsam.Values:
        """All of it as one gtsam Values (the online tracker's start, gtsam's own tools)."""
        values = gtsam.Values(self.rest)
        for key, point in zip(keys.sensor_array(*self.points.T), self.sensors):
            values.insert(key, point)
        return values


@dataclass
class _Chunk:
    """Keyframes [k0, k1) of the undamped linear system at one state: per keyframe its sensor
    slots n = person * 6 + sensor (N = 6 P; a slot without a point is inert, its own block I)."""

    k0: int
    k1: int
    hss: np.ndarray  # (C, 3N, 3N)  J^T W J of the sensor slots
    hsr: np.ndarray  # (C, 3N, 3P)  -I / sigma_o^2 between a slot and its own root
    hrr: np.ndarray  # (C, 3P, 3P)
    gs: np.ndarray  # (C, 3N)  gradient J^T W e
    gr: np.ndarray  # (C, 3P)
    point: np.ndarray  # (m,) indices of its points
    slot: np.ndarray  # (m,) their flat slots (keyframe - k0) * N + n


@dataclass
class _Step:
    """A damped system's solution on one chunk: X = (H_ss + lambda I)^-1 [H_sr | g_s]."""

    x_r: np.ndarray  # (C, 3N, 3P)
    x_g: np.ndarray  # (C, 3N)

    def sensors(self, dr: np.ndarray) -> np.ndarray:
        """(C, 3N) the slots' step for the roots' step dr (C, 3P): -(H_ss + lambda I)^-1 (g_s + H_sr dr)."""
        return -(self.x_g + np.einsum("cij,cj->ci", self.x_r, dr))


def _spd_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for each of a batch of symmetric positive definite a (C, n, n) and b (C, n, r): LAPACK's
    Cholesky solve block by block (dposv: 1.5x numpy's batched LU on an 8-person keyframe's 144 x
    144 blocks here; `lapack.spd_solve`, which lets chunks on other threads run meanwhile), LU
    for a block that is not positive definite."""
    out, definite = spd_solve(a, b)
    for i in np.flatnonzero(~definite):
        out[i] = np.linalg.solve(a[i], b[i])
    return out


def _jacobian(lin: gtsam.GaussianFactorGraph, index: np.ndarray, n: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """The whitened Jacobian A (m, 3 n) and right-hand side b (m,) of a linear graph on 3-D
    variables, among n variables: index[i] is the place of the i-th of the graph's sorted keys
    (the column order of sparseJacobian_, whose last column is b)."""
    i, j, v = lin.sparseJacobian_()
    i, j = i.astype(np.int64) - 1, j.astype(np.int64) - 1
    n_lin = 3 * len(index)
    rows = int(i.max()) + 1 if len(i) else 0
    rhs = j == n_lin
    col = 3 * index[np.minimum(j, n_lin - 1) // 3] + j % 3
    a = sp.csr_matrix((v[~rhs], (i[~rhs], col[~rhs])), shape=(rows, 3 * n))
    return a, np.bincount(i[rhs], v[rhs], rows)


def _solve_roots(h: sp.spmatrix, rhs: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """x with h x = rhs, h symmetric positive definite; roots (K, B) the variable index of each
    keyframe's roots (and velocity biases, where the graph has them). The roots in keyframe
    order make h banded (motion priors reach two keyframes on, the eliminated sensor points
    couple a keyframe's own roots), so a banded Cholesky solves them; every other
    variable (the floor, anchors: few, each touching many keyframes) is a border eliminated by
    its Schur complement."""
    n = h.shape[0]
    order = (3 * roots[..., None] + np.arange(3)).ravel()  # keyframe-major, person, axis
    border = np.setdiff1d(np.arange(n), order)
    perm = np.concatenate([order, border])
    where = np.empty(n, dtype=np.int64)
    where[perm] = np.arange(n)
    coo = h.tocoo()
    r, c = where[coo.row], where[coo.col]
    nr = len(order)
    inner = (r < nr) & (c < nr) & (r <= c)
    u = int((c[inner] - r[inner]).max(initial=0))
    # upper band storage: band[u + i - j, j] = h[i, j] for i <= j (duplicates summed)
    band = np.bincount((u + r[inner] - c[inner]) * nr + c[inner], coo.data[inner], (u + 1) * nr).reshape(u + 1, nr)
    factor = scipy.linalg.cholesky_banded(band, lower=False)
    b = rhs[perm]
    if not len(border):
        x = scipy.linalg.cho_solve_banded((factor, False), b[:nr])
    else:
        rows = h.tocsr()[border]  # (nb, n)
        coupling = rows[:, order].toarray().T  # (nr, nb)
        y = scipy.linalg.cho_solve_banded((factor, False), np.column_stack([b[:nr], coupling]))
        schur = rows[:, border].toarray() - coupling.T @ y[:, 1:]
        xb = np.linalg.solve(schur, b[nr:] - coupling.T @ y[:, 0])
        x = np.concatenate([y[:, 0] - y[:, 1:] @ xb, xb])
    out = np.empty(n)
    out[perm] = x
    return out


class SchurLM:
    """LM over `rest` (a graph on the roots, their velocity biases where it has them, the floor
    and the anchors: everything but the sensor terms) and `terms`; root_keys (P, K): the gtsam
    key of each root; bias_keys (B, K): those of the velocity biases (Problem.bias_keys), which
    join the roots in the banded solve, or None."""

    def __init__(self, rest: gtsam.NonlinearFactorGraph, terms: SensorTerms, root_keys: np.ndarray,
                 bias_keys: np.ndarray | None = None):
        self.rest, self.terms, self.root_keys = rest, terms, root_keys.astype(np.uint64)
        self.people, self.keyframes = root_keys.shape
        # the banded solve's variables per keyframe: the roots, then the velocity biases
        self.band_keys = self.root_keys if bias_keys is None else np.concatenate([self.root_keys, bias_keys])
        n = self.people * N_SENSORS
        # at most _CHUNK_FLOATS a chunk, and as many chunks as threads to work them where each
        # still has _MIN_CHUNK_FLOATS (smaller ones lose more to the threads than they gain)
        block = 9 * n * n
        per = max(1, min(_CHUNK_FLOATS // block, max(-(-self.keyframes // workers()), _MIN_CHUNK_FLOATS // block)))
        starts = list(range(0, self.keyframes, per)) + [self.keyframes]
        self.bounds = list(zip(starts[:-1], starts[1:]))
        self.point_at = np.searchsorted(terms.points[:, 1], starts)
        self.row_at = np.searchsorted(terms.points[terms.a, 1], starts)
        self._ranges_at = None
        self.owner = np.kron(np.repeat(np.eye(self.people), N_SENSORS, axis=0), np.eye(3))  # (3N, 3P) slot -> its root
        self.fold = np.tile(np.eye(3), (n, 1))  # (3N, 3): sums a row's 3x3 blocks

    def split(self, values: "gtsam.Values | Estimate") -> tuple[gtsam.Values, np.ndarray]:
        """A problem's values -> (those of the rest: roots, floor, anchors; sensor points (M, 3))."""
        if isinstance(values, Estimate):
            return values.rest, values.sensors
        sensor_keys = keys.sensor_array(*self.terms.points.T)
        rest = gtsam.Values()
        for key in sorted(set(values.keys()) - set(sensor_keys)):
            rest.insert(key, values.atPoint3(key))
        return rest, keys.points_at(values, sensor_keys)

    def join(self, rest: gtsam.Values, sensors: np.ndarray) -> Estimate:
        """`split` undone (as an Estimate: `Estimate.values` makes the gtsam Values)."""
        return Estimate(rest, sensors, self.terms.points)

    def reduced_system(self, values: gtsam.Values, sensors: np.ndarray) -> tuple[gtsam.GaussianFactorGraph, np.ndarray]:
        """The undamped linear system at (values, sensors) with the sensor points eliminated:
        (the rest linearised, information (K, 3P, 3P) of the sensor terms on each keyframe's roots)."""
        blocks = self._eliminate(self.roots(values), sensors, 0.0)
        return self.rest.linearize(values), np.concatenate([h for _, _, h, _ in blocks])

    def roots(self, values: gtsam.Values) -> np.ndarray:
        """(P, K, 3) the roots in `values`."""
        return keys.points_at(values, self.root_keys)

    def error(self, values: gtsam.Values, sensors: np.ndarray) -> float:
        return self.rest.error(values) + self.terms.cost(self.roots(values), sensors, self._ranges(sensors))

    def _ranges(self, sensors: np.ndarray):
        """terms.ranges(sensors), kept for the sensors last asked about (LM linearises where it
        last measured the error)."""
        if self._ranges_at is None or self._ranges_at[0] is not sensors:
            self._ranges_at = (sensors, self.terms.ranges(sensors))
        return self._ranges_at[1]

    def _linearise(self, c: int, roots: np.ndarray, sensors: np.ndarray) -> _Chunk:
        t, n = self.terms, self.people * N_SENSORS
        n3 = 3 * n
        k0, k1 = self.bounds[c]
        size = k1 - k0
        pts = np.arange(self.point_at[c], self.point_at[c + 1])
        pk = t.points[pts]
        slot = (pk[:, 1] - k0) * n + pk[:, 0] * N_SENSORS + pk[:, 2]  # flat over the chunk's keyframes
        where = np.full(len(t.points), -1, dtype=np.int64)
        where[pts] = slot
        # offset priors: e = (s - r - o) / sigma_o, J = I / sigma_o on s, -I / sigma_o on r
        inv = np.zeros(size * n)
        inv[slot] = 1.0 / t.offset_sigma[pts] ** 2
        gs = np.zeros((size * n, 3))
        gs[slot] = (sensors[pts] - roots[pk[:, 0], pk[:, 1]] - t.offset[pts]) * inv[slot, None]
        gr = -(gs.reshape(size, n3) @ self.owner)
        # ranges: w J^T J on the (a, a) and (b, b) blocks, its negative on (a, b) and (b, a)
        rows = slice(self.row_at[c], self.row_at[c + 1])
        _, w, (jac, e) = self._ranges(sensors)
        w, jac, e = w[rows], jac[rows], e[rows]
        pair = t.b[rows] >= 0
        sa, sb = where[t.a[rows]], where[t.b[rows][pair]]
        jj = (w[:, None, None] * jac[:, :, None] * jac[:, None, :]).reshape(-1, 9)  # (R, 9)
        ge = (w * e)[:, None] * jac  # (R, 3)
        # the (a, b) blocks summed per slot pair, then off + off^T; a slot's own (a, a) block is
        # minus the sum of its row's off blocks (each range adds +J^T W J there and -J^T W J off
        # it), plus its ranges to anchors, its offset prior (an inert slot: I)
        at = (sa[pair] // n) * n3 * n3 + 3 * (sa[pair] % n) * n3 + 3 * (sb % n)  # each (a, b) block's corner
        corner = (np.arange(3)[:, None] * n3 + np.arange(3)).ravel()
        hss = np.bincount((at[:, None] + corner).ravel(), -jj[pair].ravel(), size * n3 * n3)
        hss = hss.astype(np.float64, copy=False).reshape(size, n3, n3)  # (without ranges bincount gives ints)
        hss += hss.transpose(0, 2, 1)
        view = hss.reshape(size, n, 3, n, 3)
        diag_blocks = -(hss @ self.fold).reshape(size, n, 3, 3)  # each row's off blocks summed
        alone = ~pair
        diag_blocks += np.bincount((9 * where[t.a[rows]][alone][:, None] + np.arange(9)).ravel(), jj[alone].ravel(),
                                   9 * size * n).reshape(size, n, 3, 3)
        inv_s = inv.reshape(size, n)
        diag_blocks += np.where(inv_s > 0, inv_s, 1.0)[..., None, None] * np.eye(3)
        slots = np.arange(n)
        view[:, slots, :, slots, :] += diag_blocks.transpose(1, 0, 2, 3)
        gs += np.bincount((3 * sa[:, None] + np.arange(3)).ravel(), ge.ravel(), 3 * size * n).reshape(-1, 3)
        gs -= np.bincount((3 * sb[:, None] + np.arange(3)).ravel(), ge[pair].ravel(), 3 * size * n).reshape(-1, 3)
        inv3 = np.repeat(inv_s, 3, axis=1)  # (C, 3N)
        hsr = -inv3[:, :, None] * self.owner
        hrr = np.zeros((size, 3 * self.people, 3 * self.people))
        d = np.arange(3 * self.people)
        hrr[:, d, d] = inv3 @ self.owner
        return _Chunk(k0, k1, hss, hsr, hrr, gs.reshape(size, n3), gr, pts, slot)

    def _eliminate(self, roots: np.ndarray, sensors: np.ndarray, lam: float) -> list[tuple]:
        """Every chunk linearised at (roots, sensors) and its sensor slots eliminated at damping
        lam (`_damped`), chunks side by side on `runtime.workers()` threads. Per chunk: ((k0,
        k1, point, slot) as in _Chunk, its step, reduced information and gradient on its
        roots); its dense blocks are dropped once eliminated (an 8-person group's are 100 MB)."""
        self._ranges(sensors)  # once, before the threads read it

        def eliminated(c: int):
            ch = self._linearise(c, roots, sensors)
            return (ch.k0, ch.k1, ch.point, ch.slot), *self._damped(ch, lam)

        return thread_map(eliminated, range(len(self.bounds)))

    def _damped(self, ch: _Chunk, lam: float) -> tuple[_Step, np.ndarray, np.ndarray]:
        """The chunk's sensor slots eliminated at damping lam: (their solution, reduced
        information (C, 3P, 3P) and gradient (C, 3P) on the roots). It uses the chunk up: lam
        is added to its hss in place."""
        diag = np.arange(ch.hss.shape[1])
        ch.hss[:, diag, diag] += lam
        x = _spd_solve(ch.hss, np.concatenate([ch.hsr, ch.gs[..., None]], axis=2))
        step = _Step(x[..., :-1], x[..., -1])
        hsr_t = ch.hsr.transpose(0, 2, 1)
        return step, ch.hrr - hsr_t @ step.x_r, ch.gr - np.einsum("cij,cj->ci", hsr_t, step.x_g)

    def _step(self, lin: gtsam.GaussianFactorGraph, values: gtsam.Values, sensors: np.ndarray,
              lam: float) -> tuple[gtsam.VectorValues, np.ndarray]:
        """The damped LM step at (values, sensors): (delta of the rest's variables, delta of
        the sensor points (M, 3)). The rest's linearisation lin (J^T J) and each keyframe's
        reduced information on its roots (`_eliminate`) make one sparse system on the rest's
        variables, damped by lam on each."""
        names = np.array(values.keys(), dtype=np.uint64)  # sorted, as gtsam keeps them
        jac, b = _jacobian(lin, np.searchsorted(names, np.array(sorted(lin.keys()), dtype=np.uint64)), len(names))
        n = 3 * len(names)
        roots = np.searchsorted(names, self.root_keys).T  # (K, P) keyframe-major
        cols = (3 * roots[..., None] + np.arange(3)).reshape(self.keyframes, -1)  # (K, 3P)
        eliminated = self._eliminate(self.roots(values), sensors, lam)
        h, g = (np.concatenate([part[i] for part in eliminated]) for i in (2, 3))
        rows, columns = (np.broadcast_to(c, h.shape).ravel() for c in (cols[:, :, None], cols[:, None, :]))
        info = (jac.T @ jac).tocsr() + sp.csr_matrix((h.ravel(), (rows, columns)), shape=(n, n))
        info = info + lam * sp.identity(n, format="csr")
        rhs = jac.T @ b - np.bincount(cols.ravel(), g.ravel(), n)
        x = _solve_roots(info, rhs, np.searchsorted(names, self.band_keys).T).reshape(-1, 3)
        delta = gtsam.VectorValues()
        for key, dx in zip(names.tolist(), x):
            delta.insert(key, dx)
        droots = x[roots]  # (K, P, 3)
        dsens = np.zeros((len(self.terms.points), 3))
        for (k0, k1, point, slot), step, _, _ in eliminated:
            dr = droots[k0:k1].reshape(k1 - k0, -1)  # (C, 3P)
            dsens[point] = step.sensors(dr).reshape(-1, 3)[slot]
        return delta, dsens

    def optimise(self, values: gtsam.Values, sensors: np.ndarray, max_iterations: int,
                 relative_tol: float) -> tuple[gtsam.Values, np.ndarray, int]:
        """LM from (values, sensors): (values, sensor points (M, 3), iterations)."""
        lam, error = _LAMBDA0, self.error(values, sensors)
        iterations = 0
        while iterations < max_iterations:
            iterations += 1
            lin = self.rest.linearize(values)
            while True:  # a rejected step linearises the chunks again (LM rejects few)
                delta, dsens = self._step(lin, values, sensors, lam)
                new_values, new_sensors = values.retract(delta), sensors + dsens
                new_error = self.error(new_values, new_sensors)
                if new_error < error:
                    lam /= _LAMBDA_FACTOR
                    break
                lam *= _LAMBDA_FACTOR
                if lam > _LAMBDA_MAX:
                    return values, sensors, iterations
            decrease = error - new_error
            values, sensors, error = new_values, new_sensors, new_error
            if decrease <= _ABSOLUTE_TOL or decrease <= relative_tol * (error + decrease):
                break
        return values, sensors, iterations
