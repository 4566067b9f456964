"""Exports of a result for the field's tools (shared/FORMATS.md), one file per person.

- `amass`: `<id>.npz` in AMASS's SMPL-H layout, for aitviewer, Blender's SMPL add-on and
  `gipgraph simulate --motion`: `poses` (T, 156) with the body joints 0-21 at 0:66 and SMPL's
  hand joints 22 / 23 at 66:69 / 111:114 (the first finger joint of each hand, as TransPose and
  DIP map them; the other finger joints zero), `trans` (T, 3), `betas` (16,), `gender`, and
  `mocap_framerate`. gipgraph estimates no body shape: `betas` are zero, the mean shape.
- `tum`: `<id>.txt`, one line `t x y z qx qy qz qw` per frame (the root's world position and
  orientation), the trajectory format evo reads.
- `bvh`: `<id>.bvh`, the 24-joint SMPL skeleton of the body model in use (its mean-shape rest
  joints as offsets; the stand-in's unless GIPGRAPH_SMPL names a real SMPL file) in BVH's usual
  frame and unit: y-up, centimetres. The root carries position and rotation channels, every other
  joint rotations (ZXY Euler, BVH's common order); written through `bvhio`.
AMASS and BVH files have a frame rate but no time stamps, so a person's frames go there evenly
spaced: where their result has a gap (a person dark for a while, a dead pelvis sensor), the
missing frames are filled in, the pose slerped and the trans interpolated between the gap's two
ends, and a warning says how long (the AMASS file marks them in `filled`). Without that, every
frame after a gap would play early by its length. TUM files keep the result's own stamps.
Files are written beside their target and renamed into place (io/atomic.py).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from gipgraph.io.atomic import atomic_path

log = logging.getLogger(__name__)

FORMATS = ("amass", "tum", "bvh")
BVH_UNIT = 100.0  # metres -> centimetres
SMPLH_LEFT_HAND, SMPLH_RIGHT_HAND = 22, 37  # SMPL-H joints that carry SMPL's joints 22 and 23


def smplh_poses(pose: np.ndarray) -> np.ndarray:
    """SMPL axis-angle pose (T, 24, 3) -> AMASS SMPL-H `poses` (T, 156)."""
    out = np.zeros((len(pose), 52, 3))
    out[:, :22] = pose[:, :22]
    out[:, SMPLH_LEFT_HAND], out[:, SMPLH_RIGHT_HAND] = pose[:, 22], pose[:, 23]
    return out.reshape(len(pose), 156)


def evenly_spaced(person, fmt: str = "") -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """A person's result as frames at one rate (their clock's, `clock_rate`), each gap's missing
    frames filled (module docstring): (pose (T, 24, 3), trans (T, 3), fps, filled (T,) bool).
    The person's own frames are kept as they are; with no gap, they are all there is."""
    from gipgraph.constants import WORKING_FPS
    from gipgraph.geometry import clock_rate
    from gipgraph.rotations import resample_rotvecs

    t, pose, trans = person.t, person.pose.astype(np.float64), person.trans.astype(np.float64)
    fps = clock_rate(t, WORKING_FPS)
    missing = np.maximum(np.rint(np.diff(t) * fps).astype(int) - 1, 0)  # frames missing after each frame
    if not missing.any():
        return pose, trans, fps, np.zeros(len(t), dtype=bool)
    at = np.arange(len(t)) + np.concatenate([[0], np.cumsum(missing)])  # where each frame goes
    filled = np.ones(at[-1] + 1, dtype=bool)
    filled[at] = False
    times = np.interp(np.flatnonzero(filled), at, t)
    out_pose, out_trans = np.empty((len(filled), 24, 3)), np.empty((len(filled), 3))
    out_pose[at], out_trans[at] = pose, trans
    out_pose[filled] = resample_rotvecs(t, pose, times)
    out_trans[filled] = np.stack([np.interp(times, t, trans[:, i]) for i in range(3)], axis=1)
    log.warning("%s: %.2f s without frames in %d gap(s), filled by interpolation in the %s file", person.id,
                filled.sum() / fps, int((missing > 0).sum()), fmt or "exported")
    return out_pose, out_trans, fps, filled


