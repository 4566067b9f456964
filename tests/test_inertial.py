import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gipgraph.inertial import (HEAD, INERTIAL_SENSORS, PELVIS, body_inertial_trans, double_integral, fit_lever,
                               inertial_trans, second_difference_weights)
from gipgraph.rotations import best_yaw, rot_z


def test_double_integral_of_a_constant_is_a_parabola():
    t = np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(0.01, 0.02, 199)])  # uneven clock
    a = np.array([0.3, -1.0, 2.0])
    p = double_integral(t, np.broadcast_to(a, (len(t), 3)))
    np.testing.assert_allclose(p, 0.5 * (t - t[0])[:, None] ** 2 * a, atol=1e-12)


@pytest.mark.parametrize("gaps", [(0.2, 0.2), (0.18, 0.23)])
def test_second_difference_weights(gaps):
    t = np.array([1.0, 1.0 + gaps[0], 1.0 + sum(gaps)])
    w = second_difference_weights(*t)
    if gaps[0] == gaps[1]:
        np.testing.assert_allclose(w, [1.0, -2.0, 1.0])
    assert w @ (3.0 - 2.0 * t) == pytest.approx(0.0, abs=1e-12)  # linear motion: nothing
    h = 0.5 * sum(gaps)
    assert w @ (0.5 * 4.0 * t**2) == pytest.approx(4.0 * h * h)  # constant acceleration a: a h^2


def _rigid_body(n=600, fps=60.0):
    """A root on a curve with a bob, its pelvis sensor turning (yaw and roll) on a 12 cm lever."""
    t = np.arange(n) / fps
    root = np.stack([np.sin(0.7 * t), 0.5 * t, 0.05 * np.sin(2 * np.pi * 1.8 * t)], axis=1)
    rot = Rotation.from_euler("zx", np.stack([0.9 * t, 0.4 * np.sin(1.3 * t)], axis=1)).as_matrix()
    lever, shift = np.array([0.02, -0.12, 0.05]), np.array([0.0, 0.0, 0.21])
    sensor = root + rot @ lever + shift
    acc = np.gradient(np.gradient(sensor, t, axis=0), t, axis=0)
    return t, root, rot, acc, rot @ lever + shift


def test_lever_fit_recovers_a_rigid_mount():
    _, _, rot, _, offsets = _rigid_body()
    c, d = fit_lever(rot, offsets)
    np.testing.assert_allclose(c, [0.02, -0.12, 0.05], atol=1e-9)
    np.testing.assert_allclose(d, [0.0, 0.0, 0.21], atol=1e-9)


def test_inertial_trans_has_the_roots_second_differences():
    t, root, rot, acc, offsets = _rigid_body()
    noisy = offsets + np.random.default_rng(1).normal(0, 0.02, offsets.shape)  # a network's offsets
    imu = inertial_trans(t, rot, acc, noisy)
    frames = np.arange(6, len(t) - 6, 12)
    for k in range(2, len(frames)):
        f = frames[k - 2:k + 1]
        w = second_difference_weights(*t[f])
        true = w @ root[f]
        assert np.linalg.norm(w @ imu[f] - true) < 0.004  # metres, against |true| up to ~5 cm
    assert np.isnan(inertial_trans(t, rot, np.where(t[:, None] > 3, np.nan, acc), offsets)).all()


