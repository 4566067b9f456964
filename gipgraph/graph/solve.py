"""Batch solve: global offset search, then Levenberg-Marquardt on the whole graph."""

from __future__ import annotations

import dataclasses
import numbers
import time
from dataclasses import dataclass, field

import gtsam
import numpy as np

from gipgraph.factors.noise import HUBER_K
from gipgraph.graph import keys
from gipgraph.graph.config import SolverConfig
from gipgraph.graph.offsets import bin_ranges, initial_offsets, offset_track
from gipgraph.graph.prior_check import prior_scales
from gipgraph.graph.problem import Problem, Stage, build_problem, motion_terms, to_frames
from gipgraph.graph.schur import SchurLM
from gipgraph.graph.ranges import Ranges


@dataclass
class Solution:
    """What every fusion method returns (pipeline.fuser), per person on the prior's own frames:
    trans (N, 3) and its covariance (N, 3, 3) or None. `stats` holds scalars only (seconds,
    counts, errors: they go to the result's timings); `online`, from the online tracker, what it
    answered for each frame as it arrived (NaN before the warm-up and where a newer frame came
    in the same update)."""

    trans: list[np.ndarray]
    trans_cov: list[np.ndarray | None]
    offsets: np.ndarray | None  # (P, 3) from the global search (None: the method has none)
    stats: dict[str, float] = field(default_factory=dict)
    online: list[np.ndarray] | None = None

    def __post_init__(self) -> None:
        arrays = [k for k, v in self.stats.items() if not isinstance(v, numbers.Real) or isinstance(v, bool)]
        if arrays:
            raise TypeError(f"Solution.stats holds scalars only; {arrays[0]!r} is a {type(self.stats[arrays[0]]).__name__}")


def _covariances(problem: Problem, final: SchurLM, result: gtsam.Values) -> list[np.ndarray] | None:
    """(K, 3, 3) marginal covariance of each person's keyframe roots at `result`, from the final
    stage `final` with its sensor points eliminated (graph/schur.py, graph/covariance.py; where
    that does not have its structure, gtsam.Marginals on the whole graph), or None when singular."""
    from gipgraph.graph.covariance import root_covariances

    people, kcount = len(problem.keyframes.frames), len(problem.keyframes.t)
    fast = root_covariances(*final.reduced_system(*final.split(result)), result, people, kcount)
    if fast is not None:
        return fast
    try:
        marginals = gtsam.Marginals(problem.graph, result)
    except RuntimeError:
        return None
    return [np.stack([marginals.marginalCovariance(keys.root(p, k)) for k in range(kcount)]) for p in range(people)]


def frame_covariances(priors, kf, covs_kf: list[np.ndarray]) -> list[np.ndarray]:
    """Keyframe root covariances (K, 3, 3) per person -> (N, 3, 3) on every frame (nearest keyframe)."""
    out = []
    for p, pr in enumerate(priors):
        nearest = np.clip(np.rint(np.interp(pr.t, kf.t, np.arange(len(kf.t)))).astype(int), 0, len(kf.t) - 1)
        out.append(covs_kf[p][nearest])
    return out


def _schur(problem: Problem, stage: Stage) -> SchurLM:
    rest = gtsam.NonlinearFactorGraph()
    rest.push_back(problem.rest)
    if stage.floor:
        rest.push_back(problem.floor)
    return SchurLM(rest, problem.sensor_terms(stage), problem.root_keys())


def optimise(problem: Problem, stage: Stage, initial: gtsam.Values, cfg: SolverConfig) -> tuple[gtsam.Values, int]:
    """LM on one stage of the problem from `initial`: (solution, iterations), by cfg.optimiser."""
    if cfg.optimiser == "schur":
        lm = _schur(problem, stage)
        values, sensors, iterations = lm.optimise(*lm.split(initial), cfg.max_iterations, cfg.relative_error_tol)
        return lm.join(values, sensors), iterations
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(cfg.max_iterations)
    params.setRelativeErrorTol(cfg.relative_error_tol)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.factor_graph(stage)[0], initial, params)
    return optimizer.optimize(), optimizer.iterations()


def _trans(priors, problem: Problem, result: gtsam.Values) -> list[np.ndarray]:
    """Solved roots at keyframes -> trans (N, 3) on every prior frame."""
    kf = problem.keyframes
    roots = [np.stack([result.atPoint3(keys.root(p, k)) for k in range(len(kf.t))]) for p in range(len(priors))]
    return [to_frames(pr, kf.frames[p], kf.t, roots[p]) for p, pr in enumerate(priors)]


def _robust_solve(problem: Problem, cfg: SolverConfig) -> tuple[gtsam.Values, int, gtsam.Values]:
    """LM on the problem from its initial values: (solution, iterations, the convex stage's
    solution: every range pulls there, none is rejected; the solution itself without that stage)."""
    first, result = 0, None
    if cfg.convex_start and cfg.between.kernel != "huber":
        # A redescending kernel ignores ranges that a drifting prior puts far off, and then follows
        # the drift. A Huber solve first pulls every range in (on every convex_thin-th
        # between-person factor); the robust one then starts where the ranges agree, on all of them.
        convex = dataclasses.replace(cfg, between=dataclasses.replace(cfg.between, kernel="huber", k=HUBER_K),
                                     relative_error_tol=cfg.convex_tol)
        result, first = optimise(problem, problem.stage(convex, cfg.convex_thin, floor=False), problem.initial, convex)
    final, second = optimise(problem, problem.final, problem.initial if result is None else result, cfg)
    return final, first + second, final if result is None else result


