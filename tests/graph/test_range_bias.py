import dataclasses

import numpy as np

from gipgraph.graph.config import RangeBiasConfig, load_solver_config
from gipgraph.graph.range_bias import estimate, radios
from gipgraph.graph.ranges import ANCHOR, resolve_ranges
from gipgraph.pipeline import make_priors


def _rows(rng, bias, rows_per_pair=40, nlos=0.2):
    """Residuals of every pair of the radios: b_a + b_b, noise, and an NLOS share lengthened."""
    a, b = np.triu_indices(len(bias), 1)
    a, b = np.repeat(a, rows_per_pair), np.repeat(b, rows_per_pair)
    r = bias[a] + bias[b] + rng.normal(0, 0.02, len(a))
    r += np.where(rng.random(len(a)) < nlos, rng.exponential(0.15, len(a)), 0.0)
    return r, a, b


def test_estimate_recovers_radio_biases_through_blocked_rows(rng):
    bias = rng.normal(0, 0.02, 12)
    r, a, b = _rows(rng, bias)
    cfg = RangeBiasConfig(sigma_m=0.05)
    found = estimate(r, a, b, np.full(len(r), 0.05), 12, cfg)
    assert np.sqrt(np.mean((found - bias) ** 2)) < 0.004
    # the blocked rows' excess, weighed in as the rest, comes out as bias
    plain = estimate(r, a, b, np.full(len(r), 0.05), 12, dataclasses.replace(cfg, scale_m=10.0))
    assert np.sqrt(np.mean((plain - bias) ** 2)) > 2 * np.sqrt(np.mean((found - bias) ** 2))
    # the prior holds an estimate with few rows near zero
    few = estimate(r[:40], a[:40], b[:40], np.full(40, 0.05), 12, RangeBiasConfig(sigma_m=0.001))
    assert np.abs(few).max() < 0.002


def test_radios_number_people_then_anchors():
    pa, ja = np.array([0, 1]), np.array([5, 2])
    pb, jb = np.array([1, ANCHOR]), np.array([0, 1])
    a, b = radios(pa, ja, pb, jb, people=2)
    assert a.tolist() == [5, 8] and b.tolist() == [6, 13]


def test_batch_solve_takes_radio_biases_off_the_ranges(gipdb_session, body):
    from gipgraph.graph.solve import local_solve, solve_graph, start_positions

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    clean, ranges = resolve_ranges(session, session.ids), resolve_ranges(session, session.ids)
    bias = np.random.default_rng(3).normal(0, 0.03, 12)
    a, b = radios(ranges.pa, ranges.ja, ranges.pb, ranges.jb, people=2)
    ranges.d = ranges.d + bias[a] + bias[b]
    anchors = np.zeros((0, 3))
    truth = [p.truth.trans for p in session.people]

    def rel_error(sol):
        return np.sqrt(np.mean(np.sum(((sol.trans[1] - sol.trans[0]) - (truth[1] - truth[0])) ** 2, axis=1)))

    cfg = load_solver_config()
    off = load_solver_config(None, ["range_bias.sigma_m=0"])
    with_bias, without = solve_graph(priors, ranges, anchors, cfg, False), solve_graph(priors, ranges, anchors, off, False)
    assert "range_bias_rms_cm" in with_bias.stats and "range_bias_rms_cm" not in without.stats
    # the biases cost 0.9 cm here (6.0 -> 6.9 cm when this was written); the estimate wins back
    # at least a third of that
    unbiased = rel_error(solve_graph(priors, clean, anchors, off, False))
    assert rel_error(with_bias) < rel_error(without) - (rel_error(without) - unbiased) / 3
    local = local_solve(priors, ranges, start_positions(priors, ranges, anchors, cfg)[0], anchors, cfg)
    assert local.bias.shape == (12,) and np.corrcoef(local.bias, bias)[0, 1] > 0.9
