import copy

import h5py
import numpy as np
import pytest

from gipgraph.io.errors import FileFormatError
from gipgraph.io.session import read_session, validate_session, write_session


@pytest.fixture
def session(gipdb_session):
    return copy.deepcopy(gipdb_session[0])


def test_roundtrip(tmp_path, session):
    write_session(session, tmp_path / "s.h5")
    back = read_session(tmp_path / "s.h5")
    assert back.ids == session.ids
    np.testing.assert_allclose(back.uwb.d, session.uwb.d, rtol=1e-6)
    np.testing.assert_allclose(back.people[1].acc, session.people[1].acc, rtol=1e-5, atol=1e-5)


def _break(session, what):
    p, u = session.people[0], session.uwb
    if what == "nan":
        p.acc[3, 1, 0] = np.nan
    elif what == "unsorted":
        p.t[5], p.t[6] = p.t[6], p.t[5]
    elif what == "duplicated":
        p.t[6] = p.t[5]
    elif what == "shape":
        p.ori = p.ori[:, :5]
    elif what == "sensor":
        u.sensors[3] = "p1/elbow"
    elif what == "person":
        u.sensors[3] = "zed/head"
    elif what == "a_eq_b":
        u.b[10] = u.a[10]
    elif what == "negative":
        u.d[7] = -0.5
    elif what == "uwb_unsorted":
        u.t[20], u.t[400] = u.t[400], u.t[20]
    elif what == "index":
        u.a[2] = 99
    return session


@pytest.mark.parametrize("what,field", [
    ("nan", "/people/p1/imu/acc"), ("unsorted", "/people/p1/imu/t"), ("duplicated", "/people/p1/imu/t"),
    ("shape", "/people/p1/imu/ori"), ("sensor", "/uwb/sensors"), ("person", "/uwb/sensors"),
    ("a_eq_b", "/uwb/a"), ("negative", "/uwb/d"), ("uwb_unsorted", "/uwb/t"), ("index", "/uwb/a"),
])
def test_malformed_sessions_name_file_and_field(tmp_path, session, what, field):
    bad = _break(session, what)
    with pytest.raises(FileFormatError) as err:
        validate_session(bad, "x.h5")
    assert str(err.value).startswith(f"x.h5: {field}:")
    assert "\n" not in str(err.value)


def test_write_refuses_a_bad_session_and_keeps_the_old_file(tmp_path, session):
    path = tmp_path / "s.h5"
    write_session(session, path)
    before = path.read_bytes()
    with pytest.raises(FileFormatError):
        write_session(_break(session, "nan"), path)
    assert path.read_bytes() == before
    assert list(tmp_path.iterdir()) == [path]  # no temporary left behind


def test_missing_group_and_unreadable_file(tmp_path, session):
    path = tmp_path / "s.h5"
    write_session(session, path)
    with h5py.File(path, "a") as f:
        del f["people/p2/imu/acc"]
    with pytest.raises(FileFormatError, match="/people/p2/imu/acc: missing"):
        read_session(path)
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(FileFormatError, match="junk.h5: /: cannot open"):
        read_session(junk)


def test_wrong_sensor_order_is_named(tmp_path, session):
    path = tmp_path / "s.h5"
    write_session(session, path)
    with h5py.File(path, "a") as f:
        f["people/p1"].attrs["sensors"] = ["rwrist", "lwrist", "lknee", "rknee", "head", "pelvis"]
    with pytest.raises(FileFormatError, match="/people/p1 attrs sensors"):
        read_session(path)
