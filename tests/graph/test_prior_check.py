import copy
import dataclasses

import numpy as np

from gipgraph.graph.config import load_solver_config
from gipgraph.graph.prior_check import prior_scales
from gipgraph.graph.problem import motion_terms
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.graph.problem import build_problem
from gipgraph.graph.solve import _moments, _robust_solve, start_positions
from gipgraph.pipeline import Method, make_priors, solve
from tests.graph import rel_rmse


def _scales(session, priors, cfg, redundancy: bool = True):
    ranges = resolve_ranges(session, session.ids)
    off = dataclasses.replace(cfg, prior_check=dataclasses.replace(cfg.prior_check, rounds=0))
    start, _ = start_positions(priors, ranges, np.zeros((0, 3)), off)
    problem = build_problem(priors, ranges, start, np.zeros((0, 3)), off)
    _, _, convex, stage = _robust_solve(problem, off)  # the check reads the convex stage, as local_solve does
    moments = _moments(problem, stage, convex, cfg) if redundancy else None
    return prior_scales(priors, problem, convex, lambda p, f: motion_terms(p, f, cfg),
                        dataclasses.replace(cfg.prior_check, window_s=2.0, max_scale=10.0), moments)


def test_an_honest_prior_keeps_its_weight(gipdb_session, body):
    session, _ = gipdb_session
    cfg = load_solver_config()
    scales = _scales(session, make_priors(session, "oracle", 0, body), cfg)
    for off, disp in scales:
        assert np.median(off) == 1.0 and np.median(disp) == 1.0


def test_the_ranges_overrule_a_prior_that_drifts_more_than_it_says(gipdb_session, body):
    session, _ = gipdb_session
    cfg = load_solver_config()
    priors = copy.deepcopy(make_priors(session, "oracle", 0, body))
    t = priors[1].t - priors[1].t[0]
    # from 4 s on, person 2's prior walks off sideways at 0.5 m/s, sigmas unchanged
    priors[1].trans = priors[1].trans + np.maximum(t - 4.0, 0.0)[:, None] * np.array([0.0, 0.5, 0.0])
    scales = _scales(session, priors, cfg)
    k_late = len(scales[1][1]) // 2
    assert scales[1][1][k_late:].mean() > 2.0 and scales[0][1].mean() < scales[1][1].mean()
    # measured against the priors' redundancy, the scale asked for is larger than against 3 per
    # prior: part of a prior's error goes into the solution, and dividing by 3 ignores it
    naive = _scales(session, priors, cfg, redundancy=False)
    assert scales[1][1][k_late:].mean() > 1.1 * naive[1][1][k_late:].mean()
    off = dataclasses.replace(cfg, prior_check=dataclasses.replace(cfg.prior_check, rounds=0))
    rel = {name: rel_rmse(solve(session, priors, Method.GRAPH, c).trans, session)
           for name, c in (("on", cfg), ("off", off))}
    assert rel["on"] < 0.8 * rel["off"]


def test_small_excesses_keep_their_weight_and_settled_scales_stop_the_rounds():
    from gipgraph.graph.config import PriorCheckConfig
    from gipgraph.graph.prior_check import _window_scale
    from gipgraph.graph.solve import _settled

    window = np.repeat(np.arange(3), 100)
    chi2 = np.concatenate([np.full(100, 1.0), np.full(100, 3.0 * 1.44), np.full(100, 3.0 * 4.0)])  # x1, x1.2, x2
    dof = np.full(300, 3.0)
    strict = _window_scale(chi2, dof, window, 3, PriorCheckConfig(min_scale=1.0))
    np.testing.assert_allclose(strict, [1.0, 1.2, 2.0])
    np.testing.assert_allclose(_window_scale(chi2, dof, window, 3, PriorCheckConfig(min_scale=1.5)), [1.0, 1.0, 2.0])
    # a window the last solve rescaled takes its estimate, below min_scale or passing the test
    again = _window_scale(chi2, dof, window, 3, PriorCheckConfig(min_scale=1.5), np.array([False, True, True]))
    np.testing.assert_allclose(again, [1.0, 1.2, 2.0])
    # under one degree of freedom of redundancy in a window, the ranges cannot tell: weight kept
    np.testing.assert_allclose(_window_scale(chi2, np.full(300, 0.005), window, 3, PriorCheckConfig()), [1.0, 1.0, 1.0])
    scales = [(np.ones(40), np.concatenate([np.full(20, 3.0), np.ones(20)]))]
    assert not _settled(scales, None, 0.25)
    near = [(np.ones(40), np.concatenate([np.full(20, 3.3), np.ones(20)]))]  # +10 % everywhere it rescales
    assert _settled(near, scales, 0.25) and not _settled(near, scales, 0.05)
    one = [(np.ones(40), np.concatenate([np.full(19, 3.0), [6.0], np.ones(20)]))]  # one keyframe of 20 doubled
    assert _settled(one, scales, 0.25)
    moved = [(np.ones(40), np.concatenate([np.full(20, 3.0), np.full(5, 2.0), np.ones(15)]))]  # 5 more rescaled
    assert not _settled(moved, scales, 0.25)


def test_a_displacement_priors_redundancy_is_what_the_solution_leaves_it():
    from gipgraph.graph.prior_check import displacement_redundancy

    eye = np.eye(3)[None]
    sigma = np.full(3, 0.1)
    # roots fixed by the ranges: the whole prior is redundant
    np.testing.assert_allclose(displacement_redundancy(np.zeros((4, 3, 3)), np.zeros((3, 3, 3)), sigma), 3.0)
    # the step as uncertain as the prior (the prior alone sets it): nothing redundant
    cov, following = np.repeat(0.5 * 0.01 * eye, 4, 0), np.zeros((3, 3, 3))
    np.testing.assert_allclose(displacement_redundancy(cov, following, sigma), 0.0, atol=1e-12)
    # correlated roots: Var(r1 - r0) = 2 (c - f) per axis
    cov, following = np.repeat(0.004 * eye, 4, 0), np.repeat(0.003 * eye, 3, 0)
    np.testing.assert_allclose(displacement_redundancy(cov, following, sigma), 3.0 - 3 * 2 * 0.001 / 0.01)
