"""The Schur LM (graph/schur.py) against gtsam's factors and LM on the same problem."""

import dataclasses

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


def _problem(session, body, anchors=np.zeros((0, 3)), biased=False, **overrides):
    """The session's oracle-prior problem, moved off its optimum; biased: the priors state a
    persistent velocity error (0.2 m/s) and the graph has its velocity-bias state (tau 1 s)."""
    priors = oracle_priors(session, PriorNoise(), 0, body)
    if biased:
        priors = [dataclasses.replace(p, vel_bias_sigma=np.full(len(p.t), 0.2)) for p in priors]
        overrides = {"vel_bias_tau_s": 1.0, **overrides}
    ranges = resolve_ranges(session, session.ids)
    cfg = load_solver_config(overrides=[f"{k}={v}" for k, v in overrides.items()])
    start, _ = graph_solve.start_positions(priors, ranges, anchors, cfg)
    shifted = [s + np.array([0.05, -0.03, 0.02]) * (p + 1) for p, s in enumerate(start)]  # not at an optimum
    return build_problem(priors, ranges, shifted, anchors, cfg), cfg


def _with_anchors(gipdb_session, body):
    from tests.io.test_columns import _with_anchors as add

    session = add(gipdb_session[0], body)
    return session, np.stack(list(session.anchors.values()))


@pytest.mark.parametrize("anchored, biased", [(False, False), (True, False), (False, True)])
def test_cost_and_linear_step_are_the_whole_graphs(gipdb_session, body, anchored, biased):
    """The sensor terms' cost is the gtsam graph's error, and the undamped step of the reduced
    system (sensor points eliminated in numpy, the roots, and the velocity biases where the
    graph has them, solved banded with the floor as a border) is gtsam's Gauss-Newton step on
    the whole graph, roots and sensor points."""
    session, anchors = _with_anchors(gipdb_session, body) if anchored else (gipdb_session[0], np.zeros((0, 3)))
    problem, _ = _problem(session, body, anchors, biased)
    n_keyframes = len(problem.keyframes.t)
    assert problem.bias_keys().shape == ((2 if biased else 0), n_keyframes)
    for stage in (problem.final, problem.stage(thin=3, floor=False)):
        graph, _ = problem.factor_graph(stage)
        lm = graph_solve._schur(problem, stage)
        values, sensors = lm.split(problem.initial)
        assert lm.error(values, sensors) == pytest.approx(graph.error(problem.initial), rel=1e-12)
        full = graph.linearize(problem.initial).optimize()
        delta, dsens = lm._step(lm.rest.linearize(values), values, sensors, 0.0)
        # the gtsam graph pins each anchor variable with a 0.1 mm prior, the sensor terms take it as fixed
        tol = 1e-5 if anchored else 1e-9
        biases = [keys.velocity_bias(p, k) for p in range(2) for k in range(n_keyframes)] if biased else []
        for key in problem.root_keys().ravel().tolist() + [keys.floor()] * stage.floor + biases:
            np.testing.assert_allclose(delta.at(key), full.at(key), atol=tol)
        sensor_keys = keys.sensor_array(*lm.terms.points.T)
        np.testing.assert_allclose(dsens, np.stack([full.at(k) for k in sensor_keys]), atol=tol)


