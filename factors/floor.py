"""The floor: everybody stands, sits or lies on one shared, level floor.

Variables: the floor F (Point3; only its height F_z means anything, its x and y are pinned by
`floor_anchor`) and a root r (Point3, SMPL translation). The pose prior says how high the root
sits above whatever the body rests on: h = max_j (c_j - z_j), z_j the joint heights relative to
the root from forward kinematics of the predicted pose and c_j each joint's clearance above the
body's surface (5 cm for feet, hands and knees, 10 cm for the torso).

- Floor factor: e = (r - F) - (0, 0, h), 3-D, metres; de/dr = I, de/dF = -I. Noise: diagonal,
  sigma_h on z and `FREE` (1 km) on x and y, under a Huber kernel: a jump's flight phase or a
  wrong pose is then a bounded pull, not a lever. Built as BetweenFactorPoint3(F, r, (0, 0, h)).
- Floor anchor: e = F - F0 on x and y (sigma 1 mm), z free: PriorFactorPoint3 with diagonal noise.
"""

from __future__ import annotations

import gtsam
import numpy as np

from .noise import HUBER_K

FREE = 1e3  # m: the sigma of an axis a factor says nothing about


def floor_noise(sigma: float, huber_k: float = HUBER_K) -> gtsam.noiseModel.Base:
    base = gtsam.noiseModel.Diagonal.Sigmas(np.array([FREE, FREE, float(sigma)]))
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(float(huber_k)), base)


def floor_factor(floor_key: int, root_key: int, height: float, noise: gtsam.noiseModel.Base) -> gtsam.NonlinearFactor:
    """The root `height` metres above the floor."""
    return gtsam.BetweenFactorPoint3(floor_key, root_key, np.array([0.0, 0.0, float(height)]), noise)


def floor_anchor(floor_key: int, position: np.ndarray) -> gtsam.NonlinearFactor:
    """Pins the floor variable's x and y (which no factor sees), leaves its height free."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-3, 1e-3, FREE]))
    return gtsam.PriorFactorPoint3(floor_key, np.asarray(position, dtype=float), noise)
