"""Every factor: analytic Jacobians against central differences, zero residual on exact data."""

import gtsam
import numpy as np
import pytest

from gipgraph.factors import noise as fnoise
from gipgraph.factors.priors import contact_prior, displacement_prior, offset_prior
from gipgraph.factors.range import range_residual, sensor_range
from gipgraph.factors.smoothness import residual as sd_residual, second_difference

X = gtsam.symbol_shorthand.X


def _values(points):
    v = gtsam.Values()
    for i, p in enumerate(points):
        v.insert(X(i), np.asarray(p, dtype=float))
    return v


def _numeric_jacobians(factor, points, eps=1e-6):
    def err(pts):
        return factor.unwhitenedError(_values(pts))

    jac = []
    for i in range(len(points)):
        cols = []
        for k in range(3):
            plus = [p.copy() for p in points]
            minus = [p.copy() for p in points]
            plus[i][k] += eps
            minus[i][k] -= eps
            cols.append((err(plus) - err(minus)) / (2 * eps))
        jac.append(np.stack(cols, axis=1))
    return jac


@pytest.mark.parametrize("seed", range(5))
def test_range_factor_jacobian_and_residual(seed):
    rng = np.random.default_rng(seed)
    pa, pb = rng.normal(size=3), rng.normal(size=3)
    d = np.linalg.norm(pa - pb)
    f = sensor_range(X(0), X(1), d + 0.2, fnoise.isotropic(1, 0.1))
    np.testing.assert_allclose(f.unwhitenedError(_values([pa, pb])), [-0.2], atol=1e-12)
    assert range_residual(pa, pb, d) == pytest.approx(0.0)
    u = (pa - pb) / d
    num = _numeric_jacobians(f, [pa, pb])
    np.testing.assert_allclose(num[0], u[None], atol=1e-6)
    np.testing.assert_allclose(num[1], -u[None], atol=1e-6)
    a, _ = f.linearize(_values([pa, pb])).jacobian()
    np.testing.assert_allclose(a * 0.1, np.hstack([u, -u])[None], atol=1e-9)


def test_robust_range_down_weights_an_outlier():
    pa, pb = np.zeros(3), np.array([1.0, 0.0, 0.0])
    plain = sensor_range(X(0), X(1), 3.0, fnoise.robust(1, 0.1, "none", 1.0))
    for kernel in ("huber", "cauchy", "geman_mcclure", "tukey"):
        rob = sensor_range(X(0), X(1), 3.0, fnoise.robust(1, 0.1, kernel, 1.0))
        assert rob.error(_values([pa, pb])) < 0.5 * plain.error(_values([pa, pb])), kernel


@pytest.mark.parametrize("make", [
    lambda v: offset_prior(X(0), X(1), v, fnoise.isotropic(3, 0.03)),
    lambda v: displacement_prior(X(0), X(1), v, fnoise.isotropic(3, 0.03)),
    lambda v: contact_prior(X(0), X(1), v, np.zeros(3), fnoise.isotropic(3, 0.03)),
])
def test_between_priors(make, rng):
    a, b = rng.normal(size=3), rng.normal(size=3)
    f = make(b - a)
    np.testing.assert_allclose(f.unwhitenedError(_values([a, b])), 0.0, atol=1e-12)
    num = _numeric_jacobians(f, [a, b + 0.1])
    np.testing.assert_allclose(num[0], -np.eye(3), atol=1e-6)
    np.testing.assert_allclose(num[1], np.eye(3), atol=1e-6)


def test_second_difference_is_exact_away_from_its_linearisation_point(rng):
    x0 = [rng.normal(size=3) for _ in range(3)]
    accel = rng.normal(size=3)
    f = second_difference((X(0), X(1), X(2)), accel, 0.05, tuple(x0))
    for _ in range(3):
        x = [rng.normal(size=3) * 5 for _ in range(3)]
        r = sd_residual(*x, accel)
        assert f.error(_values(x)) == pytest.approx(0.5 * np.sum((r / 0.05) ** 2), rel=1e-9)
    exact = [x0[0], x0[1], 2 * x0[1] - x0[0] + accel]
    assert f.error(_values(exact)) == pytest.approx(0.0, abs=1e-18)


def test_weighted_second_difference_is_exact_and_has_its_weights_as_jacobians(rng):
    from gipgraph.inertial import second_difference_weights

    w = second_difference_weights(0.0, 0.18, 0.41)  # unequal keyframe gaps
    x0 = [rng.normal(size=3) for _ in range(3)]
    accel = rng.normal(size=3) * 0.01
    f = second_difference((X(0), X(1), X(2)), accel, 0.008, tuple(x0), tuple(w))
    x = [rng.normal(size=3) * 5 for _ in range(3)]
    r = sd_residual(*x, accel, tuple(w))
    assert f.error(_values(x)) == pytest.approx(0.5 * np.sum((r / 0.008) ** 2), rel=1e-9)
    a, _ = f.linearize(_values(x)).jacobian()  # whitened (3, 9): weight / sigma per key
    np.testing.assert_allclose(a, np.hstack([wk / 0.008 * np.eye(3) for wk in w]), atol=1e-9)


def test_floor_factor_holds_the_height_only(rng):
    from gipgraph.factors.floor import floor_anchor, floor_factor, floor_noise

    floor, root = np.array([0.3, -0.2, 0.1]), rng.normal(size=3)
    f = floor_factor(X(0), X(1), root[2] - floor[2], floor_noise(0.05))
    np.testing.assert_allclose(f.unwhitenedError(_values([floor, root])), [root[0] - 0.3, root[1] + 0.2, 0.0], atol=1e-12)
    num = _numeric_jacobians(f, [floor, root + 0.1])
    np.testing.assert_allclose(num[0], -np.eye(3), atol=1e-6)
    np.testing.assert_allclose(num[1], np.eye(3), atol=1e-6)
    # a horizontal move costs (next to) nothing, a vertical one costs as its sigma says
    moved = f.error(_values([floor, root + np.array([5.0, -5.0, 0.0])]))
    lifted = f.error(_values([floor, root + np.array([0.0, 0.0, 0.05])]))
    assert moved < 1e-4 and lifted == pytest.approx(0.5, rel=0.05)
    pin = floor_anchor(X(0), floor)
    assert pin.error(_values([floor + np.array([0.0, 0.0, 3.0])])) < 1e-5
    assert pin.error(_values([floor + np.array([0.01, 0.0, 0.0])])) > 10
