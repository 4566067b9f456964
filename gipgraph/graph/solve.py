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
from gipgraph.graph.problem import Problem, Stage, build_problem, has_bias_state, motion_terms, step_white, to_frames
from gipgraph.graph.range_bias import less_bias, solution_bias
from gipgraph.graph.schur import Estimate, SchurLM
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


def _covariances(problem: Problem, final: SchurLM, result: "gtsam.Values | Estimate") -> list[np.ndarray] | None:
    """(K, 3, 3) marginal covariance of each person's keyframe roots at `result`, from the final
    stage `final` with its sensor points eliminated (graph/schur.py, graph/covariance.py; where
    that does not have its structure, gtsam.Marginals on the whole graph), or None when singular."""
    people, kcount = len(problem.keyframes.frames), len(problem.keyframes.t)
    fast = _reduced_moments(problem, final, result)
    if fast is not None:
        return fast[0]
    try:
        marginals = gtsam.Marginals(problem.graph, full_values(result))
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
    return SchurLM(rest, problem.sensor_terms(stage), problem.root_keys(), problem.bias_keys())


def full_values(values: "gtsam.Values | Estimate") -> gtsam.Values:
    """A solution as one gtsam Values (the Schur LM's `Estimate` joined)."""
    return values.values() if isinstance(values, Estimate) else values


def optimise(problem: Problem, stage: Stage, initial: "gtsam.Values | Estimate",
             cfg: SolverConfig) -> tuple["gtsam.Values | Estimate", int]:
    """LM on one stage of the problem from `initial`: (solution, iterations), by cfg.optimiser
    (the Schur LM's solution an `Estimate`; `full_values` makes it a gtsam Values)."""
    if cfg.optimiser == "schur":
        lm = _schur(problem, stage)
        values, sensors, iterations = lm.optimise(*lm.split(initial), cfg.max_iterations, cfg.relative_error_tol)
        return lm.join(values, sensors), iterations
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(cfg.max_iterations)
    params.setRelativeErrorTol(cfg.relative_error_tol)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.factor_graph(stage)[0], full_values(initial), params)
    return optimizer.optimize(), optimizer.iterations()


def _trans(priors, problem: Problem, result: "gtsam.Values | Estimate") -> list[np.ndarray]:
    """Solved roots at keyframes -> trans (N, 3) on every prior frame."""
    kf = problem.keyframes
    rest = result.rest if isinstance(result, Estimate) else result
    roots = keys.points_at(rest, problem.root_keys().ravel()).reshape(len(priors), len(kf.t), 3)
    return [to_frames(pr, kf.frames[p], kf.t, roots[p]) for p, pr in enumerate(priors)]


def _robust_solve(problem: Problem, cfg: SolverConfig) -> tuple["gtsam.Values | Estimate", int,
                                                                "gtsam.Values | Estimate", Stage]:
    """LM on the problem from its initial values: (solution, iterations, the convex stage's
    solution: every range pulls there, none is rejected, and that stage; the solution itself and
    the final stage without a convex one)."""
    if not (cfg.convex_start and cfg.between.kernel != "huber"):
        final, iterations = optimise(problem, problem.final, problem.start, cfg)
        return final, iterations, final, problem.final
    # A redescending kernel ignores ranges that a drifting prior puts far off, and then follows
    # the drift. A Huber solve first pulls every range in (on every convex_thin-th
    # between-person factor); the robust one then starts where the ranges agree, on all of them.
    convex = dataclasses.replace(cfg, between=dataclasses.replace(cfg.between, kernel="huber", k=HUBER_K),
                                 relative_error_tol=cfg.convex_tol)
    stage = problem.stage(convex, cfg.convex_thin, floor=False)
    result, first = optimise(problem, stage, problem.start, convex)
    final, second = optimise(problem, problem.final, result, cfg)
    return final, first + second, result, stage


def _reduced_moments(problem: Problem, lm: SchurLM, values: "gtsam.Values | Estimate"):
    """graph/covariance.root_moments of the keyframe roots under lm's stage at `values`, its
    sensor points eliminated first (`SchurLM.reduced_system`): (covariances, consecutive
    cross-covariances) per person, or None."""
    from gipgraph.graph.covariance import root_moments

    people, kcount = len(problem.keyframes.frames), len(problem.keyframes.t)
    rest, sensors = lm.split(values)
    return root_moments(*lm.reduced_system(rest, sensors), rest, people, kcount)


def _moments(problem: Problem, stage: Stage, values: "gtsam.Values | Estimate", cfg: SolverConfig):
    """Per person (Cov(r_k) (K, 3, 3), Cov(r_k, r_k+1) (K-1, 3, 3)) of the keyframe roots under
    `stage` linearised at `values` (graph/covariance.root_moments), or None where singular."""
    from gipgraph.graph.covariance import root_moments

    if cfg.optimiser == "schur":
        moments = _reduced_moments(problem, _schur(problem, stage), values)
    else:
        people, kcount = len(problem.keyframes.frames), len(problem.keyframes.t)
        values = full_values(values)
        moments = root_moments(problem.factor_graph(stage)[0].linearize(values), None, values, people, kcount)
    return None if moments is None else list(zip(*moments))


