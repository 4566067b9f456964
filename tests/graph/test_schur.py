"""The Schur LM (graph/schur.py) against gtsam's factors and LM on the same problem."""

import dataclasses

import gtsam
import numpy as np
import pytest

from gipgraph.factors import noise as fnoise
from gipgraph.graph import keys
from gipgraph.graph import solve as graph_solve
from gipgraph.graph.config import load_solver_config
from gipgraph.graph.problem import build_problem
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.graph.schur import KERNEL_CODES, robust_loss
from gipgraph.priors import PriorNoise, oracle_priors


@pytest.mark.parametrize("kernel", ["none", "huber", "cauchy", "geman_mcclure", "tukey"])
def test_robust_loss_is_gtsams(kernel, rng):
    e = rng.normal(0.0, 3.0, 200)
    k = 1.7
    rho, w = robust_loss(e, np.full(200, KERNEL_CODES[kernel]), np.full(200, k))
    model = fnoise.robust(1, 1.0, kernel, k)
    for ei, ri, wi in zip(e, rho, w):
        if kernel == "none":
            assert ri == pytest.approx(0.5 * ei * ei) and wi == 1.0
            continue
        est = model.robust()
        assert ri == pytest.approx(est.loss(ei), rel=1e-12, abs=1e-14)
        assert wi == pytest.approx(est.weight(ei), rel=1e-12, abs=1e-14)


def _problem(session, body, anchors=np.zeros((0, 3)), **overrides):
    priors = oracle_priors(session, PriorNoise(), 0, body)
    ranges = resolve_ranges(session, session.ids)
    cfg = load_solver_config(overrides=[f"{k}={v}" for k, v in overrides.items()])
    start, _ = graph_solve.start_positions(priors, ranges, anchors, cfg)
    shifted = [s + np.array([0.05, -0.03, 0.02]) * (p + 1) for p, s in enumerate(start)]  # not at an optimum
    return build_problem(priors, ranges, shifted, anchors, cfg), cfg


def _with_anchors(gipdb_session, body):
    from tests.io.test_columns import _with_anchors as add

    session = add(gipdb_session[0], body)
    return session, np.stack(list(session.anchors.values()))


@pytest.mark.parametrize("anchored", [False, True])
def test_cost_and_linear_step_are_the_whole_graphs(gipdb_session, body, anchored):
    """The sensor terms' cost is the gtsam graph's error, and the undamped step of the reduced
    system (sensor points eliminated in numpy) is gtsam's Gauss-Newton step on the whole graph."""
    session, anchors = _with_anchors(gipdb_session, body) if anchored else (gipdb_session[0], np.zeros((0, 3)))
    problem, _ = _problem(session, body, anchors)
    for stage in (problem.final, problem.stage(thin=3, floor=False)):
        graph, _ = problem.factor_graph(stage)
        lm = graph_solve._schur(problem, stage)
        assert lm.error(*lm.split(problem.initial)) == pytest.approx(graph.error(problem.initial), rel=1e-12)
        full = graph.linearize(problem.initial).optimize()
        lin, blocks = lm.reduced_system(*lm.split(problem.initial))
        system = gtsam.GaussianFactorGraph()
        system.push_back(lin)
        for f in lm._root_factors(0, blocks, _gradients(lm, problem)):
            system.push_back(f)
        reduced = system.optimize()
        # the gtsam graph pins each anchor variable with a 0.1 mm prior, the sensor terms take it as fixed
        tol = 1e-5 if anchored else 1e-9
        for key in problem.root_keys().ravel().tolist():
            np.testing.assert_allclose(reduced.at(key), full.at(key), atol=tol)


def _gradients(lm, problem):
    """The reduced gradient on every keyframe's roots (undamped), as reduced_system's blocks."""
    values, sensors = lm.split(problem.initial)
    roots = lm.roots(values)
    return np.concatenate([lm._damped(lm._linearise(c, roots, sensors), 0.0)[2] for c in range(len(lm.bounds))])


def test_schur_lm_reaches_gtsams_optimum(gipdb_session, body):
    """Both stages of the robust solve, each optimiser: the same solution and iterations."""
    problem, cfg = _problem(gipdb_session[0], body)
    got = {}
    for optimiser in ("schur", "gtsam"):
        c = dataclasses.replace(cfg, optimiser=optimiser)
        got[optimiser] = graph_solve._robust_solve(problem, c)
    (a, ia, ca), (b, ib, cb) = got["schur"], got["gtsam"]
    assert ia == ib
    for key in list(problem.root_keys().ravel().tolist()) + [keys.floor(), keys.sensor(0, 3, 2)]:
        np.testing.assert_allclose(a.atPoint3(key), b.atPoint3(key), atol=1e-9)
        np.testing.assert_allclose(ca.atPoint3(key), cb.atPoint3(key), atol=1e-9)
    assert a.size() == b.size()


def test_chunks_split_keyframes_without_changing_the_step(gipdb_session, body, monkeypatch):
    """Keyframes taken a few at a time (as a large group is, to bound memory) give the same LM."""
    import gipgraph.graph.schur as schur

    problem, cfg = _problem(gipdb_session[0], body)
    whole = graph_solve.optimise(problem, problem.final, problem.initial, cfg)[0]
    monkeypatch.setattr(schur, "_CHUNK_FLOATS", 9 * 12 * 12 * 7)  # 7 keyframes a chunk (2 people: N = 12)
    lm = graph_solve._schur(problem, problem.final)
    assert len(lm.bounds) > 3
    chunked = graph_solve.optimise(problem, problem.final, problem.initial, cfg)[0]
    for key in problem.root_keys().ravel().tolist():
        np.testing.assert_allclose(chunked.atPoint3(key), whole.atPoint3(key), atol=1e-10)


@pytest.mark.parametrize("people", [1, 2, 3, 4, 7, 16])
def test_root_pieces_hold_every_block_once(people):
    from gipgraph.graph.schur import _cover

    pieces = _cover(people)
    blocks = [b for nodes, mine in pieces for b in mine]
    assert sorted(blocks) == [(a, b) for a in range(people) for b in range(a, people)]
    assert all(len(nodes) <= 3 and all(a in nodes and b in nodes for a, b in mine) for nodes, mine in pieces)
