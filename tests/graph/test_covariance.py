"""The structured root covariances equal gtsam.Marginals' (with the floor as a border)."""

import dataclasses

import gtsam
import numpy as np
import pytest

from gipgraph.graph import keys
from gipgraph.graph import solve as graph_solve
from gipgraph.graph.config import load_solver_config
from gipgraph.graph.covariance import root_covariances, root_moments
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.priors import PriorNoise, oracle_priors


@pytest.mark.parametrize("biased", [False, True])
def test_root_covariances_equal_gtsams_marginals(gipdb_session, body, monkeypatch, biased):
    """Biased: the priors state a persistent velocity error, and the graph's velocity-bias
    state joins the roots' band."""
    session, _ = gipdb_session
    priors = oracle_priors(session, PriorNoise(), 0, body)
    if biased:
        priors = [dataclasses.replace(p, vel_bias_sigma=np.full(len(p.t), 0.2)) for p in priors]
    ranges = resolve_ranges(session, session.ids)
    seen = {}

    def keep(problem, final, result):
        seen["problem"], seen["result"] = problem, result
        return None

    monkeypatch.setattr(graph_solve, "_covariances", keep)
    cfg = load_solver_config(overrides=["vel_bias_tau_s=1"] if biased else [])
    assert cfg.floor_sigma > 0  # the floor is the border variable the method must handle
    graph_solve.solve_graph(priors, ranges, np.zeros((0, 3)), cfg)
    problem, result = seen["problem"], graph_solve.full_values(seen["result"])
    k = len(problem.keyframes.t)
    marginals = gtsam.Marginals(problem.graph, result)
    whole = root_covariances(problem.graph.linearize(result), None, result, len(priors), k)
    lm = graph_solve._schur(problem, problem.final)
    reduced = root_covariances(*lm.reduced_system(*lm.split(result)), result, len(priors), k)  # sensors eliminated first
    for p in range(len(priors)):
        ref = np.stack([marginals.marginalCovariance(keys.root(p, i)) for i in range(k)])
        for got in (whole[p], reduced[p]):
            np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
    # consecutive keyframes' cross-covariance, inside a group of the band's width and across two,
    # with the sensor points eliminated first and from the whole graph
    reduced_next = root_moments(*lm.reduced_system(*lm.split(result)), result, len(priors), k)[1]
    whole_next = root_moments(problem.graph.linearize(result), None, result, len(priors), k)[1]
    for p in range(len(priors)):
        for i in range(k - 1):
            joint = gtsam.KeyVector([keys.root(p, i), keys.root(p, i + 1)])
            ref = marginals.jointMarginalCovariance(joint).at(keys.root(p, i), keys.root(p, i + 1))
            for got in (reduced_next[p][i], whole_next[p][i]):
                np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-10 * np.abs(ref).max())
    # a factor across keyframes between sensor points breaks the structure: None, and the caller falls back
    graph = problem.graph.clone()
    graph.add(gtsam.BetweenFactorPoint3(keys.sensor(0, 0, 0), keys.sensor(0, 2, 0), np.zeros(3),
                                        gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
    assert root_covariances(graph.linearize(result), None, result, len(priors), k) is None
