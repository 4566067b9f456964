"""How a sensor sits on its bone: a constant rotation and a small shift, per sensor.

Real straps are never put on exactly where the model's virtual sensor is: each sensor is
turned against its bone by a few degrees and shifted by a centimetre or two. A `SensorMount`
holds one such placement per sensor; `mounted` applies it to the body's ideal sensor frames and
points. Used to augment training data (net/data.py); zero mounts change nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SensorMount:
    rot: np.ndarray  # (6, 3, 3) sensor frame relative to its bone's frame
    offset: np.ndarray  # (6, 3) metres, shift of the sensor point in its bone's frame

    @classmethod
    def draw(cls, rng: np.random.Generator, rot_deg: float, offset_m: float, n_sensors: int = 6) -> "SensorMount":
        """Random mounts: rotation angles ~ N(0, rot_deg) about random axes, shifts ~ N(0, offset_m) per axis."""
        from scipy.spatial.transform import Rotation

        rv = rng.normal(0.0, np.radians(rot_deg) / np.sqrt(3), size=(n_sensors, 3))
        return cls(Rotation.from_rotvec(rv).as_matrix(), rng.normal(0.0, offset_m, size=(n_sensors, 3)))


def mounted(mount: SensorMount, sensor_rots: np.ndarray, sensors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ideal sensor frames (T, 6, 3, 3) and points (T, 6, 3) -> as mounted."""
    return sensor_rots @ mount.rot, sensors + np.einsum("tsij,sj->tsi", sensor_rots, mount.offset)
