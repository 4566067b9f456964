"""AMASS-style `.npz` motion files: load and resample to the working rate.

Keys: `poses` (T, 156) SMPL-H or (T, 72) SMPL axis-angle, `trans` (T, 3), `mocap_framerate`
(or `mocap_frame_rate`), optional `betas` (>= 10). AMASS is z-up, like our world frame, so the
root orientation is used as it is. Rotations are resampled by slerp, translations linearly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gipgraph.constants import WORKING_FPS
from gipgraph.motion.types import Motion
from gipgraph.rotations import resample_rotvecs


class MotionFileError(ValueError):
    """A motion file that cannot be used; the message names the file and the field."""


def _field(data, path: Path, *names: str) -> np.ndarray:
    for name in names:
        if name in data:
            return np.asarray(data[name])
    raise MotionFileError(f"{path}: missing field {names[0]!r}")


def load_amass(path: str | Path, fps: float = WORKING_FPS) -> Motion:
    """Read one AMASS-style `.npz` and resample it to `fps`."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise MotionFileError(f"{path}: cannot read as .npz ({exc})") from None
    poses = _field(data, path, "poses").astype(np.float64)
    trans = _field(data, path, "trans").astype(np.float64)
    src_fps = float(_field(data, path, "mocap_framerate", "mocap_frame_rate"))
    if poses.ndim != 2 or poses.shape[1] not in (72, 156):
        raise MotionFileError(f"{path}: poses has shape {poses.shape}, expected (T, 72) or (T, 156)")
    if trans.shape != (len(poses), 3):
        raise MotionFileError(f"{path}: trans has shape {trans.shape}, expected ({len(poses)}, 3)")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise MotionFileError(f"{path}: poses or trans holds NaN or inf")
    if not src_fps > 0:
        raise MotionFileError(f"{path}: mocap_framerate must be > 0, got {src_fps}")
    betas = np.zeros(10)
    if "betas" in data:
        b = np.asarray(data["betas"], dtype=np.float64).ravel()
        betas[: min(10, b.size)] = b[:10]
    # SMPL-H stores 52 joints: the body's 22, then 30 hand joints; SMPL's joints 22/23 are the hands.
    body = poses[:, :66].reshape(-1, 22, 3)
    pose = np.concatenate([body, np.zeros((len(body), 2, 3))], axis=1) if poses.shape[1] == 156 \
        else poses.reshape(-1, 24, 3)
    return resample(Motion(pose, trans, betas, src_fps, name=path.stem), fps)


def resample(motion: Motion, fps: float) -> Motion:
    """Slerp rotations and interpolate translation onto a uniform clock at `fps`."""
    if motion.n_frames < 2 or abs(motion.fps - fps) < 1e-9:
        return Motion(motion.pose, motion.trans, motion.betas, fps, motion.name)
    t_src = motion.times
    t_dst = np.arange(0.0, t_src[-1] + 1e-9, 1.0 / fps)
    pose = resample_rotvecs(t_src, motion.pose, t_dst)
    trans = np.stack([np.interp(t_dst, t_src, motion.trans[:, k]) for k in range(3)], axis=1)
    return Motion(pose, trans, motion.betas, fps, motion.name)


def save_amass(motion: Motion, path: str | Path) -> None:
    """Write a motion as an AMASS-style `.npz` (SMPL layout, (T, 72))."""
    np.savez(path, poses=motion.pose.reshape(-1, 72), trans=motion.trans,
             mocap_framerate=np.float64(motion.fps), betas=motion.betas)
