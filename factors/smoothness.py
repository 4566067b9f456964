"""Second-difference (acceleration) prior on three consecutive roots: the paper's lambda_2 term.

Residual (3-D, metres): e = (r_{k-1} - 2 r_k + r_{k+1}) - a, with a the predicted second
difference. It is linear, so its Jacobians are constant: de/dr_{k-1} = I, de/dr_k = -2I,
de/dr_{k+1} = I. Built as a JacobianFactor (whitened by an isotropic sigma) wrapped in a
LinearContainerFactor with its linearisation point x0: GTSAM evaluates the linear factor at
delta = x - x0, so b is set to a - (x0_{k-1} - 2 x0_k + x0_{k+1}), which makes the factor exact
at every x, not only near x0.
"""

from __future__ import annotations

import gtsam
import numpy as np

_I = np.eye(3)


def second_difference(keys: tuple[int, int, int], accel: np.ndarray, sigma: float,
                      x0: tuple[np.ndarray, np.ndarray, np.ndarray]) -> gtsam.NonlinearFactor:
    """Exact linear prior on r_{k-1} - 2 r_k + r_{k+1} = accel, linearised at x0 (three Point3s)."""
    b = np.asarray(accel, dtype=float) - (x0[0] - 2.0 * x0[1] + x0[2])
    w = 1.0 / sigma
    jf = gtsam.JacobianFactor(keys[0], w * _I, keys[1], -2.0 * w * _I, keys[2], w * _I, w * b,
                              gtsam.noiseModel.Unit.Create(3))
    values = gtsam.Values()
    for k, x in zip(keys, x0):
        values.insert(k, np.asarray(x, dtype=float))
    return gtsam.LinearContainerFactor(jf, values)


def residual(r_prev: np.ndarray, r: np.ndarray, r_next: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """The residual in numpy, for tests."""
    return (r_prev - 2 * r + r_next) - accel
