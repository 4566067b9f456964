"""Exports of a result for the field's tools (shared/FORMATS.md), one file per person.

- `amass`: `<id>.npz` in AMASS's SMPL-H layout, for aitviewer, Blender's SMPL add-on and
  `gipgraph simulate --motion`: `poses` (T, 156) with the body joints 0-21 at 0:66 and SMPL's
  hand joints 22 / 23 at 66:69 / 111:114 (the first finger joint of each hand, as TransPose and
  DIP map them; the other finger joints zero), `trans` (T, 3), `betas` (16,), `gender`, and
  `mocap_framerate`. gipgraph estimates no body shape: `betas` are zero, the mean shape.
- `tum`: `<id>.txt`, one line `t x y z qx qy qz qw` per frame (the root's world position and
  orientation), the trajectory format evo reads.
Files are written beside their target and renamed into place (io/atomic.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gipgraph.io.atomic import atomic_path

FORMATS = ("amass", "tum")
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


def export_result(result, fmt: str, out_dir: str | Path) -> list[Path]:
    """Write every person of a `Result` to out_dir in `fmt` (amass | tum); returns the paths."""
    if fmt not in FORMATS:
        raise ValueError(f"export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    out_dir = Path(out_dir)
    write, suffix = (_amass, ".npz") if fmt == "amass" else (_tum, ".txt")
    paths = []
    for person in result.people:
        if Path(person.id).name != person.id or person.id in ("", ".", ".."):
            raise ValueError(f"person id {person.id!r} cannot name a file")
        path = out_dir / f"{person.id}{suffix}"
        write(person, path)
        paths.append(path)
    return paths