@dataclass
class LocalSolve:
    """What `local_solve` ends with: the last problem built, its solution, the LM iterations of
    every round and the seconds spent building graphs."""

    problem: Problem
    result: "gtsam.Values | Estimate"  # `full_values` makes it a gtsam Values
    iterations: int
    build_s: float
    bias: np.ndarray | None = None  # each radio's range bias taken off its rows (graph/range_bias.py), or None


def between_outliers(local: LocalSolve) -> float:
    """The share of a solve's between-person ranges that its solution leaves beyond their
    kernel's threshold (`SensorTerms.between_outliers`)."""
    final = _schur(local.problem, local.problem.final)
    return final.terms.between_outliers(final.split(local.result)[1])


def local_solve(priors, ranges: Ranges, start: list[np.ndarray], anchors: np.ndarray,
                cfg: SolverConfig) -> LocalSolve:
    """LM from `start`, then up to `cfg.prior_check.rounds` re-solves with each person's prior
    sigmas scaled per window by how far the ranges pulled the solution from them
    (graph/prior_check.py), each from the last solution, until the scales settle
    (`prior_check.settle`); then, with `range_bias.sigma_m`, `range_bias.rounds` re-solves with
    each radio's range bias (graph/range_bias.py) taken off the rows. The re-solves keep the first
    build's range rows (moving and reducing every row again was a third of an 8 people x 120 s
    solve that re-solved three times: 6.6 s a build against 0.5 s)."""
    problem, result, iterations, build_s, used = _checked_solve(priors, ranges, start, anchors, cfg)
    bias = None
    measured = problem.built_rows()  # the rows as they came in; the problem itself need not stay
    for _ in range(cfg.range_bias.rounds if cfg.range_bias.sigma_m > 0 else 0):
        bias = solution_bias(measured, problem, result, cfg.range_bias)
        t = time.perf_counter()
        problem = build_problem(priors, ranges, _trans(priors, problem, result), anchors, cfg, scales=used,
                                rows_of=less_bias(measured, bias), motion_of=problem)
        build_s += time.perf_counter() - t
        # from the last solution, already in the robust kernel's basin: no convex stage first
        result, more = optimise(problem, problem.final, problem.start, cfg)
        iterations += more
    return LocalSolve(problem, result, iterations, build_s, bias)


def _checked_solve(priors, ranges: Ranges, start: list[np.ndarray], anchors: np.ndarray, cfg: SolverConfig):
    """`local_solve`'s first solve and its prior-check rounds: (the last problem, its solution,
    the LM iterations, the seconds spent building, the sigma scales it was built with or None).
    A function of its own so that the convex stages it keeps die with it."""
    t = time.perf_counter()
    problem = build_problem(priors, ranges, start, anchors, cfg)
    build_s = time.perf_counter() - t
    result, iterations, convex, stage = _robust_solve(problem, cfg)
    check = cfg.prior_check
    terms = lambda prior, frames: motion_terms(prior, frames, cfg,  # noqa: E731
                                               white=step_white(has_bias_state(prior, cfg), cfg))
    used = None
    for _ in range(check.rounds):
        # Residuals where the ranges all pull (the convex stage): at the robust solution a wrong
        # prior has already rejected the ranges that contradict it, and looks right.
        moments = _moments(problem, stage, convex, cfg) if check.redundancy else None
        scales = prior_scales(priors, problem, convex, terms, check, moments, used)
        if all(np.all(o == 1.0) and np.all(d == 1.0) for o, d in scales) or _settled(scales, used, check.settle):
            break  # nothing to rescale, or about the scales the last solve used: it would barely move
        used = scales
        del convex, stage, moments  # the last solve's stages, not to be held through the next one
        t = time.perf_counter()
        problem = build_problem(priors, ranges, _trans(priors, problem, result), anchors, cfg, scales=scales,
                                rows_of=problem)
        build_s += time.perf_counter() - t
        result, more, convex, stage = _robust_solve(problem, cfg)
        iterations += more
    return problem, result, iterations, build_s, used


def _settled(scales, used, tol: float) -> bool:
    """Whether the prior check asks for about the scales the last solve used: at 95 % of the
    keyframes that either rescales, the scale moved by a factor within 1 + tol."""
    if used is None:
        return False
    new, old = (np.concatenate([np.concatenate(pair) for pair in s]) for s in (scales, used))
    moved = (new > 1.0) | (old > 1.0)
    return not moved.any() or float(np.quantile(np.abs(np.log(new[moved] / old[moved])), 0.95)) <= np.log1p(tol)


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
    solved, start = final.split(result), final.split(problem.start)
    stats = {"offset_search_s": t1 - t0, "build_s": t2 - t1, "optimise_s": t3 - t2, "covariance_s": t4 - t3,
             "graph_s": t3 - t0, "iterations": local.iterations, "factors": problem.factor_count,
             "variables": problem.start.rest.size() + len(problem.start.sensors), "keyframes": len(kf.t),
             "ranges_used": problem.n_rows, "range_factors": len(problem.final.rows),
             "outliers": final.terms.outliers(solved[1]),
             "error_initial": final.error(*start), "error_final": final.error(*solved)}
    if local.bias is not None:
        stats["range_bias_rms_cm"] = 100.0 * float(np.sqrt(np.mean(local.bias**2)))
    return Solution(trans, covs, offsets, stats)
