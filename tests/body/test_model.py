import numpy as np
import pytest

from gipgraph.body import load_body_model
from gipgraph.body.standin import REST_JOINTS, build_standin
from gipgraph.constants import SENSOR_ORIENTATION_JOINTS, SMPL_SENSOR_VERTICES


def test_standin_rest_joints_are_the_mean_shape_joints(body):
    np.testing.assert_allclose(body.rest_joints(), REST_JOINTS, atol=1e-9)


def test_point_model_matches_full_mesh(body, rng):
    pose = rng.normal(0, 0.3, size=(20, 24, 3))
    trans = rng.normal(size=(20, 3))
    betas = rng.normal(size=10)
    full = body.forward_np(pose, trans, betas, mesh=True)
    fast = body.forward_np(pose, trans, betas, mesh=False)
    np.testing.assert_allclose(fast.joints, full.joints, atol=1e-9)
    np.testing.assert_allclose(fast.sensors, full.sensors, atol=1e-9)
    np.testing.assert_allclose(full.sensors, full.vertices[:, body.sensor_vertices], atol=0)


def test_joint_kinematics_alone_match_smplx(body, rng):
    pose = rng.normal(0, 0.4, (7, 24, 3))
    trans = rng.normal(0, 1.0, (7, 3))
    np.testing.assert_allclose(body.joints_np(pose, trans), body.forward_np(pose, trans, mesh=False).joints, atol=1e-6)


def test_sensor_orientations_are_their_joints_global_rotations(body, rng):
    st = body.forward_np(rng.normal(0, 0.3, size=(5, 24, 3)))
    np.testing.assert_allclose(st.sensor_rots, st.global_rots[:, list(SENSOR_ORIENTATION_JOINTS)])
    # The global rotation moves the bone vector from the rest pose to the posed skeleton.
    rest = body.rest_joints()
    bone_rest = rest[18] - rest[16]
    bone = st.joints[:, 18] - st.joints[:, 16]
    np.testing.assert_allclose(bone, np.einsum("nij,j->ni", st.global_rots[:, 16], bone_rest), atol=1e-9)


def test_shape_directions_change_height(body):
    tall, short = body.rest_joints(np.r_[2.0, np.zeros(9)]), body.rest_joints(np.r_[-2.0, np.zeros(9)])
    assert (tall[15, 1] - tall[10, 1]) > (short[15, 1] - short[10, 1]) + 0.1


def test_sensors_sit_on_their_body_parts(body):
    st = body.forward_np(np.zeros((1, 24, 3)), mesh=False)
    s, j = st.sensors[0], st.joints[0]
    assert s[0, 0] > 0.5 and s[1, 0] < -0.5  # wrists out along the arms (T pose)
    assert abs(s[2, 1] - j[4, 1]) < 0.06 and s[2, 2] > j[4, 2]  # in front of the knee
    assert s[4, 1] > j[15, 1]  # head sensor above the head joint
    assert s[5, 2] < j[0, 2] - 0.05  # pelvis sensor on the back


def _as_smpl_topology(m):
    """The stand-in spread over 6890 vertices, its sensor vertices at SMPL's sensor ids."""
    n = 6890
    free = [i for i in range(n) if i not in SMPL_SENSOR_VERTICES]
    where = np.empty(len(m.v_template), dtype=int)
    others = [v for v in range(len(m.v_template)) if v not in m.sensor_vertices]
    where[others] = free[: len(others)]
    where[m.sensor_vertices] = SMPL_SENSOR_VERTICES
    def spread(x, axis=0):
        out = np.zeros((n,) + x.shape[1:]) if axis == 0 else np.zeros(x.shape[:1] + (n,))
        if axis == 0:
            out[:] = x[0]
            out[where] = x
        else:
            out[:, where] = x
        return out
    return dict(v_template=spread(m.v_template), shapedirs=spread(m.shapedirs), posedirs=spread(m.posedirs),
                J_regressor=spread(m.J_regressor, axis=1), weights=spread(m.weights),
                kintree_table=m.kintree_table, f=where[m.f])


def test_user_model_file_goes_through_smplx_loader(tmp_path, body, rng):
    path = tmp_path / "model.npz"
    np.savez(path, **_as_smpl_topology(build_standin()))
    user = load_body_model(path)
    assert not user.is_standin
    pose = rng.normal(0, 0.3, size=(4, 24, 3))
    np.testing.assert_allclose(user.forward_np(pose).sensors, body.forward_np(pose).sensors, atol=1e-9)


def test_model_file_too_small_for_the_sensor_ids(tmp_path):
    m = build_standin()
    path = tmp_path / "small.npz"
    np.savez(path, v_template=m.v_template, shapedirs=m.shapedirs, posedirs=m.posedirs, J_regressor=m.J_regressor,
             weights=m.weights, kintree_table=m.kintree_table, f=m.f)
    with pytest.raises(ValueError, match="small.npz: 1270 vertices"):
        load_body_model(path)


def test_missing_model_file_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.pkl"):
        load_body_model(tmp_path / "nope.pkl")
