"""The root's motion from the pelvis IMU alone: double-integrated free acceleration.

The pelvis sensor rides on the root bone, so the root is the sensor point minus a lever that
turns with the sensor: root(t) = s(t) - R(t) c - d, with R(t) the sensor's orientation and c, d
constant (c the lever in the sensor's frame). Integrating the sensor's free acceleration twice
gives s(t) up to a start position and velocity, and the lever comes from the IMU orientation
with c, d fitted to the prior's pelvis offsets. The result is exact only up to a linear function
of time and drifts with the accelerometer's bias, so the graph uses nothing but its second
differences between keyframes (`second_difference_weights`): over a keyframe step they are
several times sharper than any learned velocity on motion the network never saw (a bias of
0.05 m/s^2 moves one by 2 mm at 5 Hz keyframes).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gipgraph.constants import SENSOR_NAMES

PELVIS = SENSOR_NAMES.index("pelvis")


def double_integral(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x (N, ...) integrated twice over the clock t (N,) by the trapezoid rule, with zero start
    value and zero start rate."""
    dt = np.diff(t).reshape((-1,) + (1,) * (x.ndim - 1))
    zero = np.zeros((1,) + x.shape[1:])
    rate = np.concatenate([zero, np.cumsum(0.5 * (x[1:] + x[:-1]) * dt, axis=0)])
    return np.concatenate([zero, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt, axis=0)])


def fit_lever(rot: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares (c, d) of offsets (N, 3) ~ rot (N, 3, 3) @ c + d: the pelvis sensor's lever
    in its own frame and the constant part of the offset (SMPL's trans-to-root shift)."""
    n = len(rot)
    a = np.concatenate([rot, np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2).reshape(3 * n, 6)
    sol = np.linalg.lstsq(a, offsets.reshape(3 * n), rcond=None)[0]
    return sol[:3], sol[3:]


def inertial_trans(t: np.ndarray, rot: np.ndarray, acc: np.ndarray, pelvis_offsets: np.ndarray) -> np.ndarray:
    """The root translation (N, 3) implied by the pelvis IMU: rot (N, 3, 3) sensor to world, acc
    (N, 3) free world acceleration, pelvis_offsets (N, 3) the prior's sensor-minus-root offsets
    (only their rigid part is used). Valid up to a start position and velocity; NaN where the
    input is not finite."""
    t = np.asarray(t, dtype=np.float64)
    rot, acc = np.asarray(rot, dtype=np.float64), np.asarray(acc, dtype=np.float64)
    if len(t) < 2 or not (np.isfinite(rot).all() and np.isfinite(acc).all() and np.isfinite(pelvis_offsets).all()):
        return np.full((len(t), 3), np.nan)
    c, _ = fit_lever(rot, np.asarray(pelvis_offsets, dtype=np.float64))
    return double_integral(t, acc) - rot @ c


def second_difference_weights(t0: float, t1: float, t2: float) -> np.ndarray:
    """Weights w of x0, x1, x2 so that w . x is the change of mean velocity across t1, scaled by
    the mean gap: (h0 + h2) / 2 * ((x2 - x1) / h2 - (x1 - x0) / h0), metres. Equal gaps give
    (1, -2, 1); unequal ones (keyframes rounded to IMU frames) stay exact for any linear motion."""
    h0, h2 = t1 - t0, t2 - t1
    h = 0.5 * (h0 + h2)
    return np.array([h / h0, -h / h0 - h / h2, h / h2])


def with_imu(priors, session) -> list:
    """The priors with `imu_trans` from each person's pelvis IMU (the session's people, in order)."""
    from gipgraph.rotations import quat_to_matrix

    out = []
    for prior, person in zip(priors, session.people):
        rot = quat_to_matrix(np.asarray(person.ori[:, PELVIS], dtype=np.float64))
        trans = inertial_trans(person.t, rot, person.acc[:, PELVIS], prior.sensor_offsets[:, PELVIS])
        out.append(dataclasses.replace(prior, imu_trans=trans))
    return out

