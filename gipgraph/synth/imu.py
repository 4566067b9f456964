"""IMU synthesis: orientations from the sensors' joints, free acceleration from sensor points."""

from __future__ import annotations

import numpy as np

from gipgraph.rotations import matrix_to_quat, rot_z
from gipgraph.synth.draws import Draws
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


GRAVITY = np.array([0.0, 0.0, 9.81])  # the specific force of a sensor at rest, world frame, m/s^2


def magnetic_episodes(t: int, s: int, fps: float, noise: ImuNoise, rng: np.random.Generator) -> np.ndarray:
    """(T, S) heading offsets (rad) of magnetic-disturbance episodes: per sensor a Poisson number
    of them (mag_episodes_per_min), each starting uniformly, lasting an exponential time (mean
    mag_episode_s), of amplitude N(0, mag_episode_deg), eased in and out over one second."""
    out = np.zeros((t, s))
    time = np.arange(t) / fps
    for j in range(s):
        for _ in range(rng.poisson(noise.mag_episodes_per_min * t / fps / 60.0)):
            start, length = rng.uniform(0.0, t / fps), rng.exponential(noise.mag_episode_s)
            amp = np.radians(rng.normal(0.0, noise.mag_episode_deg))
            rise = np.clip(time - start, 0.0, 1.0) * np.clip(start + length + 1.0 - time, 0.0, 1.0)
            out[:, j] += amp * 0.5 * (1.0 - np.cos(np.pi * np.minimum(rise, 1.0)))
    return out


def _tilts(s: int, deg: float, rng: np.random.Generator) -> np.ndarray:
    """(S, 3, 3) rotations by N(0, deg) about a random horizontal axis each."""
    from scipy.spatial.transform import Rotation

    heading = rng.uniform(0.0, 2 * np.pi, size=s)
    axis = np.stack([np.cos(heading), np.sin(heading), np.zeros(s)], axis=1)
    return Rotation.from_rotvec(axis * np.radians(rng.normal(0.0, deg, size=(s, 1)))).as_matrix()


def synthesize_imu(sensor_rots: np.ndarray, sensor_points: np.ndarray, fps: float,
                   noise: ImuNoise, rng: Draws | np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions (T, S, 4) sensor-to-world and free world acceleration (T, S, 3).

    Errors: the heading is off by a yaw random walk plus magnetic-disturbance episodes (R_yaw),
    the attitude by a constant tilt (R_tilt); measured R = R_yaw R_tilt R_jitter R_true, and the
    measured free acceleration is what the device computes from the specific force with its
    own orientation: R_yaw R_tilt (a_true + g) - g (= R_yaw a_true without tilt) + R_measured
    (bias + white noise), bias (constant plus a random walk) and noise in the sensor frame.
    """
    draw = Draws.of(rng)
    t, s = sensor_points.shape[:2]
    acc = second_difference_acc(sensor_points, fps)
    step_std = np.radians(noise.heading_drift_deg_per_min) / np.sqrt(60.0 * fps)
    yaw = np.cumsum(draw("imu.heading_walk").normal(0.0, step_std, size=(t, s)), axis=0) if step_std > 0 else np.zeros((t, s))
    if noise.mag_episodes_per_min > 0 and noise.mag_episode_deg > 0:
        yaw = yaw + magnetic_episodes(t, s, fps, noise, draw("imu.magnetic"))
    drift = rot_z(yaw)
    lean = drift @ _tilts(s, noise.tilt_error_deg, draw("imu.tilt"))[None] if noise.tilt_error_deg > 0 else drift
    rots = lean @ sensor_rots
    if noise.ori_jitter_deg > 0:
        from scipy.spatial.transform import Rotation

        rv = draw("imu.ori_jitter").normal(0.0, np.radians(noise.ori_jitter_deg) / np.sqrt(3), size=(t * s, 3))
        rots = rots @ Rotation.from_rotvec(rv).as_matrix().reshape(t, s, 3, 3)
    err = draw("imu.acc_bias").normal(0.0, noise.acc_bias, size=(1, s, 3)) \
        + draw("imu.acc_white").normal(0.0, noise.acc_white, size=(t, s, 3))
    if noise.acc_bias_walk > 0:
        err = err + np.cumsum(draw("imu.acc_bias_walk").normal(0.0, noise.acc_bias_walk / np.sqrt(60.0 * fps), size=(t, s, 3)), axis=0)
    if noise.tilt_error_deg > 0:
        acc = np.einsum("tsij,tsj->tsi", lean, acc + GRAVITY) - GRAVITY
    else:
        acc = np.einsum("tsij,tsj->tsi", drift, acc)
    acc = acc + np.einsum("tsij,tsj->tsi", rots, err)
    return matrix_to_quat(rots), acc
