"""The one owner of (person, keyframe, variable kind) -> gtsam Key.

Roots are r[p, k], sensor points s[p, k, j] (j in the sensor column order), each root's
velocity bias v[p, k] (where the graph has that state), fixed anchors a[i].
Nothing else in the project builds raw integer keys.
"""

from __future__ import annotations

import gtsam
import numpy as np

_PERSON_SHIFT = 36  # keyframes < 2^33 (with 3 bits of sensor index below them)


def root(person: int, keyframe: int) -> int:
    return gtsam.symbol("r", (person << _PERSON_SHIFT) | keyframe)


def velocity_bias(person: int, keyframe: int) -> int:
    return gtsam.symbol("v", (person << _PERSON_SHIFT) | keyframe)


def sensor(person: int, keyframe: int, j: int) -> int:
    return gtsam.symbol("s", (person << _PERSON_SHIFT) | (keyframe << 3) | j)


def sensor_array(person: np.ndarray, keyframe: np.ndarray, j: np.ndarray) -> list[int]:
    """Vectorised `sensor`: gtsam's Symbol packs (chr << 56) | index into one 64-bit key."""
    idx = (person.astype(np.uint64) << np.uint64(_PERSON_SHIFT)) | (keyframe.astype(np.uint64) << np.uint64(3)) | j.astype(np.uint64)
    return ((np.uint64(ord("s")) << np.uint64(56)) | idx).tolist()


def points_at(values: gtsam.Values, key_list) -> np.ndarray:
    """(M, 3) the Point3 of each key in `values` (every value a Point3, as in every graph here),
    read at once: gtsam keeps the keys sorted."""
    order = np.array(values.keys(), dtype=np.uint64)
    points = gtsam.utilities.extractPoint3(values)
    if len(points) != len(order):
        raise ValueError("points_at reads Values that hold Point3 only")
    return points[np.searchsorted(order, np.asarray(key_list, dtype=np.uint64))]


def floor() -> int:
    """The shared floor (its height: factors/floor.py)."""
    return gtsam.symbol("f", 0)


def anchor(index: int) -> int:
    return gtsam.symbol("a", index)


def keyframe_of(key: int) -> int | None:
    """The keyframe a root, velocity-bias or sensor key belongs to; None for the floor and anchors."""
    s = gtsam.Symbol(key)
    rest = s.index() & ((1 << _PERSON_SHIFT) - 1)
    ch = chr(s.chr())
    return rest if ch in "rv" else rest >> 3 if ch == "s" else None


def describe(key: int) -> str:
    """Human-readable name of a key, for error messages."""
    s = gtsam.Symbol(key)
    idx, ch = s.index(), chr(s.chr())
    p, rest = idx >> _PERSON_SHIFT, idx & ((1 << _PERSON_SHIFT) - 1)
    if ch == "r":
        return f"root[person {p}, keyframe {rest}]"
    if ch == "v":
        return f"velocity bias[person {p}, keyframe {rest}]"
    if ch == "s":
        return f"sensor[person {p}, keyframe {rest >> 3}, {rest & 7}]"
    if ch == "f":
        return "floor"
    return f"anchor[{idx}]"
