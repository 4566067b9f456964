import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gipgraph.io.errors import FileFormatError
from gipgraph.io.gipdb import import_gipdb
from gipgraph.rotations import Y_UP_TO_Z_UP
from gipgraph.io.session import read_session
from gipgraph.rotations import quat_to_matrix

Y = Y_UP_TO_Z_UP


def _to_gipdb(session, body):
    """One of our sessions as the GIP-DB release stores it: y-up, matrices, 12x12 distances."""
    j0 = body.rest_joints()[0]
    people = []
    for p in session.people:
        root = Rotation.from_rotvec(p.truth.pose[:, 0].astype(np.float64)).as_matrix()
        pose = p.truth.pose.astype(np.float64).copy()
        pose[:, 0] = Rotation.from_matrix(Y.T @ root).as_rotvec()
        tran = (j0 + p.truth.trans.astype(np.float64)) @ Y - j0  # the root joint turned to y-up, minus J0
        in_y = body.forward_np(pose, tran, None, mesh=False).joints  # the body as a y-up world holds it
        in_z = body.forward_np(p.truth.pose, p.truth.trans, None, mesh=False).joints
        np.testing.assert_allclose(in_y, in_z @ Y, atol=1e-5)  # the same body, turned
        ori = Y.T @ quat_to_matrix(p.ori.astype(np.float64))
        people.append({"acc": torch.tensor(p.acc.astype(np.float64) @ Y), "ori": torch.tensor(ori),
                       "pose": torch.tensor(pose.reshape(len(pose), 72)), "tran": torch.tensor(tran),
                       "vuwb": torch.zeros(len(pose), 6, 6)})
    st = [body.forward_np(p.truth.pose, p.truth.trans, p.truth.betas, mesh=False).sensors for p in session.people]
    pts = np.concatenate(st, axis=1)  # (N, 12, 3)
    d = np.linalg.norm(pts[:, :, None] - pts[:, None], axis=3)
    d[::3] = 0.0  # every third frame without a measurement
    return people, torch.tensor(d)


def test_gipdb_import_turns_the_world_z_up_and_keeps_every_range(tmp_path, gipdb_session, body):
    session, _ = gipdb_session
    people, uwb = _to_gipdb(session, body)
    (tmp_path / "person1").mkdir()
    (tmp_path / "person2").mkdir()
    torch.save([people[0]], tmp_path / "person1" / "test.pt")  # a list of per-sequence dicts
    torch.save({k: [v] for k, v in people[1].items()}, tmp_path / "person2" / "test.pt")  # a dict of lists
    torch.save([uwb], tmp_path / "vuwb_2human12.pt")
    paths = import_gipdb(tmp_path, tmp_path / "out", "test", body)
    assert [p.name for p in paths] == ["test_000.h5"]
    got = read_session(paths[0])
    assert [p.id for p in got.people] == ["person1", "person2"]
    for mine, theirs in zip(got.people, session.people):
        np.testing.assert_allclose(quat_to_matrix(mine.ori.astype(np.float64)),
                                   quat_to_matrix(theirs.ori.astype(np.float64)), atol=1e-5)
        np.testing.assert_allclose(mine.acc, theirs.acc, atol=1e-4)
        assert not mine.truth.betas.any()  # GIP-DB stores no shape: the mean shape
        a = body.forward_np(mine.truth.pose, mine.truth.trans, None, mesh=False).joints
        b = body.forward_np(theirs.truth.pose, theirs.truth.trans, None, mesh=False).joints
        np.testing.assert_allclose(a, b, atol=1e-4)  # the same (mean-shape) body in the same place
    n = len(session.people[0].t)
    assert len(got.uwb.t) == int(np.count_nonzero(np.triu(uwb.numpy()[:n], k=1) > 0))
    assert got.uwb.sensors[:2] == ["person1/lwrist", "person1/rwrist"] and got.uwb.sensors[11] == "person2/pelvis"
    from gipgraph.evaluation import evaluate_result
    from gipgraph.pipeline import solve_session

    solved = solve_session(paths[0], prior="oracle", body=body)  # and the imported session solves
    assert evaluate_result(solved, paths[0], body)["mean"]["rel_rmse_cm"] < 15.0


def test_gipdb_import_names_the_file_and_key(tmp_path, body):
    with pytest.raises(FileFormatError, match="person1/test.pt"):
        import_gipdb(tmp_path, tmp_path / "out", "test", body)
    for d in ("person1", "person2"):
        (tmp_path / d).mkdir()
    torch.save([{"acc": torch.zeros(10, 6, 3)}], tmp_path / "person1" / "test.pt")
    torch.save([{"acc": torch.zeros(10, 6, 3)}], tmp_path / "person2" / "test.pt")
    torch.save([torch.zeros(10, 12, 12)], tmp_path / "vuwb_2human12.pt")
    with pytest.raises(FileFormatError, match=r"\[0\]\.ori.*missing"):
        import_gipdb(tmp_path, tmp_path / "out", "test", body)
    (tmp_path / "person1" / "test.pt").write_bytes(b"not a torch file")
    with pytest.raises(FileFormatError, match="cannot read"):
        import_gipdb(tmp_path, tmp_path / "out", "test", body)
