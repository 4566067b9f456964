import logging
import subprocess
import sys

import numpy as np
import pytest

from gipgraph.io.export import export_result, smplh_poses
from gipgraph.io.result import PersonResult, Result


def _result(rng, n=90):
    t = np.arange(n) / 60.0
    people = []
    for pid in ("alice", "bob"):
        pose = rng.normal(0, 0.3, (n, 24, 3))
        trans = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
        sensors = rng.normal(size=(n, 6, 3))
        people.append(PersonResult(pid, t, pose, trans, sensors, trans - trans[0], sensors))
    return Result(people, "graph", "oracle")


def test_amass_export_loads_back_as_a_motion(tmp_path, rng):
    from gipgraph.motion import load_amass

    result = _result(rng)
    paths = export_result(result, "amass", tmp_path)
    assert [p.name for p in paths] == ["alice.npz", "bob.npz"]
    data = np.load(paths[0], allow_pickle=False)
    assert data["poses"].shape == (90, 156) and data["betas"].shape == (16,) and str(data["gender"]) == "neutral"
    assert float(data["mocap_framerate"]) == pytest.approx(60.0)
    np.testing.assert_allclose(data["poses"][:, 66:69], result.people[0].pose[:, 22])  # SMPL's hands
    np.testing.assert_allclose(data["poses"][:, 111:114], result.people[0].pose[:, 23])
    motion = load_amass(paths[1])
    np.testing.assert_allclose(motion.pose[:, :22], result.people[1].pose[:, :22], atol=1e-9)
    np.testing.assert_allclose(motion.trans, result.people[1].trans, atol=1e-12)


def test_a_gap_is_filled_in_the_files_that_have_only_a_frame_rate(tmp_path, rng, caplog, body):
    """alice has no frames for 1 s (frames 30-89 of 150 missing): her AMASS and BVH files hold
    150 evenly spaced frames, her own where they were and the gap slerped between its ends;
    TUM keeps her 90 stamps. bob, without a gap, is written as he is."""
    import bvhio
    from scipy.spatial.transform import Rotation

    result = _result(rng, n=150)
    gapped = result.people[0]
    keep = np.r_[0:30, 90:150]
    gapped.t, gapped.pose, gapped.trans = gapped.t[keep], gapped.pose[keep], gapped.trans[keep]
    with caplog.at_level(logging.WARNING, logger="gipgraph.io.export"):  # a CLI test before may have set ERROR
        (alice, bob) = export_result(result, "amass", tmp_path)
    assert "alice: 1.00 s without frames in 1 gap(s), filled by interpolation in the AMASS file" in caplog.text
    data = np.load(alice)
    assert data["poses"].shape == (150, 156) and float(data["mocap_framerate"]) == pytest.approx(60.0)
    assert np.array_equal(np.flatnonzero(data["filled"]), np.arange(30, 90)) and not np.load(bob)["filled"].any()
    np.testing.assert_allclose(data["poses"][keep, :66], gapped.pose[:, :22].reshape(-1, 66))
    w = 31 / 61  # frame 60 lies 31 of the 61 steps from the gap's first end (frame 29) to its last (90)
    np.testing.assert_allclose(data["trans"][60], gapped.trans[29] + w * (gapped.trans[30] - gapped.trans[29]))
    ends = Rotation.from_rotvec(gapped.pose[[29, 30], 0])
    between = Rotation.from_rotvec(data["poses"][60, :3])
    assert (ends[0].inv() * between).magnitude() == pytest.approx(w * (ends[0].inv() * ends[1]).magnitude())
    assert len(np.loadtxt(export_result(result, "tum", tmp_path)[0])) == 90
    assert len(bvhio.readAsHierarchy(str(export_result(result, "bvh", tmp_path, body=body)[0])).layout()[0][0].Keyframes) == 150


