import copy

import numpy as np
import pytest

from gipgraph.dead_sensors import PELVIS, DeadWatch, dead_spans, without_dead
from gipgraph.errors import SessionError
from gipgraph.rotations import quat_to_matrix
from gipgraph.synth.faults import apply_faults, parse_fault


def _dead(session, spec: str):
    return apply_faults(copy.deepcopy(session), [parse_fault(spec)])


def test_a_dead_sensor_is_found_where_it_repeats_itself_and_its_radio_is_silent(gipdb_session):
    session, _ = gipdb_session
    assert dead_spans(session, 0.5) == []  # live sensors under noise never repeat themselves
    dead = _dead(session, "dead:p2:rknee:4:7")
    t = dead.people[1].t
    (span,) = dead_spans(dead, 0.5)
    assert (span.person, span.sensor) == ("p2", 3)
    # from the first frame that repeats the one before 4 s to the last frame before 7 s
    assert t[span.first - 1] == t[t >= 4.0][0] and t[span.last] == t[t <= 7.0][-1]
    assert dead_spans(dead, 3.5) == [] and dead_spans(dead, 0.0) == []  # too short; not looked for
    # the IMU alone still (its radio ranging on), or the radio alone silent: not dead
    still = copy.deepcopy(session)
    rows = (still.people[1].t >= 4.0) & (still.people[1].t <= 7.0)
    still.people[1].ori[rows, 3] = still.people[1].ori[rows, 3][0]
    still.people[1].acc[rows, 3] = 0.0
    assert dead_spans(still, 0.5) == []
    silent = copy.deepcopy(dead)
    silent.people[1].ori[:], silent.people[1].acc[:] = session.people[1].ori, session.people[1].acc
    assert dead_spans(silent, 0.5) == []


def test_a_dead_sensor_is_held_on_the_pelvis_and_a_dead_pelvis_takes_its_frames(gipdb_session):
    session, _ = gipdb_session
    wrist = _dead(session, "dead:p1:lwrist:2:5")
    (span,) = dead_spans(wrist, 0.5)
    fixed = without_dead(wrist, [span])
    p, q = wrist.people[0], fixed.people[0]
    assert fixed.people[1] is wrist.people[1] and np.array_equal(q.t, p.t)  # the other person untouched
    rows = slice(span.first, span.last + 1)
    pelvis, sensor = (quat_to_matrix(q.ori[:, j].astype(np.float64)) for j in (PELVIS, 0))
    grip = pelvis[span.first - 1].T @ sensor[span.first - 1]
    assert np.allclose(sensor[rows], pelvis[rows] @ grip, atol=1e-5)  # turns with the pelvis
    assert not np.allclose(sensor[span.last], sensor[span.first])  # no longer frozen in the world
    assert np.array_equal(q.acc[rows, 0], p.acc[rows, PELVIS]) and np.array_equal(q.ori[:, 1:], p.ori[:, 1:])
    outside = np.ones(len(p.t), dtype=bool)
    outside[rows] = False
    assert np.array_equal(q.ori[outside], p.ori[outside])
    hip = _dead(session, "dead:p1:pelvis:2:5")
    (span,) = dead_spans(hip, 0.5)
    q = without_dead(hip, [span]).people[0]
    assert len(q.t) == len(hip.people[0].t) - (span.last - span.first + 1)
    assert q.t[span.first - 1] < 2.0 + 1e-6 and q.t[span.first] > 5.0 - 1e-6  # a gap: no prior there
    assert without_dead(hip, []) is hip
    gone = _dead(session, "dead:p1:pelvis:0:99")
    with pytest.raises(SessionError, match="/people/p1/ori: its pelvis sensor is dead all through"):
        without_dead(gone, dead_spans(gone, 0.5))


def _watched(session, k: int, min_s: float = 0.5):
    """Person k's frames through a DeadWatch as live: (each frame's dead flags (N, 6), each
    frame as held (ori (N, 6, 4), acc (N, 6, 3)))."""
    person, own = session.people[k], np.stack(session.own_ranges()[k], axis=1)
    watch, flags, ori, acc = DeadWatch(min_s), [], [], []
    for i, t in enumerate(person.t):
        rows = own[(own[:, 0] > (person.t[i - 1] if i else -np.inf)) & (own[:, 0] <= t)]
        flags.append(watch.push(t, person.ori[i].astype(np.float64), person.acc[i].astype(np.float64), rows).copy())
        o, a = watch.hold(person.ori[i].astype(np.float64), person.acc[i].astype(np.float64))
        ori.append(o)
        acc.append(a)
    return np.array(flags), np.array(ori), np.array(acc)


