"""Second-difference (acceleration) prior on three consecutive roots: the paper's lambda_2 term.

Residual (3-D, metres): e = (w0 r_{k-1} + w1 r_k + w2 r_{k+1}) - a, with a the predicted second
difference and weights w = (1, -2, 1) for equal gaps (`gipgraph.inertial.second_difference_weights`
for unequal ones). It is linear, so its Jacobians are constant: de/dr_{k-1} = w0 I, de/dr_k =
w1 I, de/dr_{k+1} = w2 I. Built as a JacobianFactor (whitened by an isotropic sigma) wrapped in a
LinearContainerFactor with its linearisation point x0: GTSAM evaluates the linear factor at
delta = x - x0, so b is set to a - (w0 x0_{k-1} + w1 x0_k + w2 x0_{k+1}), which makes the factor
exact at every x, not only near x0.
"""

from __future__ import annotations

import gtsam
import numpy as np

_I = np.eye(3)


def second_difference(keys: tuple[int, int, int], accel: np.ndarray, sigma: float,
                      x0: tuple[np.ndarray, np.ndarray, np.ndarray],
                      weights: tuple[float, float, float] = (1.0, -2.0, 1.0)) -> gtsam.NonlinearFactor:
    """Exact linear prior on w0 r_{k-1} + w1 r_k + w2 r_{k+1} = accel, linearised at x0 (three
    Point3s)."""
    return weighted_sum(keys, weights, accel, sigma, x0)


def weighted_sum(keys: tuple[int, ...], weights: tuple[float, ...], target: np.ndarray, sigma: float,
                 x0: tuple[np.ndarray, ...]) -> gtsam.NonlinearFactor:
    """Exact linear prior sum_i w_i x_i = target on two or three Point3s (keys), isotropic
    sigma, linearised at x0 (one Point3 per key) as the module's docstring says."""
    w = [float(v) for v in weights]
    b = np.asarray(target, dtype=float) - sum(wi * np.asarray(x, dtype=float) for wi, x in zip(w, x0))
    s = 1.0 / sigma
    blocks = [a for key, wi in zip(keys, w) for a in (key, s * wi * _I)]
    jf = gtsam.JacobianFactor(*blocks, s * b, gtsam.noiseModel.Unit.Create(3))
    values = gtsam.Values()
    for k, x in zip(keys, x0):
        values.insert(k, np.asarray(x, dtype=float))
    return gtsam.LinearContainerFactor(jf, values)


def residual(r_prev: np.ndarray, r: np.ndarray, r_next: np.ndarray, accel: np.ndarray,
             weights: tuple[float, float, float] = (1.0, -2.0, 1.0)) -> np.ndarray:
    """The residual in numpy, for tests."""
    return (weights[0] * r_prev + weights[1] * r + weights[2] * r_next) - accel
