import json

import numpy as np
import pytest

from gipgraph.summary import SAME_PAIRS, summarise


@pytest.fixture(scope="module")
def faulty(body):
    """Three people x 8 s: p1's pelvis dead 2-5 s, p2 recorded at 100 Hz, p3 dark 3-5 s."""
    from gipgraph.motion import generate_scene
    from gipgraph.net.infer import _at_rate
    from gipgraph.synth import load_noise, simulate_session
    from gipgraph.synth.faults import apply_faults, parse_fault

    session, _ = simulate_session(generate_scene(3, 8.0, 30001, body=body), load_noise("gipdb"), 30001, body=body)
    apply_faults(session, [parse_fault("dead:p1:pelvis:2:5"), parse_fault("dark:p3:3:5")])
    fast = _at_rate(session.people[1], 100.0)
    session.people[1].t, session.people[1].ori, session.people[1].acc = fast.t, fast.ori, fast.acc
    return session


def test_summary_finds_rates_gaps_and_dead_sensors_as_the_solver_does(faulty):
    s = summarise(faulty, gap_s=0.25, dead_s=0.5)
    p1, p2, p3 = s.people
    assert [(n, round(a), round(b)) for n, a, b in p1.dead] == [("pelvis", 2, 5)] and not p1.gaps
    assert abs(p2.imu_hz - 100.0) < 0.5 and not p2.dead and not p2.gaps
    assert len(p3.gaps) == 1 and abs(p3.gaps[0][0] - 3.0) < 0.05 and abs(p3.gaps[0][1] - 5.0) < 0.05
    assert all(p.truth and not p.missing_pairs and p.own_rows > 0 for p in s.people)
    assert [(p.a, p.b) for p in s.pairs] == [("p1", "p2"), ("p1", "p3"), ("p2", "p3")]
    assert all(p.sensor_pairs == 36 and 0.2 < p.median_m < 20 for p in s.pairs)
    assert sum(p.rows for p in s.pairs) + sum(p.own_rows for p in s.people) == s.range_rows
    assert s.notes == ["p2: IMU at 100.0 Hz, resampled to the network's 60 Hz"]


def test_summary_says_who_nothing_places_and_which_pairs_never_ranged(faulty):
    import copy

    session = copy.deepcopy(faulty)
    u = session.uwb
    owner = np.array([name.split("/")[0] for name in u.sensors])
    sensor = np.array([name.split("/")[1] for name in u.sensors])
    a_p3, b_p3 = owner[u.a] == "p3", owner[u.b] == "p3"
    keep = ~(a_p3 ^ b_p3)  # p3 ranges to nobody else
    keep &= ~((owner[u.a] == "p1") & (owner[u.b] == "p1") & (sensor[u.a] == "lwrist") & (sensor[u.b] == "head"))
    keep &= ~((owner[u.a] == "p1") & (owner[u.b] == "p1") & (sensor[u.a] == "head") & (sensor[u.b] == "lwrist"))
    u.t, u.a, u.b, u.d = u.t[keep], u.a[keep], u.b[keep], u.d[keep]
    s = summarise(session, gap_s=0.25, dead_s=0.5)
    assert s.people[0].missing_pairs == ["lwrist-head"]
    assert f"p1: 1 of {SAME_PAIRS} same-person sensor pairs never ranged (lwrist-head)" in s.notes
    assert "p3: no ranges to another person or an anchor: solve cannot place them" in s.notes
    assert [(p.a, p.b) for p in s.pairs] == [("p1", "p2")]


def test_info_prints_a_row_per_person_and_writes_json(tmp_path, faulty, capsys):
    from gipgraph.cli.main import main
    from gipgraph.io.session import write_session

    path, js = tmp_path / "s.h5", tmp_path / "info.json"
    write_session(faulty, path)
    assert main(["info", str(path), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "pelvis 2.0-5.0 s" in out and "note: p2: IMU at 100.0 Hz" in out
    tables = json.loads(js.read_text())
    assert [r[0] for r in tables[0]["rows"]] == ["p1", "p2", "p3"] and len(tables[1]["rows"]) == 3
    assert main(["info", str(tmp_path / "missing.h5")]) == 2


def test_summary_counts_the_ranges_to_anchors(gipdb_session, body):
    """Two anchors, each ranged to every sensor at 10 Hz: each person's row to the anchors has
    both anchors' 6 x 2 sensor pairs and 120 ranges a second."""
    from tests.io.test_columns import _with_anchors

    s = summarise(_with_anchors(gipdb_session[0], body), gap_s=0.25, dead_s=0.5)
    anchored = [p for p in s.pairs if p.b == "anchors"]
    assert s.anchors == 2 and [p.a for p in anchored] == ["p1", "p2"]
    assert all(p.sensor_pairs == 12 and abs(p.rate_hz - 120) < 2 for p in anchored)
    assert sum(p.rows for p in s.pairs) + sum(p.own_rows for p in s.people) == s.range_rows
