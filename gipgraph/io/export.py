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
Files are written beside their target and renamed into place (io/atomic.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gipgraph.io.atomic import atomic_path

FORMATS = ("amass", "tum", "bvh")
BVH_UNIT = 100.0  # metres -> centimetres
SMPLH_LEFT_HAND, SMPLH_RIGHT_HAND = 22, 37  # SMPL-H joints that carry SMPL's joints 22 and 23


def smplh_poses(pose: np.ndarray) -> np.ndarray:
    """SMPL axis-angle pose (T, 24, 3) -> AMASS SMPL-H `poses` (T, 156)."""
    out = np.zeros((len(pose), 52, 3))
    out[:, :22] = pose[:, :22]
    out[:, SMPLH_LEFT_HAND], out[:, SMPLH_RIGHT_HAND] = pose[:, 22], pose[:, 23]
    return out.reshape(len(pose), 156)


def _frame_rate(t: np.ndarray) -> float:
    return float(1.0 / np.median(np.diff(t))) if len(t) > 1 else 60.0


def _amass(person, path: Path) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:  # np.savez on a path would append ".npz"
        np.savez(f, poses=smplh_poses(person.pose.astype(np.float64)), trans=person.trans.astype(np.float64),
                 betas=np.zeros(16), gender=np.array("neutral"), mocap_framerate=np.float64(_frame_rate(person.t)))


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

    local = aa_to_matrix(person.pose.astype(np.float64))  # (T, 24, 3, 3)
    local[:, 0] = Y_UP_TO_Z_UP.T @ local[:, 0]
    quats = matrix_to_quat(local)  # (T, 24, 4) w, x, y, z
    root = (person.trans + rest[0]) @ Y_UP_TO_Z_UP * BVH_UNIT  # (T, 3): the pelvis joint, y-up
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
    container = bvhio.BvhContainer(joints[0], len(person.t), 1.0 / _frame_rate(person.t))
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
