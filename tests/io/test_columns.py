"""The /uwb/sensors table may list its columns in any order and interleave anchors: every
consumer (same-person rows for the network, the graph's resolved ranges) must give the same
answer as for the table in the simulator's order."""

import copy

import numpy as np
import pytest

from gipgraph.constants import ANCHOR, SENSOR_NAMES
from gipgraph.graph.ranges import resolve_ranges


def _with_anchors(session, body):
    """The session plus two fixed anchors, each ranged to every sensor at 10 Hz from the truth."""
    s = copy.deepcopy(session)
    s.anchors = {"door": np.array([4.0, -3.0, 2.0]), "desk": np.array([-2.0, 5.0, 0.8])}
    s.uwb.sensors = s.uwb.sensors + ["anchor/door", "anchor/desk"]
    t, a, b, d = [s.uwb.t], [s.uwb.a], [s.uwb.b], [s.uwb.d]
    for k, p in enumerate(s.people):
        pts = body.forward_np(p.truth.pose, p.truth.trans, p.truth.betas, mesh=False).sensors
        for i in range(0, len(p.t), 6):
            for n, pos in enumerate(s.anchors.values()):
                t.append(np.full(6, p.t[i]))
                a.append(np.full(6, len(s.uwb.sensors) - 2 + n))
                b.append(6 * k + np.arange(6))
                d.append(np.linalg.norm(pts[i] - pos, axis=1))
    order = np.argsort(np.concatenate(t), kind="stable")
    s.uwb.t, s.uwb.a, s.uwb.b, s.uwb.d = (np.concatenate(x)[order] for x in (t, a, b, d))
    s.uwb.a, s.uwb.b = s.uwb.a.astype(np.int32), s.uwb.b.astype(np.int32)
    s.uwb.d = s.uwb.d.astype(np.float32)
    return s


def _permuted(session, seed: int):
    """The same measurements with /uwb/sensors in a random order (anchors among the sensors)."""
    s = copy.deepcopy(session)
    perm = np.random.default_rng(seed).permutation(len(s.uwb.sensors))  # new column c holds old perm[c]
    new_of_old = np.argsort(perm)
    s.uwb.sensors = [session.uwb.sensors[i] for i in perm]
    s.uwb.a, s.uwb.b = new_of_old[s.uwb.a].astype(np.int32), new_of_old[s.uwb.b].astype(np.int32)
    return s


def _rows(r):
    """Resolved ranges as a sorted (K, 6) array, independent of the table's column order."""
    x = np.stack([r.t, r.pa, r.ja, r.pb, r.jb, r.d], axis=1)
    return x[np.lexsort(x.T[::-1])]


@pytest.fixture(scope="module")
def sessions(gipdb_session, body):
    base = _with_anchors(gipdb_session[0], body)
    shuffled = _permuted(base, 3)
    assert shuffled.uwb.sensors[:6] != base.uwb.sensors[:6]
    return base, shuffled


def test_columns_are_resolved_by_name(sessions):
    _, s = sessions
    col = s.columns()
    for c, name in enumerate(s.uwb.sensors):
        who, _, what = name.partition("/")
        if who == "anchor":
            assert col.owner[c] == ANCHOR and list(s.anchors)[col.index[c]] == what
        else:
            assert s.ids[col.owner[c]] == who and SENSOR_NAMES[col.index[c]] == what


def test_a_permuted_table_gives_the_same_ranges(sessions):
    base, shuffled = sessions
    assert len(base.own_ranges()) == len(shuffled.own_ranges()) == len(base.people)
    for a, b in zip(base.own_ranges(), shuffled.own_ranges()):
        key = lambda r: np.lexsort((r[3], r[2], r[1], r[0]))  # noqa: E731
        for x, y in zip((v[key(a)] for v in a), (v[key(b)] for v in b)):
            np.testing.assert_array_equal(x, y)
    ra, rb = resolve_ranges(base, base.ids), resolve_ranges(shuffled, shuffled.ids)
    assert ra.to_anchor.sum() > 0 and (ra.pb[ra.to_anchor] == ANCHOR).all()
    np.testing.assert_array_equal(_rows(ra), _rows(rb))


def test_a_permuted_table_gives_the_same_network_prior_and_solution(sessions, body):
    from gipgraph.graph.config import load_solver_config
    from gipgraph.pipeline import Method, make_priors, solve

    out = []
    for s in sessions:
        priors = make_priors(s, "network", 0, body)
        out.append((priors, solve(s, priors, Method.GRAPH, load_solver_config(), covariance=False)))
    (pa, ga), (pb, gb) = out
    for x, y in zip(pa, pb):
        np.testing.assert_allclose(x.sensor_offsets, y.sensor_offsets, atol=1e-6)
        np.testing.assert_allclose(x.trans, y.trans, atol=1e-6)
    for x, y in zip(ga.trans, gb.trans):
        np.testing.assert_allclose(x, y, atol=1e-4)
