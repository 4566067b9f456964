import copy
import dataclasses

import numpy as np

from gipgraph.graph.config import load_solver_config
from gipgraph.graph.prior_check import prior_scales
from gipgraph.graph.problem import motion_terms
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.graph.problem import build_problem
from gipgraph.graph.solve import _robust_solve, start_positions
from gipgraph.pipeline import Method, make_priors, solve
from tests.graph import rel_rmse


def _scales(session, priors, cfg):
    ranges = resolve_ranges(session, session.ids)
    off = dataclasses.replace(cfg, prior_check=dataclasses.replace(cfg.prior_check, rounds=0))
    start, _ = start_positions(priors, ranges, np.zeros((0, 3)), off)
    problem = build_problem(priors, ranges, start, np.zeros((0, 3)), off)
    _, _, convex = _robust_solve(problem, off)  # the check reads the convex stage, as local_solve does
    return prior_scales(priors, problem, convex, lambda p, f: motion_terms(p, f, cfg),
                        dataclasses.replace(cfg.prior_check, window_s=2.0, max_scale=10.0))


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
    off = dataclasses.replace(cfg, prior_check=dataclasses.replace(cfg.prior_check, rounds=0))
    rel = {name: rel_rmse(solve(session, priors, Method.GRAPH, c).trans, session)
           for name, c in (("on", cfg), ("off", off))}
    assert rel["on"] < 0.8 * rel["off"]


def test_small_excesses_keep_their_weight_and_repeated_scales_stop_the_rounds():
    from gipgraph.graph.config import PriorCheckConfig
    from gipgraph.graph.prior_check import _window_scale
    from gipgraph.graph.solve import _same_scales

    window = np.repeat(np.arange(3), 100)
    chi2 = np.concatenate([np.full(100, 1.0), np.full(100, 3.0 * 1.44), np.full(100, 3.0 * 4.0)])  # x1, x1.2, x2
    dof = np.full(300, 3.0)
    strict = _window_scale(chi2, dof, window, 3, PriorCheckConfig(min_scale=1.0))
    np.testing.assert_allclose(strict, [1.0, 1.2, 2.0])
    np.testing.assert_allclose(_window_scale(chi2, dof, window, 3, PriorCheckConfig(min_scale=1.5)), [1.0, 1.0, 2.0])
    scales = [(np.array([1.0, 2.0]), np.array([3.0, 1.0]))]
    assert not _same_scales(scales, None)
    assert _same_scales([(np.array([1.05, 2.1]), np.array([3.0, 1.0]))], scales)
    assert not _same_scales([(np.array([1.0, 2.5]), np.array([3.0, 1.0]))], scales)
