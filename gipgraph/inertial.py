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

Every other IMU places the root too, once a fitted pose says where its sensor sits from the root:
root(t) = s_k(t) - o_k(t), s_k its free acceleration integrated twice and o_k the offset
(`body_inertial_trans`). Each IMU's heading error turns its own accelerations, and those errors
are each sensor's own (magnetic disturbances, heading walk), so the mean over sensors turns the
root's motion less than the pelvis's alone does; the offsets' errors enter only through their
second differences.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gipgraph.constants import N_SENSORS, SENSOR_NAMES

PELVIS = SENSOR_NAMES.index("pelvis")
HEAD = SENSOR_NAMES.index("head")
# The IMUs whose accelerations place the root (`body_inertial_trans`), by the name of the
# solver's `pose.inertial_sensors`.
INERTIAL_SENSORS = {"pelvis": (PELVIS,), "torso": (PELVIS, HEAD), "all": tuple(range(N_SENSORS))}


def double_integral(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x (N, ...) integrated twice over the clock t (N,) by the trapezoid rule, with zero start
    value and zero start rate."""
    dt = np.diff(t).reshape((-1,) + (1,) * (x.ndim - 1))
    zero = np.zeros((1,) + x.shape[1:])
    rate = np.concatenate([zero, np.cumsum(0.5 * (x[1:] + x[:-1]) * dt, axis=0)])
    return np.concatenate([zero, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt, axis=0)])


def _lever_equations(rot: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations (A^T A (6, 6), A^T b (6,)) of offsets (n, 3) ~ rot (n, 3, 3) @ c + d."""
    a = np.concatenate([rot, np.broadcast_to(np.eye(3), (len(rot), 3, 3))], axis=2)  # (n, 3, 6)
    return np.einsum("nij,nik->jk", a, a), np.einsum("nij,ni->j", a, offsets)


def _solve_lever(ata: np.ndarray, atb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sol = np.linalg.lstsq(ata, atb, rcond=1e-6)[0]  # minimum norm where the sensor never turned
    return sol[:3], sol[3:]


def fit_lever(rot: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares (c, d) of offsets (N, 3) ~ rot (N, 3, 3) @ c + d: the pelvis sensor's lever
    in its own frame and the constant part of the offset (SMPL's trans-to-root shift)."""
    return _solve_lever(*_lever_equations(rot, offsets))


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


def body_inertial_trans(t: np.ndarray, acc: np.ndarray, offsets: np.ndarray, pelvis_trans: np.ndarray,
                        sensors: tuple[int, ...]) -> np.ndarray:
    """The root translation (N, 3) as the mean of where each of the sensors' IMUs puts it: that
    sensor's free world acceleration acc[:, k] (N, 6, 3) integrated twice, less its offset from
    the root offsets[:, k] (N, 6, 3, world); the pelvis's own is pelvis_trans (`inertial_trans`,
    with its rigid lever). Valid up to a start position and velocity, as each of them is. A
    sensor whose data are not finite throughout is left out; NaN where none is left."""
    t, acc, offsets = (np.asarray(x, dtype=np.float64) for x in (t, acc, offsets))
    roots = []
    for k in sensors:  # a NaN in a sensor's data runs on through its double integral
        if k == PELVIS:
            root = np.asarray(pelvis_trans, dtype=np.float64)
        elif len(t) >= 2:
            root = double_integral(t, acc[:, k]) - offsets[:, k]
        else:  # one frame: no acceleration has moved anything yet
            continue
        if np.isfinite(root).all():
            roots.append(root)
    return np.mean(roots, axis=0) if roots else np.full((len(t), 3), np.nan)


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


class LiveInertial:
    """`inertial_trans` as the frames arrive, for one person: the double integral is carried from
    frame to frame, and the lever is refitted to every pelvis offset seen so far (the batch fit
    uses the whole recording, so the two agree more closely as a session goes on). Until the fit
    has `settle_s` of frames, the root is NaN (not available): fitted to the first few frames,
    the lever jumps from one fit to the next, and every jump is a step in the second
    differences (up to 0.3 m in the first second of a walk, under 1 cm after 2 s)."""

    settle_s = 2.0

    def __init__(self) -> None:
        self.t: float | None = None
        self.acc = np.zeros(3)
        self.vel = np.zeros(3)
        self.pos = np.zeros(3)
        self._ata, self._atb = np.zeros((6, 6)), np.zeros(6)
        self._lever = np.zeros(3)  # c of the latest fit
        self._t0: float | None = None  # the first frame's time

    def integrate(self, t: float, acc: np.ndarray) -> np.ndarray:
        """One frame's pelvis acceleration (3,) at time t -> the double integral there (3,)."""
        acc = np.asarray(acc, dtype=np.float64)
        if self.t is None:
            self._t0 = t
        else:
            dt = t - self.t
            vel = self.vel + 0.5 * (acc + self.acc) * dt
            self.pos = self.pos + 0.5 * (vel + self.vel) * dt
            self.vel = vel
        self.t, self.acc = t, acc
        return self.pos.copy()

    def fit(self, rot: np.ndarray, offsets: np.ndarray) -> None:
        """Add frames (rot (n, 3, 3), pelvis offsets (n, 3)) to the lever's least squares and
        solve it: the lever `root` uses until the next fit."""
        ata, atb = _lever_equations(rot, offsets)
        self._ata += ata
        self._atb += atb
        self._lever, _ = _solve_lever(self._ata, self._atb)

    def root(self, t: float, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """The IMU root (3,) of the frame at t: its double integral pos minus the lever turned by
        rot (3, 3); NaN before the fit has settled."""
        if self._t0 is None or t - self._t0 < self.settle_s:
            return np.full(3, np.nan)
        return pos - rot @ self._lever
