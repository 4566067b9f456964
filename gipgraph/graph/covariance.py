"""Marginal covariance of every keyframe root, from the structure of the problem.

`gtsam.Marginals` answers one key at a time from its Bayes tree; with 16 people that took 381 s
of a 419 s solve. The linearised problem's information matrix H = J^T J has a shape the graph
guarantees, and it is used instead:
1. sensor points touch only their own keyframe's roots and sensors (offset priors, ranges moved
   to their keyframe) and the few variables that touch everything (the floor: the "border"), so
   each keyframe's sensor points are eliminated by a dense Schur complement of their own;
2. what is left on the roots is block banded in keyframes (displacement and second-difference
   priors); keyframes grouped by the band's width make it block tridiagonal, whose inverse's
   diagonal blocks (and those between consecutive keyframes: `root_moments`) come from one
   forward pass of Schur complements and one backward covariance recursion (as in a
   Rauch-Tung-Striebel smoother);
3. the border comes back as a low-rank correction (Woodbury).
Exact: the same numbers as gtsam.Marginals to rounding (tests/graph/test_covariance.py).
`root_covariances` returns None when H is singular or a factor breaks that structure, and the
caller falls back to gtsam.Marginals.
"""

from __future__ import annotations

import gtsam
import numpy as np
import scipy.sparse as sp

from gipgraph.graph.keys import _PERSON_SHIFT

_KF_MASK = (1 << _PERSON_SHIFT) - 1


def _columns(gfg: gtsam.GaussianFactorGraph, values: gtsam.Values):
    """Per sorted key of the linear graph (the column order of sparseJacobian_): its first
    column and dimension, and what it is: ('r', person, keyframe), ('v', person, keyframe) (a
    root's velocity bias), ('s', keyframe) or ('b',)."""
    zero = values.zeroVectors()
    out, col = [], 0
    for key in sorted(gfg.keys()):
        dim = zero.at(key).shape[0]
        sym = gtsam.Symbol(key)
        ch, idx = chr(sym.chr()), sym.index()
        kind = ((ch, idx >> _PERSON_SHIFT, idx & _KF_MASK) if ch in ("r", "v") else
                ("s", (idx & _KF_MASK) >> 3) if ch == "s" else ("b",))
        out.append((col, dim, kind))
        col += dim
    return out, col


def _information(gfg: gtsam.GaussianFactorGraph, n: int, blocks: np.ndarray | None,
                 root_cols: np.ndarray) -> sp.csr_matrix:
    """J^T J of the (Jacobian) linear graph, plus the dense information blocks (K, 3P, 3P) on
    each keyframe's root columns root_cols (K, 3P)."""
    i, j, v = gfg.sparseJacobian_()
    i, j = i.astype(np.int64) - 1, j.astype(np.int64) - 1
    keep = j < n  # the last column is the right-hand side
    jac = sp.csc_matrix((v[keep], (i[keep], j[keep])), shape=(int(i.max()) + 1, n))
    h = jac.T @ jac
    if blocks is not None:
        rows = np.broadcast_to(root_cols[:, :, None], blocks.shape)
        cols = np.broadcast_to(root_cols[:, None, :], blocks.shape)
        h = h + sp.csc_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(n, n))
    return h.tocsr()


def root_covariances(gfg: gtsam.GaussianFactorGraph, blocks: np.ndarray | None, values: gtsam.Values,
                     n_people: int, n_keyframes: int) -> list[np.ndarray] | None:
    """(K, 3, 3) marginal covariance of each person's keyframe roots, from a linear graph
    (Jacobian factors: a graph linearised at `values`, whose dimensions it reads) and dense
    information blocks (K, 3P, 3P) on each keyframe's roots (the sensor points eliminated
    already: graph/schur.py) or None; or None (see the module's docstring)."""
    both = root_moments(gfg, blocks, values, n_people, n_keyframes)
    return None if both is None else both[0]


