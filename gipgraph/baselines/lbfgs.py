"""GIP's two-step L-BFGS fusion (paper section 3.4-3.5), generalised to any number of people.

Faithful to the paper and its public code: dense per-frame distance matrices, plain squared
error, L-BFGS with at most 4 iterations per step and history 10, strong-Wolfe line search, 10
steps per stage (40 iterations).
1. Initial position: one offset per person (the first fixed at 0), minimising the MSE between
   the full predicted and measured (6P x 6P) distance matrices over all frames.
2. Trajectory: all translations, minimising the between-person MSE plus
   lambda_1 |dT - dT_prior|^2 + lambda_2 |d2T - d2T_prior|^2 (lambda_1 = lambda_2 = 0.05).
The dense matrices are filled from the range rows by linear interpolation in time per pair
(the paper's data has a value for every pair at every frame). Unlike the official code, nobody
is first moved to the true start: every person starts at its own prior's origin (offset 0).
"""

from __future__ import annotations

import numpy as np

LAMBDA_1 = LAMBDA_2 = 0.05
STEPS, MAX_ITER, HISTORY = 10, 4, 10


def dense_distances(ranges, n_people: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, G, G) distances at frame times t, G = 6 n_people, and (G, G) mask of pairs ever measured."""
    g = 6 * n_people
    dense = np.zeros((len(t), g, g))
    seen = np.zeros((g, g), dtype=bool)
    sel = ranges.between | ranges.within
    a = ranges.pa[sel] * 6 + ranges.ja[sel]
    b = ranges.pb[sel] * 6 + ranges.jb[sel]
    rt, rd = ranges.t[sel], ranges.d[sel]
    pair = np.minimum(a, b) * g + np.maximum(a, b)
    for pid in np.unique(pair):
        m = pair == pid
        i, j = divmod(int(pid), g)
        dense[:, i, j] = dense[:, j, i] = np.interp(t, rt[m], rd[m])
        seen[i, j] = seen[j, i] = True
    return dense, seen


def _lbfgs(params, closure) -> None:
    import torch

    opt = torch.optim.LBFGS(params, history_size=HISTORY, max_iter=MAX_ITER, line_search_fn="strong_wolfe")
    for _ in range(STEPS):
        opt.step(closure)


def solve_lbfgs(priors, ranges, offsets0: np.ndarray | None = None) -> list[np.ndarray]:
    """Per person: trans (N, 3) in the shared frame (person 0's prior frame). Priors share one clock."""
    import torch

    n_people = len(priors)
    n = min(len(p.t) for p in priors)
    t = priors[0].t[:n]
    dense, seen = dense_distances(ranges, n_people, t)
    target = torch.as_tensor(dense)
    offsets = torch.as_tensor(np.asarray(priors_offsets(priors, n)))  # (P, N, 6, 3): sensor - trans
    trans_prior = torch.as_tensor(np.stack([p.trans[:n] for p in priors]))  # (P, N, 3)
    person = np.repeat(np.arange(n_people), 6)
    between = torch.as_tensor((person[:, None] != person[None]) & seen)

    def distances(trans):  # (P, N, 3) -> (N, G, G)
        pts = (trans[:, :, None] + offsets).permute(1, 0, 2, 3).reshape(n, 6 * n_people, 3)
        return torch.cdist(pts, pts)

    start = torch.zeros(n_people - 1, 3, dtype=torch.float64) if offsets0 is None else torch.as_tensor(offsets0[1:])
    shift = start.clone().requires_grad_(True)
    seen_t = torch.as_tensor(seen)

    def init_closure():
        opt_zero(shift)
        full = torch.cat([torch.zeros(1, 3, dtype=torch.float64), shift])
        loss = ((distances(trans_prior + full[:, None]) - target)[:, seen_t] ** 2).mean()
        loss.backward()
        return loss

    with torch.enable_grad():
        _lbfgs([shift], init_closure)
        placed = (trans_prior + torch.cat([torch.zeros(1, 3, dtype=torch.float64), shift.detach()])[:, None]).clone()
        trans = placed.clone().requires_grad_(True)
        v0, a0 = placed[:, 1:] - placed[:, :-1], placed[:, 2:] - 2 * placed[:, 1:-1] + placed[:, :-2]

        def traj_closure():
            opt_zero(trans)
            uwb = ((distances(trans) - target)[:, between] ** 2).mean()
            vel = ((trans[:, 1:] - trans[:, :-1] - v0) ** 2).mean()
            acc = ((trans[:, 2:] - 2 * trans[:, 1:-1] + trans[:, :-2] - a0) ** 2).mean()
            loss = uwb + LAMBDA_1 * vel + LAMBDA_2 * acc
            loss.backward()
            return loss

        _lbfgs([trans], traj_closure)
    out = trans.detach().numpy()
    return [np.concatenate([out[p], priors[p].trans[n:] - priors[p].trans[n - 1] + out[p, -1]]) if len(priors[p].t) > n
            else out[p] for p in range(n_people)]


def opt_zero(x) -> None:
    if x.grad is not None:
        x.grad.zero_()


def priors_offsets(priors, n: int) -> np.ndarray:
    return np.stack([p.sensor_offsets[:n] for p in priors])


def lbfgs_solution(priors, ranges, anchors: np.ndarray, cfg, covariance: bool = True):
    """`solve_lbfgs` as a fusion method (pipeline.fuser): anchors, the solver config and
    covariances do not exist in the paper's fusion and are ignored; no covariance comes back."""
    from gipgraph.graph.solve import Solution

    return Solution(solve_lbfgs(priors, ranges), [None] * len(priors), None)
