"""IMU synthesis: orientations from the sensors' joints, free acceleration from sensor points."""

from __future__ import annotations

import numpy as np

from gipgraph.rotations import matrix_to_quat, rot_z
from gipgraph.synth.noise import ImuNoise


def second_difference_acc(points: np.ndarray, fps: float, n: int = 4) -> np.ndarray:
    """Acceleration (T, S, 3) of points (T, S, 3) by (p[t-n] + p[t+n] - 2 p[t]) fps^2 / n^2.

    PIP/UIP's smoothed second difference (n = 4 at 60 Hz). Near the ends the largest n that fits
    is used, and the first/last frames take the one-sided difference of their neighbours, so a
    body at rest gives zero and a constant acceleration is reproduced at every frame.
    """
    t = len(points)
    acc = np.zeros_like(points, dtype=np.float64)
    if t < 3:
        return acc
    if t > 2 * n:
        acc[n:t - n] = (points[:t - 2 * n] + points[2 * n:] - 2 * points[n:t - n]) * fps**2 / n**2
    for i in [i for i in range(t) if min(n, i, t - 1 - i) < n]:
        k = min(n, i, t - 1 - i)
        if k == 0:
            j = 1 if i == 0 else t - 2  # one-sided: centre on the neighbour
            acc[i] = (points[j - 1] + points[j + 1] - 2 * points[j]) * fps**2
        else:
            acc[i] = (points[i - k] + points[i + k] - 2 * points[i]) * fps**2 / k**2
    return acc


def synthesize_imu(sensor_rots: np.ndarray, sensor_points: np.ndarray, fps: float,
                   noise: ImuNoise, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions (T, S, 4) sensor-to-world and free world acceleration (T, S, 3).

    Errors: measured R = R_drift(yaw random walk) R_jitter R_true; measured acceleration =
    R_drift a_true + R_measured (bias + white noise), bias and noise in the sensor frame.
    """
    t, s = sensor_points.shape[:2]
    acc = second_difference_acc(sensor_points, fps)
    step_std = np.radians(noise.heading_drift_deg_per_min) / np.sqrt(60.0 * fps)
    yaw = np.cumsum(rng.normal(0.0, step_std, size=(t, s)), axis=0) if step_std > 0 else np.zeros((t, s))
    drift = rot_z(yaw)
    rots = drift @ sensor_rots
    if noise.ori_jitter_deg > 0:
        from scipy.spatial.transform import Rotation

        rv = rng.normal(0.0, np.radians(noise.ori_jitter_deg) / np.sqrt(3), size=(t * s, 3))
        rots = rots @ Rotation.from_rotvec(rv).as_matrix().reshape(t, s, 3, 3)
    err = rng.normal(0.0, noise.acc_bias, size=(1, s, 3)) + rng.normal(0.0, noise.acc_white, size=(t, s, 3))
    acc = np.einsum("tsij,tsj->tsi", drift, acc) + np.einsum("tsij,tsj->tsi", rots, err)
    return matrix_to_quat(rots), acc