def _amass(person, path: Path) -> None:
    pose, trans, fps, filled = evenly_spaced(person, "AMASS")
    with atomic_path(path) as tmp, open(tmp, "wb") as f:  # np.savez on a path would append ".npz"
        np.savez(f, poses=smplh_poses(pose), trans=trans, betas=np.zeros(16), gender=np.array("neutral"),
                 mocap_framerate=np.float64(fps), filled=filled)


def _tum(person, path: Path) -> None:
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_rotvec(person.pose[:, 0].astype(np.float64)).as_quat()  # x, y, z, w
    rows = np.concatenate([person.t[:, None], person.trans, quat], axis=1)
    with atomic_path(path) as tmp:
        np.savetxt(tmp, rows, fmt="%.6f")


def _bvh(person, path: Path, rest: np.ndarray) -> None:
    """SMPL's canonical frame is y-up like BVH's, so the offsets and local rotations carry over;
    the root's world rotation and position come back from our z-up world."""
    import bvhio
    from pyglm import glm

    from gipgraph.constants import SMPL_JOINT_NAMES, SMPL_PARENTS
    from gipgraph.rotations import Y_UP_TO_Z_UP, aa_to_matrix, matrix_to_quat

    pose, trans, fps, _ = evenly_spaced(person, "BVH")
    local = aa_to_matrix(pose)  # (T, 24, 3, 3)
    local[:, 0] = Y_UP_TO_Z_UP.T @ local[:, 0]
    quats = matrix_to_quat(local)  # (T, 24, 4) w, x, y, z
    root = (trans + rest[0]) @ Y_UP_TO_Z_UP * BVH_UNIT  # (T, 3): the pelvis joint, y-up
    joints = []
    for j, parent in enumerate(SMPL_PARENTS):
        offset = (rest[j] - rest[parent]) * BVH_UNIT if parent >= 0 else np.zeros(3)
        joint = bvhio.BvhJoint(SMPL_JOINT_NAMES[j], glm.vec3(*offset))
        joint.Channels = (["Xposition", "Yposition", "Zposition"] if parent < 0 else []) + \
            ["Zrotation", "Xrotation", "Yrotation"]
        position = root if parent < 0 else np.zeros_like(root)
        joint.Keyframes = [bvhio.Pose(glm.vec3(*p), glm.quat(*q)) for p, q in zip(position, quats[:, j])]
        joints.append(joint)
        if parent >= 0:
            joints[parent].Children.append(joint)
    for j in range(len(joints)):
        if not joints[j].Children:  # an end site half the joint's own offset on, along its bone
            joints[j].EndSite = joints[j].Offset * 0.5
    container = bvhio.BvhContainer(joints[0], len(pose), 1.0 / fps)
    with atomic_path(path) as tmp:
        bvhio.writeBvh(str(tmp), container, percision=6)


def export_result(result, fmt: str, out_dir: str | Path, body=None) -> list[Path]:
    """Write every person of a `Result` to out_dir in `fmt` (amass | tum | bvh); returns the paths.
    body: the body model whose skeleton the BVH carries (default: load_body_model())."""
    if fmt not in FORMATS:
        raise ValueError(f"export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    out_dir = Path(out_dir)
    if fmt == "bvh":
        from gipgraph.body import load_body_model

        rest = (body or load_body_model()).rest_joints()
        write, suffix = (lambda person, path: _bvh(person, path, rest)), ".bvh"
    else:
        write, suffix = (_amass, ".npz") if fmt == "amass" else (_tum, ".txt")
    paths = []
    for person in result.people:
        if Path(person.id).name != person.id or person.id in ("", ".", ".."):
            raise ValueError(f"person id {person.id!r} cannot name a file")
        path = out_dir / f"{person.id}{suffix}"
        write(person, path)
        paths.append(path)
    return paths