def test_the_live_watch_finds_a_dead_sensor_once_it_has_been_dead_min_s_and_holds_it_as_offline(gipdb_session):
    session, _ = gipdb_session
    assert not _watched(session, 1)[0].any()
    dead = _dead(session, "dead:p2:rknee:4:7")
    (span,) = dead_spans(dead, 0.5)
    t = dead.people[1].t
    flags, ori, acc = _watched(dead, 1)
    assert not np.delete(flags, 3, axis=1).any()
    on = np.flatnonzero(flags[:, 3])
    # from the frame that completes 0.5 s of the run (from the reading it repeats) to its last frame
    assert on[0] == np.flatnonzero(t >= t[span.first - 1] + 0.5)[0] and on[-1] == span.last
    assert np.array_equal(on, np.arange(on[0], on[-1] + 1))
    fixed = without_dead(dead, [span]).people[1]  # held there as offline
    np.testing.assert_allclose(np.abs(np.sum(ori[on, 3] * fixed.ori[on, 3], axis=-1)), 1.0, atol=1e-6)
    assert np.array_equal(acc[on], fixed.acc[on])
    # the IMU still but the radio ranging: never dead
    still = copy.deepcopy(session)
    rows = (t >= 4.0) & (t <= 7.0)
    still.people[1].ori[rows, 3] = still.people[1].ori[rows, 3][0]
    still.people[1].acc[rows, 3] = 0.0
    assert not _watched(still, 1)[0].any() and not _watched(dead, 1, 0.0)[0].any()


@pytest.mark.parametrize("sensor", ["pelvis", "lwrist"])
def test_the_solver_deals_with_a_dead_sensor(gipdb_session, body, sensor):
    """A dead pelvis drives the IMU root motion with zero acceleration for its span (the oracle
    prior's only IMU input): as a gap the ranges place the person, instead."""
    from gipgraph.evaluation import evaluate_result
    from gipgraph.graph.config import load_solver_config
    from gipgraph.pipeline import solve_session

    session = _dead(gipdb_session[0], f"dead:p1:{sensor}:3:8")
    errors = {}
    for key, sets in (("found", []), ("ignored", ["dead_s=0"])):
        result = solve_session(session, prior="oracle", config=load_solver_config(None, sets), covariance=False,
                               body=body)
        assert result.timings["dead_sensor_spans"] == (1.0 if key == "found" else 0.0)
        errors[key] = evaluate_result(result, session, body, with_pose=False)["mean"]["rel_rmse_cm"]
    if sensor == "pelvis":
        assert errors["found"] < 0.5 * errors["ignored"], errors
    else:  # the oracle prior reads no wrist IMU: the same solve
        assert errors["found"] == pytest.approx(errors["ignored"], abs=1e-6)



def test_a_dead_head_is_left_as_it_reads(gipdb_session):
    head = _dead(gipdb_session[0], "dead:p1:head:2:5")
    spans = dead_spans(head, 0.5)
    assert [s.sensor for s in spans] == [4]
    fixed = without_dead(head, spans).people[0]
    assert np.array_equal(fixed.ori, head.people[0].ori) and np.array_equal(fixed.acc, head.people[0].acc)


def test_the_live_pipeline_finds_a_dead_pelvis_and_writes_the_frames_it_has(gipdb_session, body):
    """Live, the person goes dark where their pelvis is found dead (0.5 s in); the result holds
    their frames outside the span, as the batch's does (the 0.5 s before it was found left out
    too), each with its pose and trans, and the others' frames all."""
    from gipgraph.evaluation import evaluate_result
    from gipgraph.pipeline import solve_session

    session = _dead(gipdb_session[0], "dead:p1:pelvis:3:8")
    result = solve_session(session, method="isam2", live=True, covariance=False, body=body)
    assert result.timings["dead_sensor_spans"] == 1.0
    p1, p2 = result.people
    assert len(p1.t) == len(p1.pose) == len(p1.trans) and not ((p1.t > 3.0 + 1e-6) & (p1.t < 8.0)).any()
    assert (p1.t <= 3.0 + 1e-6).sum() == (session.people[0].t <= 3.0 + 1e-6).sum()
    assert (p1.t > 8.0).sum() == (session.people[0].t > 8.0).sum()  # back at once
    assert np.array_equal(p2.t, session.people[1].t) and len(p2.pose) == len(p2.t)
    assert evaluate_result(result, session, body)["mean"]["rel_rmse_cm"] < 50.0
