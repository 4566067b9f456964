import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gipgraph.inertial import double_integral, fit_lever, inertial_trans, second_difference_weights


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
