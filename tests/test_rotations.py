import numpy as np

from gipgraph.rotations import best_yaw, rot_z


def test_best_yaw_finds_the_turn_between_two_point_sets():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(50, 3))
    q = p @ rot_z(np.array(0.3)).T
    q[:, 2] += 1.0  # heights play no part
    assert abs(best_yaw(p, q) - 0.3) < 1e-12
    assert abs(best_yaw(q, p) + 0.3) < 1e-12


def test_best_yaw_is_the_least_squares_turn_under_noise():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(40, 2))
    q = p @ rot_z(np.array(-2.0))[:2, :2].T + 0.2 * rng.normal(size=(40, 2))
    cost = lambda a: np.sum((p @ rot_z(np.array(a))[:2, :2].T - q) ** 2)  # noqa: E731
    a = best_yaw(p, q)
    assert cost(a) < min(cost(a - 1e-3), cost(a + 1e-3))
    assert abs(a + 2.0) < 0.1
