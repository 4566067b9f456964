import pickle
import subprocess
import sys

import numpy as np
import pytest

from gipgraph.io.dip import DIP_SENSORS, import_dip
from gipgraph.io.errors import FileFormatError
from gipgraph.io.session import read_session
from gipgraph.rotations import Y_UP_TO_Z_UP, aa_to_matrix, matrix_to_aa, quat_to_matrix

Y = Y_UP_TO_Z_UP


def _to_dip(person, rng) -> dict:
    """One of our simulated people as a DIP-IMU pickle holds it: y-up, 17 sensors, no translation."""
    n = len(person.t)
    ori = np.tile(np.eye(3), (n, 17, 1, 1)) @ aa_to_matrix(rng.normal(size=(1, 17, 3)))  # the 11 unused
    acc = rng.normal(size=(n, 17, 3))
    ori[:, DIP_SENSORS] = Y.T @ quat_to_matrix(person.ori.astype(np.float64))
    acc[:, DIP_SENSORS] = person.acc.astype(np.float64) @ Y
    pose = person.truth.pose.astype(np.float64).copy()
    pose[:, 0] = matrix_to_aa(Y.T @ aa_to_matrix(pose[:, 0]))
    return {"imu_ori": ori, "imu_acc": acc, "gt": pose.reshape(n, 72), "sop": np.zeros((n, 24))}


def _write(path, data) -> str:
    with open(path, "wb") as f:
        pickle.dump(data, f, protocol=2)
    return str(path)


def test_dip_import_keeps_the_real_imu_and_synthesises_the_ranges(tmp_path, gipdb_session, body, rng):
    session, _ = gipdb_session
    a, b = (_to_dip(p, rng) for p in session.people)
    a["imu_acc"][100:104, DIP_SENSORS[5]] = np.nan  # a dropped pelvis sample, as DIP has them
    a["imu_ori"][:3, DIP_SENSORS[0]] = np.nan  # and a leading one
    files = [_write(tmp_path / "a.pkl", a), _write(tmp_path / "b.pkl", b)]
    out = import_dip(files, tmp_path / "out", "gipdb", seed=3, people=2, places=[(0, 0, 0), (3, 1, 90)], body=body)
    assert [p.name for p in out] == ["a+b.h5"]
    got = read_session(out[0])
    assert [p.id for p in got.people] == ["p1", "p2"]
    src = session.people[0]
    np.testing.assert_allclose(quat_to_matrix(got.people[0].ori[3:]), quat_to_matrix(src.ori[3:]), atol=1e-6)
    np.testing.assert_allclose(quat_to_matrix(got.people[0].ori[:3, 0]),
                               np.repeat(quat_to_matrix(src.ori[3:4, 0]), 3, axis=0), atol=1e-6)  # filled
    np.testing.assert_allclose(got.people[0].acc[100:104, 5], np.repeat(src.acc[99:100, 5], 4, axis=0), atol=1e-5)
    np.testing.assert_allclose(got.people[0].acc[:100], src.acc[:100], atol=1e-5)
    np.testing.assert_allclose(got.people[0].truth.pose[:, 1:], src.truth.pose[:, 1:], atol=1e-6)
    turned = quat_to_matrix(got.people[1].ori[:, 5]) @ np.linalg.inv(quat_to_matrix(session.people[1].ori[:, 5]))
    np.testing.assert_allclose(turned, np.tile(aa_to_matrix(np.array([0, 0, np.pi / 2])), (len(turned), 1, 1)), atol=1e-5)
    for p, (x, y) in zip(got.people, [(0, 0), (3, 1)]):  # standing where placed, on the floor
        joints = body.joints_np(p.truth.pose, p.truth.trans)
        np.testing.assert_allclose(joints[0, 0, :2], (x, y), atol=1e-6)
        assert joints[0, :, 2].min() == pytest.approx(0.0, abs=1e-6)
        np.testing.assert_allclose(p.truth.trans, np.repeat(p.truth.trans[:1], len(p.t), axis=0))  # DIP: no root path
    cols = got.columns(["p1", "p2"])
    between = cols.owner[got.uwb.a] != cols.owner[got.uwb.b]
    assert between.sum() > 1000 and (~between).sum() > 1000
    sensors = [body.forward_np(p.truth.pose, p.truth.trans, mesh=False).sensors for p in got.people]
    pts = np.concatenate(sensors, axis=1)
    frame = np.round(got.uwb.t * 60).astype(int)
    truth = np.linalg.norm(pts[frame, got.uwb.a] - pts[frame, got.uwb.b], axis=1)
    assert np.median(np.abs(got.uwb.d - truth)) < 0.1  # ranges of that truth, gipdb noise