def test_banded_root_solve_is_a_dense_solve(rng):
    """_solve_roots on a random positive definite system of roots banded in keyframes (shuffled
    among the other variables) and two border variables that touch every root."""
    import scipy.sparse as sp

    from gipgraph.graph.schur import _solve_roots

    k_count, people = 9, 3
    n = k_count * people + 2
    roots = rng.permutation(n)[: k_count * people].reshape(k_count, people)
    dense = np.zeros((3 * n, 3 * n))
    for k in range(k_count):
        for far in range(3):  # keyframe k couples with k + 1 and k + 2
            if k + far < k_count:
                cols = np.concatenate([3 * roots[k][:, None] + np.arange(3),
                                       3 * roots[k + far][:, None] + np.arange(3)]).ravel()
                block = rng.normal(size=(len(cols), len(cols)))
                dense[np.ix_(cols, cols)] += block @ block.T
    link = rng.normal(size=(3 * n, 6))
    dense += 0.1 * link @ link.T + np.eye(3 * n)  # the border's six columns reach everything
    rhs = rng.normal(size=3 * n)
    np.testing.assert_allclose(_solve_roots(sp.csr_matrix(dense), rhs, roots), np.linalg.solve(dense, rhs),
                               rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("biased", [False, True])
def test_schur_lm_reaches_gtsams_optimum(gipdb_session, body, biased):
    """Both stages of the robust solve, each optimiser: the same solution and iterations (with
    and without the velocity-bias state)."""
    problem, cfg = _problem(gipdb_session[0], body, biased=biased)
    got = {}
    for optimiser in ("schur", "gtsam"):
        c = dataclasses.replace(cfg, optimiser=optimiser)
        got[optimiser] = graph_solve._robust_solve(problem, c)
    (a, ia, ca, _), (b, ib, cb, _) = got["schur"], got["gtsam"]
    assert ia == ib
    a, ca = graph_solve.full_values(a), graph_solve.full_values(ca)
    for key in list(problem.root_keys().ravel().tolist()) + [keys.floor(), keys.sensor(0, 3, 2)]:
        np.testing.assert_allclose(a.atPoint3(key), b.atPoint3(key), atol=1e-9)
        np.testing.assert_allclose(ca.atPoint3(key), cb.atPoint3(key), atol=1e-9)
    assert a.size() == b.size()


def test_chunks_split_keyframes_without_changing_the_step(gipdb_session, body, monkeypatch):
    """Keyframes taken a few at a time (as a large group is, to bound memory) give the same LM."""
    import gipgraph.graph.schur as schur

    problem, cfg = _problem(gipdb_session[0], body)
    whole = graph_solve.full_values(graph_solve.optimise(problem, problem.final, problem.initial, cfg)[0])
    monkeypatch.setattr(schur, "_CHUNK_FLOATS", 9 * 12 * 12 * 7)  # 7 keyframes a chunk (2 people: N = 12)
    lm = graph_solve._schur(problem, problem.final)
    assert len(lm.bounds) > 3
    chunked = graph_solve.full_values(graph_solve.optimise(problem, problem.final, problem.initial, cfg)[0])
    for key in problem.root_keys().ravel().tolist():
        np.testing.assert_allclose(chunked.atPoint3(key), whole.atPoint3(key), atol=1e-10)


def test_the_blocks_cholesky_solve_equals_lu_and_takes_lu_where_a_block_is_not_positive_definite():
    from gipgraph.graph.schur import _spd_solve

    rng = np.random.default_rng(0)
    m = rng.normal(size=(4, 6, 6))
    a = m @ m.transpose(0, 2, 1) + 0.1 * np.eye(6)
    a[2] = np.diag([1.0, -2.0, 3.0, 1.0, 1.0, 1.0])  # symmetric, not positive definite
    b = rng.normal(size=(4, 6, 3))
    np.testing.assert_allclose(_spd_solve(a, b), np.linalg.solve(a, b), rtol=1e-10, atol=1e-12)


def test_threads_change_nothing(gipdb_session, body, monkeypatch):
    """The chunks and range rows worked side by side (`runtime.thread_map`) give the LM that one
    thread gives, to the last bit, and thread_map keeps the items' order."""
    import gipgraph.graph.schur as schur
    from gipgraph.runtime import thread_map

    problem, cfg = _problem(gipdb_session[0], body)
    monkeypatch.setattr(schur, "_CHUNK_FLOATS", 9 * 12 * 12 * 7)  # several chunks (2 people: N = 12)
    monkeypatch.setattr(schur, "_MIN_CHUNK_FLOATS", 0)
    monkeypatch.setattr(schur, "_RANGE_ROWS", 500)
    solved = {}
    for threads in ("1", "2"):
        monkeypatch.setenv("GIPGRAPH_THREADS", threads)
        assert thread_map(lambda x: x * x, range(7)) == [x * x for x in range(7)]
        nested = thread_map(lambda x: thread_map(lambda y: x * y, range(3)), range(4))  # no deadlock
        assert nested == [[x * y for y in range(3)] for x in range(4)]
        result, iterations = graph_solve.optimise(problem, problem.final, problem.initial, cfg)
        solved[threads] = keys.points_at(result.rest, problem.root_keys().ravel()), iterations
    np.testing.assert_array_equal(solved["1"][0], solved["2"][0])
    assert solved["1"][1] == solved["2"][1]
