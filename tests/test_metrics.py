import numpy as np
import pytest

from gipgraph.metrics import Track, evaluate, pose_errors, trans_window_error


def _walk(n=600, fps=60.0, speed=1.0):
    t = np.arange(n) / fps
    return t, np.stack([speed * t, np.zeros(n), np.full(n, 0.9)], axis=1)


def test_truth_against_itself_is_zero(body, scene):
    m = scene[0]
    tr = Track(m.times, m.pose, m.trans, m.betas)
    out = evaluate({"a": tr, "b": Track(m.times, scene[1].pose, scene[1].trans, scene[1].betas)},
                   {"a": tr, "b": Track(m.times, scene[1].pose, scene[1].trans, scene[1].betas)}, body, 60.0)
    mean = out["mean"]
    for k in ("sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm", "trans_err_3m_cm", "rel_rmse_cm", "rmse_cm"):
        assert mean[k] == pytest.approx(0.0, abs=1e-6), k
    assert mean["dist_err_cm"]["4"] == pytest.approx(0.0, abs=1e-6)
    assert mean["dist_err_cm"]["20"] is None  # 12 s is too short for 20 s


def test_known_rotation_error_gives_that_angle(body):
    pose_t = np.zeros((10, 24, 3))
    pose_p = pose_t.copy()
    pose_p[:, 16] = [0.0, 0.0, np.radians(30)]  # left shoulder 30 degrees off: it and its 4 children
    e = pose_errors(pose_p, pose_t, np.zeros(10), body, 60.0)
    # global error of 30 deg at joints 16, 18 (20, 22 ignored -> inherit 18's rotation)
    assert e["sip_err_deg"] == pytest.approx(30.0 / 4, abs=1e-6)  # one of the four SIP joints
    assert e["angle_err_deg"] == pytest.approx(30.0 * 4 / 24, abs=1e-6)
    assert e["joint_err_cm"] > 0


def test_known_offset_gives_that_distance_error():
    t, a = _walk()
    b = a + [0.0, 2.0, 0.0]
    pred_b = b + [0.0, 0.5, 0.0]  # half a metre further apart
    z = np.zeros((len(t), 24, 3))
    truth = {"a": Track(t, z, a), "b": Track(t, z, b)}
    pred = {"a": Track(t, z, a), "b": Track(t, z, pred_b)}

    class NoBody:
        pass

    out = evaluate(pred, truth, NoBody(), 60.0, with_pose=False)
    assert out["mean"]["dist_err_cm"]["4"] == pytest.approx(50.0)
    assert out["people"]["b"]["rel_rmse_cm"] == pytest.approx(50.0)
    assert out["people"]["a"]["rel_rmse_cm"] is None


def test_trans_window_error_of_a_scale_error():
    t, a = _walk(n=1200)
    pred = a * [1.1, 1.0, 1.0]  # 10 % too fast
    assert trans_window_error(pred, a, 3.0) == pytest.approx(30.0, rel=1e-3)
    assert trans_window_error(pred, a, 100.0) is None


def test_a_person_with_a_gap_in_their_stream_is_scored_where_they_have_frames(body):
    t, a = _walk(1200)
    b = a + [0.0, 2.0, 0.0]
    z = np.zeros((len(t), 24, 3))
    keep = (t < 5.0) | (t > 9.0)  # person b dark for 4 s
    pred = {"a": Track(t, z, a), "b": Track(t[keep], z[keep], b[keep] + [0.0, 0.1, 0.0])}
    truth = {"a": Track(t, z, a), "b": Track(t, z, b)}
    out = evaluate(pred, truth, body, 60.0, with_pose=False)
    assert out["people"]["b"]["rel_rmse_cm"] == pytest.approx(10.0, abs=1e-6)
    assert out["mean"]["dist_err_cm"]["4"] == pytest.approx(10.0, abs=1e-6)
    assert out["mean"]["dist_err_cm"]["8"] is None  # b has no frame 8 s in