def test_dip_import_refuses_bad_files_in_one_line(tmp_path, rng, gipdb_session):
    person = gipdb_session[0].people[0]
    good = _to_dip(person, rng)
    missing = dict(good)
    del missing["gt"]
    with pytest.raises(FileFormatError, match=r"m\.pkl: gt: missing"):
        import_dip([_write(tmp_path / "m.pkl", missing)], tmp_path / "out")
    short = dict(good, imu_acc=good["imu_acc"][:, :6])
    with pytest.raises(FileFormatError, match=r"imu_acc: shape"):
        import_dip([_write(tmp_path / "short.pkl", short)], tmp_path / "out")
    dead = {k: v.copy() for k, v in good.items()}
    dead["imu_acc"][:, DIP_SENSORS[2]] = np.nan
    with pytest.raises(FileFormatError, match="imu_acc: sensor 2 holds no valid frame"):
        import_dip([_write(tmp_path / "dead.pkl", dead)], tmp_path / "out")

    class Evil:
        def __reduce__(self):
            return (print, ("this must never run",))

    with pytest.raises(FileFormatError, match="cannot read as a DIP-IMU pickle"):
        import_dip([_write(tmp_path / "evil.pkl", {"gt": Evil()})], tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileFormatError, match="empty: /: holds no .pkl recording"):
        import_dip([tmp_path / "empty"], tmp_path / "out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_import_dip_command(tmp_path, rng, gipdb_session):
    """DIP-IMU's own layout (one folder per subject); one session per sequence, or per run of --people."""
    people = gipdb_session[0].people
    for subject, seq in (("s_01", "01"), ("s_01", "02"), ("s_02", "01")):
        (tmp_path / "DIP_IMU" / subject).mkdir(parents=True, exist_ok=True)
        _write(tmp_path / "DIP_IMU" / subject / f"{seq}.pkl", _to_dip(people[int(seq) - 1], rng))
    run = lambda *a: subprocess.run([sys.executable, "-m", "gipgraph", "import", "dip", *a],  # noqa: E731
                                    capture_output=True, text=True)
    ok = run(str(tmp_path / "DIP_IMU"), "-o", str(tmp_path / "one"), "--noise", "clean")
    assert ok.returncode == 0, ok.stderr
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == ["s_01_01.h5", "s_01_02.h5", "s_02_01.h5"]
    pairs = run(str(tmp_path / "DIP_IMU"), "-o", str(tmp_path / "two"), "--people", "2",
                "--place", "0,0,0", "--place", "2,2,45")
    assert pairs.returncode == 0, pairs.stderr
    assert "1 recording(s) left over" in pairs.stdout
    written = tmp_path / "two" / "s_01_01+s_01_02.h5"
    assert [p.id for p in read_session(written).people] == ["p1", "p2"]
    solve = subprocess.run([sys.executable, "-m", "gipgraph", "solve", str(written), "--prior", "oracle",
                            "-o", str(tmp_path / "r.h5")], capture_output=True, text=True)
    assert solve.returncode == 0, solve.stderr
    bad = run(str(tmp_path / "DIP_IMU"), "-o", str(tmp_path / "t"), "--place", "0,0,0", "--place", "1,1,1")
    assert bad.returncode == 2 and "given 2 times for 1 people per session" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
