"""Prior factors from the per-person estimator, and the gauge.

- Pose (sensor-offset) prior: e = (s_j - r) - o_j  (3-D, metres), with r the root and s_j a
  sensor point, o_j the predicted offset in the world frame. de/dr = -I, de/ds_j = I.
  Noise: isotropic Gaussian of the predicted offset sigma. Built as BetweenFactorPoint3(r, s_j, o_j).
- Velocity prior: e = (r_{k+1} - r_k) - v  (3-D), v the predicted root displacement between
  two keyframes; sigma grows with the time between them. de/dr_k = -I, de/dr_{k+1} = I.
- Contact prior: the foot in contact does not move: (r_{k+1} + f_{k+1}) - (r_k + f_k) = 0, i.e.
  a displacement prior v = f_k - f_{k+1} from the predicted foot offsets f; same Jacobians.
- Gauge: e = r - r0 (3-D) on the first person's first root; de/dr = I. Yaw needs no gauge:
  all IMUs share one world frame.
"""

from __future__ import annotations

import gtsam
import numpy as np


def offset_prior(root_key: int, sensor_key: int, offset: np.ndarray, noise) -> gtsam.NonlinearFactor:
    return gtsam.BetweenFactorPoint3(root_key, sensor_key, np.asarray(offset, dtype=float), noise)


def displacement_prior(key_k: int, key_next: int, displacement: np.ndarray, noise) -> gtsam.NonlinearFactor:
    return gtsam.BetweenFactorPoint3(key_k, key_next, np.asarray(displacement, dtype=float), noise)


def contact_prior(key_k: int, key_next: int, foot_k: np.ndarray, foot_next: np.ndarray, noise) -> gtsam.NonlinearFactor:
    return displacement_prior(key_k, key_next, np.asarray(foot_k) - np.asarray(foot_next), noise)


def gauge(root_key: int, position: np.ndarray, sigma: float = 1e-3) -> gtsam.NonlinearFactor:
    return gtsam.PriorFactorPoint3(root_key, np.asarray(position, dtype=float), gtsam.noiseModel.Isotropic.Sigma(3, sigma))
