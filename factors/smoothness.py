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
    w0, w1, w2 = (float(v) for v in weights)
    b = np.asarray(accel, dtype=float) - (w0 * x0[0] + w1 * x0[1] + w2 * x0[2])
    w = 1.0 / sigma
    jf = gtsam.JacobianFactor(keys[0], w * w0 * _I, keys[1], w * w1 * _I, keys[2], w * w2 * _I, w * b,
                              gtsam.noiseModel.Unit.Create(3))
    values = gtsam.Values()
    for k, x in zip(keys, x0):
        values.insert(k, np.asarray(x, dtype=float))
    return gtsam.LinearContainerFactor(jf, values)


def residual(r_prev: np.ndarray, r: np.ndarray, r_next: np.ndarray, accel: np.ndarray,
             weights: tuple[float, float, float] = (1.0, -2.0, 1.0)) -> np.ndarray:
    """The residual in numpy, for tests."""
    return (weights[0] * r_prev + weights[1] * r + weights[2] * r_next) - accel
