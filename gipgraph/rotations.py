"""Rotation conversions in numpy (quaternions are (w, x, y, z), as in the files).

Thin wrappers over scipy's Rotation so that the scalar-first convention is written once.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

# SMPL's canonical frame and the y-up datasets (GIP-DB, DIP-IMU, BVH) to our z-up world: +90 deg about x.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def aa_to_matrix(aa: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3) rotation matrices."""
    aa = np.asarray(aa, dtype=np.float64)
    return Rotation.from_rotvec(aa.reshape(-1, 3)).as_matrix().reshape(*aa.shape[:-1], 3, 3)


def matrix_to_aa(mat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) axis-angle."""
    mat = np.asarray(mat, dtype=np.float64)
    return Rotation.from_matrix(mat.reshape(-1, 3, 3)).as_rotvec().reshape(*mat.shape[:-2], 3)


def matrix_to_quat(mat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) quaternions (w, x, y, z) with w >= 0."""
    mat = np.asarray(mat, dtype=np.float64)
    q = Rotation.from_matrix(mat.reshape(-1, 3, 3)).as_quat(scalar_first=True)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(*mat.shape[:-2], 4)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) (w, x, y, z) -> (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(*q.shape[:-1], 3, 3)


def rot_z(yaw: np.ndarray) -> np.ndarray:
    """(...,) yaw angles -> (..., 3, 3) rotations about world z."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros(yaw.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out


def best_yaw(p: np.ndarray, q: np.ndarray) -> float:
    """The angle (rad) about world z that best turns the points p (N, >= 2) onto q (N, >= 2),
    by their horizontal parts, least squares (2-D Procrustes: rot_z of it maps p's x, y nearest
    q's)."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    return float(np.arctan2(np.sum(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]), np.sum(p[:, 0] * q[:, 0] + p[:, 1] * q[:, 1])))


def geodesic_deg(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Angle of r1^T r2 in degrees for (..., 3, 3) stacks."""
    rel = np.einsum("...ji,...jk->...ik", r1, r2)
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def moving_average(rot: np.ndarray, frames: int) -> np.ndarray:
    """Rotations (N, ..., 3, 3) averaged over a centred window, frames // 2 either side (cut at
    the ends): the chordal mean, the window's mean matrix projected back onto the rotations."""
    n, half = len(rot), frames // 2
    if n == 0 or frames <= 1:
        return rot
    total = np.concatenate([np.zeros((1,) + rot.shape[1:]), np.cumsum(rot, axis=0)])
    lo, hi = np.clip(np.arange(n) - half, 0, n), np.clip(np.arange(n) + half + 1, 0, n)
    mean = (total[hi] - total[lo]) / (hi - lo).reshape((n,) + (1,) * (rot.ndim - 1))
    u, _, vt = np.linalg.svd(mean)
    u[..., -1] *= np.sign(np.linalg.det(u @ vt))[..., None]  # a rotation, not a reflection
    return u @ vt


def global_rotations(local: np.ndarray, parents: tuple[int, ...]) -> np.ndarray:
    """(N, J, 3, 3) local joint rotations -> global, walking the kinematic tree."""
    out = np.empty_like(local)
    for j, p in enumerate(parents):
        out[:, j] = local[:, j] if p < 0 else out[:, p] @ local[:, j]
    return out


def resample_rotvecs(t_src: np.ndarray, aa: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Slerp (T, J, 3) axis-angle rotations from times t_src to t_dst (inside t_src's span)."""
    out = np.empty((len(t_dst),) + aa.shape[1:])
    for j in range(aa.shape[1]):
        out[:, j] = Slerp(t_src, Rotation.from_rotvec(aa[:, j]))(t_dst).as_rotvec()
    return out


def slerp_quat(q0: np.ndarray, q1: np.ndarray, w: float) -> np.ndarray:
    """(..., 4) unit quaternions the fraction w of the way from q0 to q1 along the shorter arc;
    q0 itself, to the bit, where the two are equal (a repeated reading stays one)."""
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    theta = np.arccos(np.clip(np.abs(dot), 0.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-9  # nearly the same rotation: straight along the chord
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(near, w, np.sin(w * theta) / safe)
    q = a * q0 + b * q1
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(np.all(q0 == q1, axis=-1, keepdims=True), q0, q)