def _second_differences(t, x, step=48):
    """(K, 3) the second differences (`second_difference_weights`) of x (N, 3) at 5 Hz keyframes
    (step frames at 240 Hz)."""
    f = np.arange(step // 2, len(t) - step // 2, step)
    return np.stack([second_difference_weights(*t[f[k - 2:k + 1]]) @ x[f[k - 2:k + 1]] for k in range(2, len(f))])


def _body_imus():
    """The rigid body's root with six sensors on it, each swinging on its own lever (limbs), and
    their free accelerations (N, 6, 3) and offsets from the root (N, 6, 3), at 240 Hz (the
    accelerations are numerical derivatives: exact enough only on a fine clock)."""
    t, root, rot, _, pelvis_offsets = _rigid_body(2400, 240.0)
    offsets = np.zeros((len(t), 6, 3))
    for k in range(6):
        swing = Rotation.from_euler("y", 0.6 * np.sin(2 * np.pi * (0.9 + 0.1 * k) * t)[:, None]).as_matrix()
        offsets[:, k] = np.einsum("nij,nj->ni", rot, swing @ np.array([0.1 * k - 0.2, 0.15, -0.3]))
    offsets[:, PELVIS] = pelvis_offsets
    acc = np.gradient(np.gradient(root[:, None] + offsets, t, axis=0), t, axis=0)
    return t, root, rot, acc, offsets


def test_every_imu_places_the_roots_second_differences():
    t, root, rot, acc, offsets = _body_imus()
    pelvis = inertial_trans(t, rot, acc[:, PELVIS], offsets[:, PELVIS])
    true = _second_differences(t, root)
    for name, sensors in INERTIAL_SENSORS.items():
        both = body_inertial_trans(t, acc, offsets, pelvis, sensors)
        assert np.abs(_second_differences(t, both) - true).max() < 0.001, name  # metres, against |true| up to 16 cm
    assert np.array_equal(body_inertial_trans(t, acc, offsets, pelvis, INERTIAL_SENSORS["pelvis"]), pelvis)
    # a sensor whose data are not finite is left out; none left: NaN
    gone = acc.copy()
    gone[100, HEAD] = np.nan
    np.testing.assert_array_equal(body_inertial_trans(t, gone, offsets, pelvis, INERTIAL_SENSORS["torso"]), pelvis)
    assert np.isnan(body_inertial_trans(t, gone, offsets, np.full_like(pelvis, np.nan), (PELVIS, HEAD))).all()


def test_the_mean_over_imus_turns_less_than_one_imus_heading_error():
    """Each IMU's heading error turns its own accelerations: 6 deg on the pelvis's, -2 on the
    head's and the others' within 3 deg each side; the mean's accelerations turn less."""
    t, root, rot, acc, offsets = _body_imus()
    turns = np.radians([1.0, -3.0, 2.5, 0.5, -2.0, 6.0])
    acc = np.einsum("kij,nkj->nki", rot_z(turns), acc)
    pelvis = inertial_trans(t, rot, acc[:, PELVIS], offsets[:, PELVIS])
    true = _second_differences(t, root)

    def turn(x):
        return np.degrees(best_yaw(_second_differences(t, x), true))

    assert turn(pelvis) == pytest.approx(-6.0, abs=1.0)  # the turn back onto the truth (its lever is not turned)
    assert abs(turn(body_inertial_trans(t, acc, offsets, pelvis, INERTIAL_SENSORS["torso"]))) < 3.0
    assert abs(turn(body_inertial_trans(t, acc, offsets, pelvis, INERTIAL_SENSORS["all"]))) < 1.5


def test_the_graph_takes_its_second_differences_from_the_imu(gipdb_session, body):
    """A prior wobbling at 1.5 Hz (5 cm) where the person did not: the IMU's second differences
    hold the solution's to the true path's; the prior's own let it follow the wobble."""
    from gipgraph.graph.config import load_solver_config
    from gipgraph.pipeline import Method, make_priors, solve

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    assert all(np.isfinite(p.imu_trans).all() for p in priors)
    wobble = 0.05 * np.sin(2 * np.pi * 1.5 * (priors[1].t - priors[1].t[0]))[:, None] * np.array([[1.0, 1.0, 0.0]])
    priors[1] = dataclasses.replace(priors[1], trans=priors[1].trans + wobble)
    person = session.people[1]
    truth = person.truth.trans[np.clip(np.searchsorted(person.truth.t, person.t), 0, len(person.truth.t) - 1)]
    cfg = load_solver_config()

    def second_difference_error_mm(c):
        x = solve(session, priors, Method.GRAPH, c, covariance=False).trans[1]
        f = np.arange(0, len(x), 12)  # the 5 Hz keyframes
        err = np.diff(x[f] - truth[f], n=2, axis=0)[:, :2]
        return 1000 * np.sqrt(np.mean(np.sum(err**2, axis=1)))

    assert second_difference_error_mm(cfg) < 10.0  # measured 5.7
    assert second_difference_error_mm(dataclasses.replace(cfg, imu_sigma=0.0)) > 50.0  # measured 127
    # a sigma the priors state is the one taken (a looser one lets some of the wobble back in)
    loose = second_difference_error_mm(dataclasses.replace(cfg, imu_sigma=0.03))
    assert loose > 2 * second_difference_error_mm(cfg)
    priors[:] = [dataclasses.replace(p, imu_sigma=np.full(len(p.t), 0.03)) for p in priors]
    assert second_difference_error_mm(cfg) == pytest.approx(loose, rel=1e-9)