def root_moments(gfg: gtsam.GaussianFactorGraph, blocks: np.ndarray | None, values: gtsam.Values,
                 n_people: int, n_keyframes: int) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
    """As `root_covariances`, with each person's cross-covariance of consecutive keyframe roots:
    per person ((K, 3, 3) Cov(r_k), (K - 1, 3, 3) Cov(r_k, r_k+1)), or None."""
    cols, n = _columns(gfg, values)
    roots = np.full((n_keyframes, n_people), -1, dtype=np.int64)
    biases: dict[int, np.ndarray] = {}  # person -> (K,) first column of each keyframe's velocity bias
    sensors: list[list[int]] = [[] for _ in range(n_keyframes)]
    border: list[int] = []
    keyframe_of = np.full(n, -1, dtype=np.int64)  # per column: its keyframe (-1: border)
    for start, dim, kind in cols:
        span = range(start, start + dim)
        if kind[0] == "r":
            roots[kind[2], kind[1]] = start
            keyframe_of[span] = kind[2]
        elif kind[0] == "v":
            biases.setdefault(kind[1], np.full(n_keyframes, -1, dtype=np.int64))[kind[2]] = start
            keyframe_of[span] = kind[2]
        elif kind[0] == "s":
            sensors[kind[1]] += span
            keyframe_of[span] = kind[1]
        else:
            border += span
    if (roots < 0).any() or any((b < 0).any() for b in biases.values()):
        return None
    h = _information(gfg, n, blocks, (roots[..., None] + np.arange(3)).reshape(n_keyframes, -1))
    # the band: each keyframe's roots, then the velocity biases of those people who have them
    roots = np.column_stack([roots] + [biases[p] for p in sorted(biases)])
    coo = h.tocoo()
    is_root = np.zeros(n, dtype=bool)
    is_root[(roots[..., None] + np.arange(3)).ravel()] = True
    a, b = coo.row, coo.col
    both = (keyframe_of[a] >= 0) & (keyframe_of[b] >= 0)
    # sensors couple only within their keyframe; roots to roots within `width` keyframes
    if ((~is_root[a] | ~is_root[b]) & both & (keyframe_of[a] != keyframe_of[b])).any():
        return None
    rr = both & is_root[a] & is_root[b]
    width = max(1, int(np.abs(keyframe_of[a[rr]] - keyframe_of[b[rr]]).max(initial=0)))
    try:
        covs, cross = _solve(h, roots, sensors, np.array(border, dtype=np.int64), width)
    except np.linalg.LinAlgError:
        return None
    return covs[:n_people], cross[:n_people]


