"""`gipgraph import dip`: DIP-IMU-style recordings (real IMUs, SMPL truth, no UWB) -> one session.

The layout, as the field's public preprocessing reads it: one pickle per sequence (written by
Python 2: latin-1 strings) holding `imu_ori` (N, 17, 3, 3) sensor to world, `imu_acc` (N, 17, 3)
free acceleration in m/s^2, and `gt` (N, 72) SMPL axis-angle poses; y-up, 60 Hz. Of the 17
sensors, 7, 8, 11, 12, 0 and 2 are ours (lwrist, rwrist, lknee, rknee, head, pelvis). Dropped
samples are NaN; each is filled with its sensor's last valid sample (the first ones with the
first valid sample), as that preprocessing does.

Each sequence becomes one session (shared/FORMATS.md: `import dip PATH -o OUTDIR`), its person
p1; with `people` N > 1, each run of N sequences (in the sorted order they are found) becomes one
session of N people (p1 ... pN, cut to the shortest), and a last run shorter than N is left out.
Rotations are turned to our z-up world as `import gipdb` turns GIP-DB (Y R, accelerations Y a,
root Y R0). DIP carries no root translation, so the truth keeps every person's pelvis where
`places` puts it (default: 2 m apart along x), at the height that puts the first frame's lowest
joint on the floor; the IMU data are the recording's own. The UWB ranges, which DIP does not
have, are synthesised from that truth with the chosen noise preset (seed + the session's index):
the ranges are simulated, the IMUs are real.

The pickles are read with an unpickler that builds numpy arrays and plain containers only, so a
file cannot run code.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from gipgraph.io.errors import FileFormatError, check_finite, check_shape
from gipgraph.rotations import Y_UP_TO_Z_UP

FPS = 60.0
DIP_SENSORS = (7, 8, 11, 12, 0, 2)  # of DIP's 17: lwrist, rwrist, lknee, rknee, head, pelvis
SPACING_M = 2.0
_ALLOWED = {("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
            ("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "scalar"),
            ("numpy._core.multiarray", "scalar"), ("builtins", "dict"), ("builtins", "list"),
            ("collections", "OrderedDict"), ("_codecs", "encode")}  # encode: bytes in protocol 2 from Python 3


class _ArraysOnly(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) not in _ALLOWED:
            raise pickle.UnpicklingError(f"{module}.{name} is not an array or a plain container")
        return super().find_class(module, name)


def _load(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            data = _ArraysOnly(f, encoding="latin1").load()
    except Exception as exc:  # noqa: BLE001 - any unreadable file is one line naming it
        raise FileFormatError(path, "/", f"cannot read as a DIP-IMU pickle ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise FileFormatError(path, "/", f"expected a dict, found {type(data).__name__}")
    for key in ("imu_ori", "imu_acc", "gt"):
        if key not in data:
            raise FileFormatError(path, key, "missing")
    return data


def _filled(x: np.ndarray, path: Path, field: str) -> np.ndarray:
    """Each sensor's NaN frames take its last valid frame (leading ones its first valid frame)."""
    bad = ~np.isfinite(x).reshape(len(x), x.shape[1], -1).all(axis=2)  # (N, S)
    if not bad.any():
        return x
    out = x.copy()
    for s in np.flatnonzero(bad.any(axis=0)):
        good = np.flatnonzero(~bad[:, s])
        if not len(good):
            raise FileFormatError(path, field, f"sensor {s} holds no valid frame")
        last = np.maximum.accumulate(np.where(bad[:, s], -1, np.arange(len(x))))
        out[:, s] = x[np.where(last < 0, good[0], last), s]
    return out


def _array(data: dict, key: str, path: Path, shape: tuple) -> np.ndarray:
    a = np.asarray(data[key], dtype=np.float64)
    check_shape(path, key, a, shape)
    return a


def read_dip(path: str | Path):
    """(ori (N, 6, 3, 3), acc (N, 6, 3), pose (N, 24, 3)) of one DIP-IMU pickle, in our z-up world."""
    from gipgraph.rotations import aa_to_matrix, matrix_to_aa

    path = Path(path)
    data = _load(path)
    ori = _array(data, "imu_ori", path, (None, 17, 3, 3))
    n = len(ori)
    acc = _array(data, "imu_acc", path, (n, 17, 3))
    pose = _array(data, "gt", path, (n, 72)).reshape(n, 24, 3)
    check_finite(path, "gt", pose)
    ori = _filled(ori[:, DIP_SENSORS], path, "imu_ori")
    acc = _filled(acc[:, DIP_SENSORS], path, "imu_acc")
    pose = pose.copy()
    pose[:, 0] = matrix_to_aa(Y_UP_TO_Z_UP @ aa_to_matrix(pose[:, 0]))
    return Y_UP_TO_Z_UP @ ori, acc @ Y_UP_TO_Z_UP.T, pose