def test_tum_export_is_time_position_quaternion(tmp_path, rng):
    from scipy.spatial.transform import Rotation

    result = _result(rng)
    rows = np.loadtxt(export_result(result, "tum", tmp_path)[0])
    person = result.people[0]
    assert rows.shape == (90, 8)
    np.testing.assert_allclose(rows[:, 0], person.t, atol=1e-6)
    np.testing.assert_allclose(rows[:, 1:4], person.trans, atol=1e-6)
    q = Rotation.from_quat(rows[:, 4:]).as_rotvec()  # x, y, z, w
    np.testing.assert_allclose(Rotation.from_rotvec(q).as_matrix(), Rotation.from_rotvec(person.pose[:, 0]).as_matrix(),
                               atol=1e-5)


def test_tum_export_is_what_evo_reads(tmp_path, rng):
    """evo, the trajectory tool the TUM files are for, reads back the result's positions and orientations."""
    file_interface = pytest.importorskip("evo.tools.file_interface")
    from scipy.spatial.transform import Rotation

    result = _result(rng)
    for person, path in zip(result.people, export_result(result, "tum", tmp_path)):
        traj = file_interface.read_tum_trajectory_file(str(path))
        np.testing.assert_allclose(traj.timestamps, person.t, atol=1e-6)
        np.testing.assert_allclose(traj.positions_xyz, person.trans, atol=1e-6)
        theirs = Rotation.from_quat(traj.orientations_quat_wxyz, scalar_first=True).as_matrix()
        np.testing.assert_allclose(theirs, Rotation.from_rotvec(person.pose[:, 0]).as_matrix(), atol=1e-5)


def test_bvh_export_reads_back_to_the_body_models_joints(tmp_path, rng, body):
    """bvhio's own reader puts every joint where our forward kinematics does (y-up, cm)."""
    import bvhio

    from gipgraph.constants import SMPL_JOINT_NAMES
    from gipgraph.rotations import Y_UP_TO_Z_UP

    result = _result(rng, n=30)
    path = export_result(result, "bvh", tmp_path, body=body)[1]
    assert path.name == "bob.bvh"
    person = result.people[1]
    joints = body.joints_np(person.pose, person.trans) @ Y_UP_TO_Z_UP * 100.0  # (T, 24, 3) y-up, cm
    skeleton = bvhio.readAsHierarchy(str(path))
    layout = [j for j, _, _ in skeleton.layout()]
    assert sorted(j.Name for j in layout) == sorted(SMPL_JOINT_NAMES)
    for frame in (0, 13, 29):
        skeleton.loadPose(frame)
        got = np.array([np.array(j.PositionWorld) for j in layout])
        want = joints[frame, [SMPL_JOINT_NAMES.index(j.Name) for j in layout]]
        np.testing.assert_allclose(got, want, atol=1e-3)  # 10 um: the file's six decimals


def test_export_refuses_an_id_that_is_a_path(tmp_path, rng):
    result = _result(rng)
    result.people[0].id = "../escape"
    with pytest.raises(ValueError, match="cannot name a file"):
        export_result(result, "tum", tmp_path / "out")
    assert smplh_poses(np.zeros((2, 24, 3))).shape == (2, 156)


def test_export_command(tmp_path, rng):
    from gipgraph.io.result import write_result

    write_result(_result(rng), tmp_path / "r.h5")
    run = lambda *a: subprocess.run([sys.executable, "-m", "gipgraph", "export", *a], capture_output=True, text=True)  # noqa: E731
    ok = run(str(tmp_path / "r.h5"), "--format", "tum", "-o", str(tmp_path / "tum"))
    assert ok.returncode == 0, ok.stderr
    assert sorted(p.name for p in (tmp_path / "tum").iterdir()) == ["alice.txt", "bob.txt"]
    bad = run(str(tmp_path / "missing.h5"), "--format", "amass", "-o", str(tmp_path / "x"))
    assert bad.returncode == 2 and "missing.h5" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