def _band_blocks(h: sp.csr_matrix, root_cols: np.ndarray, width: int,
                 border: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """H's root blocks in one pass over its entries: per group of `width` keyframes its diagonal
    block and its coupling to the next group (lists, the last group's possibly smaller), and each
    keyframe's root-border block (K, m, nb). root_cols (K, m): each keyframe's root columns."""
    k_count, m = root_cols.shape
    n_groups, wm, nb = -(-k_count // width), width * m, len(border)
    keyframe, place, at = (np.full(h.shape[0], -1, dtype=np.int64) for _ in range(3))
    keyframe[root_cols.ravel()] = np.repeat(np.arange(k_count), m)
    place[root_cols.ravel()] = np.arange(k_count * m) % wm  # its place in its group's block
    at[border] = np.arange(nb)
    coo = h.tocoo()
    r, c, v = coo.row, coo.col, coo.data
    kr, kc = keyframe[r], keyframe[c]
    roots = (kr >= 0) & (kc >= 0)
    group = kr // width
    flat = (place[r] * wm + place[c])

    def gather(mask, count):
        return np.bincount(group[mask] * wm * wm + flat[mask], v[mask], count * wm * wm).reshape(count, wm, wm)

    diag = gather(roots & (kc // width == group), n_groups)
    upper = gather(roots & (kc // width == group + 1), n_groups - 1)
    to_border = (kr >= 0) & (at[c] >= 0)
    bnd = np.bincount((kr[to_border] * m + place[r][to_border] % m) * nb + at[c][to_border], v[to_border],
                      k_count * m * nb).reshape(k_count, m, nb)
    last = (k_count - (n_groups - 1) * width) * m  # the last group's size
    return ([diag[i] for i in range(n_groups - 1)] + [diag[-1][:last, :last]],
            [upper[i] for i in range(n_groups - 2)] + ([upper[-1][:, :last]] if n_groups > 1 else []), bnd)


def _solve(h: sp.csr_matrix, roots: np.ndarray, sensors: list[list[int]], border: np.ndarray,
           width: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    k_count, people = roots.shape
    m = 3 * people
    root_cols = (roots[..., None] + np.arange(3)).reshape(k_count, m)  # keyframe-major, person, axis
    nb = len(border)
    groups = [np.arange(lo, min(lo + width, k_count)) for lo in range(0, k_count, width)]
    diag, upper, bnd = _band_blocks(h, root_cols, width, border)
    h_bb = h[border][:, border].toarray() if nb else np.zeros((0, 0))
    c = h_bb.copy()
    if any(len(s) for s in sensors):
        # 1. sensors eliminated per keyframe: their Schur complements replace the diagonal root
        # blocks D, the root-border blocks B and add to the border C
        for k in range(k_count):
            r, s = root_cols[k], np.array(sensors[k], dtype=np.int64)
            outer = np.concatenate([r, border])
            rows = h[outer]
            h_oo = rows[:, outer].toarray()
            if len(s):
                h_os = rows[:, s].toarray()
                h_oo = h_oo - h_os @ np.linalg.solve(h[s][:, s].toarray(), h_os.T)
            a = (k % width) * m
            diag[k // width][a:a + m, a:a + m], bnd[k] = h_oo[:m, :m], h_oo[:m, m:]
            if nb:
                c += h_oo[m:, m:] - h_bb
    # 2. groups of `width` keyframes: block tridiagonal, diagonal blocks of its inverse
    schur, inv = [diag[0]], [np.linalg.inv(diag[0])]
    for i in range(1, len(groups)):
        schur.append(diag[i] - upper[i - 1].T @ inv[i - 1] @ upper[i - 1])
        inv.append(np.linalg.inv(schur[i]))
    cov = [None] * len(groups)
    cov[-1] = inv[-1]
    cross = [None] * (len(groups) - 1)  # Cov(group i, group i + 1)
    for i in range(len(groups) - 2, -1, -1):
        gain = inv[i] @ upper[i]
        cross[i] = -gain @ cov[i + 1]
        cov[i] = inv[i] - cross[i] @ gain.T  # inv + gain cov[i + 1] gain^T
    blocks = np.concatenate([np.stack([cov[i][a * m:(a + 1) * m, a * m:(a + 1) * m] for a in range(len(g))])
                             for i, g in enumerate(groups)])  # (K, m, m)
    # Cov(r_k, r_k+1): inside a group from its own block, across two from their cross block
    nxt = [cov[i][a * m:(a + 1) * m, (a + 1) * m:(a + 2) * m] if a + 1 < len(g) else cross[i][a * m:, :m]
           for i, g in enumerate(groups) for a in range(len(g)) if g[a] + 1 < k_count]
    following = np.stack(nxt) if nxt else np.zeros((0, m, m))  # (K - 1, m, m)
    # 3. the border back in: Sigma = A^-1 + Y M Y^T, Y = A^-1 B, M = (C - B^T Y)^-1
    if nb:
        z = [bnd[g].reshape(-1, nb) for g in groups]
        for i in range(1, len(groups)):
            z[i] = z[i] - upper[i - 1].T @ (inv[i - 1] @ z[i - 1])
        y = [None] * len(groups)
        y[-1] = inv[-1] @ z[-1]
        for i in range(len(groups) - 2, -1, -1):
            y[i] = inv[i] @ (z[i] - upper[i] @ y[i + 1])
        y_all = np.concatenate(y).reshape(k_count, m, nb)
        b_all = bnd.reshape(k_count * m, nb)
        correction = np.linalg.inv(c - b_all.T @ y_all.reshape(k_count * m, nb))
        blocks = blocks + np.einsum("kia,ab,kjb->kij", y_all, correction, y_all)
        following = following + np.einsum("kia,ab,kjb->kij", y_all[:-1], correction, y_all[1:])
    per_person = blocks.reshape(k_count, people, 3, people, 3)
    pairs = following.reshape(k_count - 1, people, 3, people, 3)
    return ([np.ascontiguousarray(per_person[:, p, :, p, :]) for p in range(people)],
            [np.ascontiguousarray(pairs[:, p, :, p, :]) for p in range(people)])  # roots first, then biases