def find_recordings(paths: list[str | Path]) -> list[Path]:
    """The pickles named, and those under the folders named (recursively), each folder's sorted."""
    found = []
    for p in map(Path, paths):
        if p.is_dir():
            found.extend(sorted(p.rglob("*.pkl")))
        elif p.is_file():
            found.append(p)
        else:
            raise FileFormatError(p, "/", "no such file or folder")
    if not found:
        raise FileFormatError(paths[0], "/", "holds no .pkl recording")
    return found


def dip_session(paths: list[Path], noise, seed: int, places: list[tuple[float, float, float]], body):
    """One session of the recordings `paths` (a person each), ranges synthesised under `noise`."""
    from gipgraph.io.session import PersonData, Truth
    from gipgraph.motion.augment import place
    from gipgraph.motion.types import Motion
    from gipgraph.rotations import matrix_to_quat, rot_z
    from gipgraph.synth.simulate import with_ranges

    recordings = [read_dip(p) for p in paths]
    n = min(len(r[0]) for r in recordings)
    t = np.arange(n) / FPS
    rest = body.rest_joints()
    people, points, joints = [], [], []
    for k, ((ori, acc, pose), (x, y, yaw)) in enumerate(zip(recordings, places)):
        trans = np.zeros((n, 3)) + (Y_UP_TO_Z_UP - np.eye(3)) @ rest[0]  # the y-up origin, turned
        trans[:, 2] -= body.joints_np(pose[:1], trans[:1])[0, :, 2].min()  # first frame's lowest joint on the floor
        motion = place(Motion(pose[:n], trans, np.zeros(10), FPS), x, y, yaw, rest[0])
        turn = rot_z(np.array(np.radians(yaw)))
        truth = Truth(t.copy(), motion.pose, motion.trans, motion.betas)
        people.append(PersonData(f"p{k + 1}", t.copy(), matrix_to_quat(turn @ ori[:n]), acc[:n] @ turn.T, truth))
        state = body.forward_np(motion.pose, motion.trans, motion.betas, mesh=False)
        points.append(state.sensors)
        joints.append(state.joints)
    return with_ranges(people, points, joints, FPS, noise.uwb, np.random.default_rng(seed))[0]


def _name(path: Path, root: Path | None) -> str:
    rel = path.relative_to(root) if root is not None and path.is_relative_to(root) else Path(path.name)
    return "_".join(rel.with_suffix("").parts)


def import_dip(paths: list[str | Path], out_dir: str | Path, noise="gipdb", seed: int = 0, people: int = 1,
               places: list[tuple[float, float, float]] | None = None, body=None) -> list[Path]:
    """One session file per sequence found under `paths` (or per run of `people` sequences),
    named after its recordings (`s_01_01.h5`, `s_01_01+s_01_02.h5`); noise: a preset name or a
    NoiseModel; places: per person (x, y, yaw_deg). Returns the files written."""
    from gipgraph.body import load_body_model
    from gipgraph.io.session import write_session
    from gipgraph.synth import load_noise

    if people < 1:
        raise ValueError(f"people must be >= 1, got {people}")
    places = places or [(SPACING_M * k, 0.0, 0.0) for k in range(people)]
    if len(places) != people:
        raise ValueError(f"places: {len(places)} given for {people} people per session; give one per person")
    body = body or load_body_model()
    noise = load_noise(noise) if isinstance(noise, str) else noise
    found = find_recordings(paths)
    root = Path(paths[0]) if len(paths) == 1 and Path(paths[0]).is_dir() else None
    out_dir = Path(out_dir)
    written = []
    for index in range(len(found) // people):
        group = found[index * people:(index + 1) * people]
        path = out_dir / ("+".join(_name(p, root) for p in group) + ".h5")
        write_session(dip_session(group, noise, seed + index, places, body), path)
        written.append(path)
    return written
