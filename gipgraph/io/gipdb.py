"""`gipgraph import gipdb`: the GIP-DB release (the paper's real two-person capture) -> sessions.

The layout, as the paper's public loader reads it (shared/FORMATS.md): per split `<split>.pt`
under `person1/` and `person2/` (or under `<split>/person{1,2}/`), each holding per sequence
`acc` (N, 6, 3) free acceleration, `ori` (N, 6, 3, 3) sensor to world, `pose` (N, 72) or (N, 24, 3)
SMPL axis-angle, `tran` (N, 3), `vuwb` (N, 6, 6) same-person distances; stored either as a list
of per-sequence dicts or as a dict of per-sequence lists. `vuwb_2human12.pt` beside them holds
per sequence (N, 12, 12) distances over both people's sensors (person 1's six first; 0 = no
measurement). Sensors in the order lwrist, rwrist, lknee, rknee, head, pelvis (ours); y-up; 60 Hz.

Each sequence becomes one session with truth: z-up (a +90 degree turn Y about x), rotation
matrices as quaternions, every nonzero upper-triangle entry of the 12x12 matrix one range row at
its frame's time. SMPL's root joint J0 is not at its translation's origin, so turning the world
turns the root orientation (Y R0, as AMASS stores it) and moves the translation by more than Y:
trans' = Y trans + (Y - I) J0, J0 the body model's mean-shape root joint. The person's own 6x6 matrices are the same ranges as the 12x12's diagonal
blocks and are not read twice.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gipgraph.constants import SENSOR_NAMES
from gipgraph.io.errors import FileFormatError, check_finite, check_shape
from gipgraph.rotations import Y_UP_TO_Z_UP

FPS = 60.0
KEYS = ("acc", "ori", "pose", "tran")


def _load(path: Path):
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is one line naming it
        raise FileFormatError(path, "/", f"cannot read as a torch file ({type(exc).__name__})") from None


def _sequences(data, path: Path) -> list[dict]:
    """Per-sequence dicts from either stored form (list of dicts, or dict of lists)."""
    if isinstance(data, dict):
        missing = [k for k in KEYS if k not in data]
        if missing:
            raise FileFormatError(path, missing[0], "missing")
        n = len(data["pose"])
        if any(len(data[k]) != n for k in KEYS):
            raise FileFormatError(path, "pose", "the keys hold different numbers of sequences")
        return [{k: data[k][i] for k in KEYS} for i in range(n)]
    if isinstance(data, (list, tuple)) and all(isinstance(s, dict) for s in data):
        for i, s in enumerate(data):
            for k in KEYS:
                if k not in s:
                    raise FileFormatError(path, f"[{i}].{k}", "missing")
        return list(data)
    raise FileFormatError(path, "/", "expected a list of per-sequence dicts or a dict of per-sequence lists")


def _array(x, path: Path, field: str, shape: tuple) -> np.ndarray:
    a = np.asarray(x.numpy() if hasattr(x, "numpy") else x, dtype=np.float64)
    check_shape(path, field, a, shape)
    check_finite(path, field, a)
    return a


def _person(seq: dict, i: int, path: Path, pid: str, root_joint: np.ndarray):
    from scipy.spatial.transform import Rotation

    from gipgraph.io.session import PersonData, Truth
    from gipgraph.rotations import matrix_to_quat

    acc = _array(seq["acc"], path, f"[{i}].acc", (None, 6, 3))
    n = len(acc)
    ori = _array(seq["ori"], path, f"[{i}].ori", (n, 6, 3, 3))
    pose = _array(seq["pose"], path, f"[{i}].pose", (n, None)).reshape(n, -1)
    if pose.shape[1] != 72:
        raise FileFormatError(path, f"[{i}].pose", f"shape {pose.shape}, expected (N, 72) or (N, 24, 3)")
    tran = _array(seq["tran"], path, f"[{i}].tran", (n, 3))
    t = np.arange(n) / FPS
    pose = pose.reshape(n, 24, 3).copy()
    root = Rotation.from_rotvec(pose[:, 0]).as_matrix()
    pose[:, 0] = Rotation.from_matrix(Y_UP_TO_Z_UP @ root).as_rotvec()
    trans = tran @ Y_UP_TO_Z_UP.T + (Y_UP_TO_Z_UP - np.eye(3)) @ root_joint
    truth = Truth(t.copy(), pose, trans, np.zeros(10))
    return PersonData(pid, t, matrix_to_quat(Y_UP_TO_Z_UP @ ori), acc @ Y_UP_TO_Z_UP.T, truth)


def _ranges(matrix, i: int, path: Path, n: int):
    d = _array(matrix, path, f"[{i}]", (None, 12, 12))[:n]
    if len(d) < n:
        raise FileFormatError(path, f"[{i}]", f"{len(d)} frames, the people have {n}")
    frame, a, b = np.nonzero(np.triu(d, k=1) > 0)
    return frame / FPS, a.astype(np.int32), b.astype(np.int32), d[frame, a, b].astype(np.float32)


def _split_files(folder: Path, split: str) -> tuple[Path, Path, Path]:
    for base in (folder, folder / split):
        files = (base / "person1" / f"{split}.pt", base / "person2" / f"{split}.pt", base / "vuwb_2human12.pt")
        if all(f.is_file() for f in files):
            return files
    raise FileFormatError(folder, f"person1/{split}.pt", "not found (nor under its split folder), "
                          "with person2/ and vuwb_2human12.pt beside it")


def import_gipdb(folder: str | Path, out_dir: str | Path, split: str = "test", body=None) -> list[Path]:
    """Write one session file per sequence of `split` to out_dir (`<split>_<index>.h5`); body: the
    body model whose root joint moves the translations (default: load_body_model())."""
    from gipgraph.body import load_body_model
    from gipgraph.io.session import Session, UwbTable, write_session

    root_joint = (body or load_body_model()).rest_joints()[0]
    folder, out_dir = Path(folder), Path(out_dir)
    p1_path, p2_path, uwb_path = _split_files(folder, split)
    p1, p2 = _sequences(_load(p1_path), p1_path), _sequences(_load(p2_path), p2_path)
    uwb = _load(uwb_path)
    if not isinstance(uwb, (list, tuple)):
        raise FileFormatError(uwb_path, "/", "expected a list of per-sequence (N, 12, 12) matrices")
    if not len(p1) == len(p2) == len(uwb):
        raise FileFormatError(uwb_path, "/", f"{len(uwb)} sequences; person1 has {len(p1)}, person2 {len(p2)}")
    sensors = [f"{pid}/{name}" for pid in ("person1", "person2") for name in SENSOR_NAMES]
    written = []
    for i, (s1, s2, m) in enumerate(zip(p1, p2, uwb)):
        a = _person(s1, i, p1_path, "person1", root_joint)
        b = _person(s2, i, p2_path, "person2", root_joint)
        if len(a.t) != len(b.t):
            raise FileFormatError(p2_path, f"[{i}].acc", f"{len(b.t)} frames, person1 has {len(a.t)}")
        path = out_dir / f"{split}_{i:03d}.h5"
        write_session(Session([a, b], UwbTable(*_ranges(m, i, uwb_path, len(a.t)), sensors)), path)
        written.append(path)
    return written