@dataclass
class LocalSolve:
    """What `local_solve` ends with: the last problem built, its solution, the LM iterations of
    every round and the seconds spent building graphs."""

    problem: Problem
    result: gtsam.Values
    iterations: int
    build_s: float


def local_solve(priors, ranges: Ranges, start: list[np.ndarray], anchors: np.ndarray,
                cfg: SolverConfig) -> LocalSolve:
    """LM from `start`, then up to `cfg.prior_check.rounds` re-solves with each person's prior
    sigmas scaled per window by how far the ranges pulled the solution from them
    (graph/prior_check.py), each from the last solution. The re-solves keep the first build's
    range rows (moving and reducing every row again was a third of an 8 people x 120 s solve
    that re-solved three times: 6.6 s a build against 0.5 s)."""
    t = time.perf_counter()
    problem = build_problem(priors, ranges, start, anchors, cfg)
    build_s = time.perf_counter() - t
    result, iterations, convex = _robust_solve(problem, cfg)
    check = cfg.prior_check
    terms = lambda prior, frames: motion_terms(prior, frames, cfg)  # noqa: E731
    used = None
    for _ in range(check.rounds):
        # Residuals where the ranges all pull (the convex stage): at the robust solution a wrong
        # prior has already rejected the ranges that contradict it, and looks right.
        scales = prior_scales(priors, problem, convex, terms, check)
        if all(np.all(o == 1.0) and np.all(d == 1.0) for o, d in scales) or _same_scales(scales, used):
            break  # nothing to rescale, or the scales the last solve already used: it would repeat itself
        used = scales
        t = time.perf_counter()
        problem = build_problem(priors, ranges, _trans(priors, problem, result), anchors, cfg, scales=scales,
                                rows_of=problem)
        build_s += time.perf_counter() - t
        result, more, convex = _robust_solve(problem, cfg)
        iterations += more
    return LocalSolve(problem, result, iterations, build_s)


def _same_scales(scales, used, rtol: float = 0.1) -> bool:
    """Whether the prior check asks for the scales (within rtol) that the last solve used."""
    return used is not None and all(np.allclose(a, b, rtol=rtol) for new, old in zip(scales, used)
                                    for a, b in zip(new, old))


def start_positions(priors, ranges: Ranges, anchors: np.ndarray, cfg: SolverConfig) -> tuple[list[np.ndarray], np.ndarray]:
    """Start of the local solve: (per person trans (N, 3) in the shared frame, (P, 3) start offsets),
    from the global offset search and, with `offsets.track_window_s`, the drift-following track."""
    binned = bin_ranges(priors, ranges, anchors, cfg.offsets)
    offsets = initial_offsets(priors, ranges, anchors, cfg.offsets, binned)
    if cfg.offsets.track_window_s <= 0:
        return [pr.trans + o for pr, o in zip(priors, offsets)], offsets
    centres, track = offset_track(priors, ranges, anchors, cfg.offsets, offsets, binned)
    return [pr.trans + np.stack([np.interp(pr.t, centres, track[:, p, i]) for i in range(3)], axis=1)
            for p, pr in enumerate(priors)], offsets


def solve_graph(priors, ranges: Ranges, anchors: np.ndarray, cfg: SolverConfig,
                covariance: bool = True) -> Solution:
    """Offsets by global search, then LM over all people; trans mapped back to every frame
    (BLAS on one thread: `runtime.one_blas_thread`)."""
    from gipgraph.runtime import one_blas_thread

    with one_blas_thread():
        return _solve_graph(priors, ranges, anchors, cfg, covariance)


def _solve_graph(priors, ranges: Ranges, anchors: np.ndarray, cfg: SolverConfig, covariance: bool) -> Solution:
    t0 = time.perf_counter()
    start, offsets = start_positions(priors, ranges, anchors, cfg)
    t1 = time.perf_counter()
    local = local_solve(priors, ranges, start, anchors, cfg)
    problem, result = local.problem, local.result
    t2 = t1 + local.build_s
    t3 = time.perf_counter()
    trans = _trans(priors, problem, result)
    kf = problem.keyframes
    final = _schur(problem, problem.final)
    covs_kf = _covariances(problem, final, result) if covariance else None
    covs = frame_covariances(priors, kf, covs_kf) if covs_kf is not None else [None] * len(priors)
    t4 = time.perf_counter()
    solved, start = final.split(result), final.split(problem.initial)
    stats = {"offset_search_s": t1 - t0, "build_s": t2 - t1, "optimise_s": t3 - t2, "covariance_s": t4 - t3,
             "graph_s": t3 - t0, "iterations": local.iterations, "factors": problem.factor_count,
             "variables": problem.initial.size(), "keyframes": len(kf.t), "ranges_used": problem.n_rows,
             "range_factors": len(problem.final.rows), "outliers": final.terms.outliers(solved[1]),
             "error_initial": final.error(*start), "error_final": final.error(*solved)}
    return Solution(trans, covs, offsets, stats)
