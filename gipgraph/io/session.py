"""Session files (`session.h5`, format version 1 of shared/FORMATS.md): read, validate, write.

Every check raises FileFormatError naming the file and the HDF5 field; `write_session`
validates first and writes atomically, so a bad session never replaces a good file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gipgraph.constants import ANCHOR, SENSOR_NAMES, UNTRACKED
from gipgraph.geometry import off_unit
from gipgraph.io.atomic import atomic_path
from gipgraph.io.errors import FileFormatError, check_finite, check_shape, open_h5

FORMAT, VERSION = "gipgraph.session", 1


@dataclass
class Truth:
    t: np.ndarray  # (M,) float64
    pose: np.ndarray  # (M, 24, 3)
    trans: np.ndarray  # (M, 3)
    betas: np.ndarray  # (10,)


@dataclass
class PersonData:
    id: str
    t: np.ndarray  # (N,) float64
    ori: np.ndarray  # (N, 6, 4) quaternions (w, x, y, z), sensor to world
    acc: np.ndarray  # (N, 6, 3) free acceleration, world, m/s^2
    truth: Truth | None = None


@dataclass
class UwbTable:
    t: np.ndarray  # (K,) float64
    a: np.ndarray  # (K,) int32 into sensors
    b: np.ndarray  # (K,) int32
    d: np.ndarray  # (K,) float32 metres
    sensors: list[str] = field(default_factory=list)  # "<person id>/<sensor>" or "anchor/<name>"


@dataclass(frozen=True)
class UwbColumns:
    """What each /uwb/sensors column is, resolved by name (the table may list its columns in
    any order and interleave anchors): the one place that maps a column to its owner."""

    owner: np.ndarray  # (G,) int: index into the tracked ids, ANCHOR or UNTRACKED
    index: np.ndarray  # (G,) int: sensor column (SENSOR_NAMES order), or anchor index (/anchors order)

    def rows(self, uwb: "UwbTable") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(owner a, index a, owner b, index b), one entry per range row."""
        return self.owner[uwb.a], self.index[uwb.a], self.owner[uwb.b], self.index[uwb.b]


@dataclass
class Session:
    people: list[PersonData]
    uwb: UwbTable
    anchors: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (3,) world position

    def person(self, pid: str) -> PersonData:
        for p in self.people:
            if p.id == pid:
                return p
        raise KeyError(pid)

    @property
    def ids(self) -> list[str]:
        return [p.id for p in self.people]

    def columns(self, ids: list[str] | None = None) -> UwbColumns:
        """Owner and index of every /uwb/sensors column; owners index `ids` (default: all people)."""
        ids = self.ids if ids is None else list(ids)
        anchors = list(self.anchors)
        owner = np.full(len(self.uwb.sensors), UNTRACKED, dtype=np.int64)
        index = np.zeros(len(self.uwb.sensors), dtype=np.int64)
        for i, name in enumerate(self.uwb.sensors):
            who, _, what = name.partition("/")
            if who == "anchor" and what in anchors:
                owner[i], index[i] = ANCHOR, anchors.index(what)
            elif who in ids and what in SENSOR_NAMES:
                owner[i], index[i] = ids.index(who), SENSOR_NAMES.index(what)
        return UwbColumns(owner, index)

    def own_ranges(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Every person's same-person ranges, in people order: (t, sensor a, sensor b, d (float64))."""
        oa, ja, ob, jb = self.columns().rows(self.uwb)
        same = np.flatnonzero((oa == ob) & (oa >= 0))  # one pass over the table, then the short list
        out = []
        for k in range(len(self.people)):
            m = same[oa[same] == k]
            out.append((self.uwb.t[m], ja[m], jb[m], self.uwb.d[m].astype(np.float64)))
        return out


# --- validation --------------------------------------------------------------------------

def _increasing(path, name: str, t: np.ndarray, strict: bool) -> None:
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0 if strict else dt < 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "duplicated" if dt[bad[0]] == 0 else "unsorted"
        raise FileFormatError(path, name, f"{what} time at row {i} ({t[i - 1]} then {t[i]})")


def _validate_truth(path, base: str, truth: Truth) -> None:
    m = len(truth.t)
    for name, x, shape in (("t", truth.t, (m,)), ("pose", truth.pose, (m, 24, 3)),
                           ("trans", truth.trans, (m, 3)), ("betas", truth.betas, (10,))):
        check_shape(path, f"{base}/truth/{name}", x, shape)
        check_finite(path, f"{base}/truth/{name}", x)
    _increasing(path, f"{base}/truth/t", truth.t, strict=True)


def _validate_person(path, p: PersonData) -> None:
    base = f"/people/{p.id}"
    n = len(p.t)
    if n < 2:
        raise FileFormatError(path, f"{base}/imu/t", f"needs at least 2 samples, has {n}")
    for name, x, shape in (("t", p.t, (n,)), ("ori", p.ori, (n, 6, 4)), ("acc", p.acc, (n, 6, 3))):
        check_shape(path, f"{base}/imu/{name}", x, shape)
        check_finite(path, f"{base}/imu/{name}", x)
    _increasing(path, f"{base}/imu/t", p.t, strict=True)
    off = off_unit(p.ori)
    if off.any():
        row = int(np.argwhere(off)[0][0])
        raise FileFormatError(path, f"{base}/imu/ori", f"quaternion at row {row} is not unit length")
    if p.truth is not None:
        _validate_truth(path, base, p.truth)


def _validate_sensors(path, session: Session) -> None:
    ids = set(session.ids)
    for i, name in enumerate(session.uwb.sensors):
        owner, _, sensor = name.partition("/")
        if owner == "anchor":
            if sensor not in session.anchors:
                raise FileFormatError(path, "/uwb/sensors", f"row {i}: {name!r} names an anchor not in /anchors")
        elif owner not in ids:
            raise FileFormatError(path, "/uwb/sensors", f"row {i}: {name!r} names unknown person {owner!r}")
        elif sensor not in SENSOR_NAMES:
            raise FileFormatError(path, "/uwb/sensors", f"row {i}: {name!r} has unknown sensor name {sensor!r}")
    if len(set(session.uwb.sensors)) != len(session.uwb.sensors):
        raise FileFormatError(path, "/uwb/sensors", "names are not unique")


def _validate_uwb(path, session: Session) -> None:
    u = session.uwb
    k = len(u.t)
    for name, x in (("t", u.t), ("a", u.a), ("b", u.b), ("d", u.d)):
        check_shape(path, f"/uwb/{name}", x, (k,))
        check_finite(path, f"/uwb/{name}", x)
    for name, x in (("a", u.a), ("b", u.b)):
        if not np.issubdtype(x.dtype, np.integer):
            raise FileFormatError(path, f"/uwb/{name}", f"dtype {x.dtype} is not an integer type")
        bad = np.flatnonzero((x < 0) | (x >= len(u.sensors)))
        if bad.size:
            raise FileFormatError(path, f"/uwb/{name}", f"row {bad[0]}: index {x[bad[0]]} outside /uwb/sensors (size {len(u.sensors)})")
    same = np.flatnonzero(u.a == u.b)
    if same.size:
        raise FileFormatError(path, "/uwb/a", f"row {same[0]}: a == b ({u.a[same[0]]}); a range needs two sensors")
    neg = np.flatnonzero(u.d <= 0)
    if neg.size:
        raise FileFormatError(path, "/uwb/d", f"row {neg[0]}: distance {u.d[neg[0]]} is not > 0")
    _increasing(path, "/uwb/t", u.t, strict=False)
    _validate_sensors(path, session)


def validate_session(session: Session, path: object = "<session>") -> None:
    """Raise FileFormatError (naming `path` and the field) if the session breaks the format."""
    if not session.people:
        raise FileFormatError(path, "/people", "no people in the session")
    for p in session.people:
        if not p.id or "/" in p.id or p.id == "anchor":
            raise FileFormatError(path, "/people", f"person id {p.id!r} is not a usable name")
        _validate_person(path, p)
    for name, pos in session.anchors.items():
        check_shape(path, f"/anchors/pos[{name}]", np.asarray(pos), (3,))
        check_finite(path, f"/anchors/pos[{name}]", np.asarray(pos))
    _validate_uwb(path, session)


# --- reading -----------------------------------------------------------------------------

def _read(path, group, name: str, full: str) -> np.ndarray:
    if name not in group:
        raise FileFormatError(path, full, "missing")
    obj = group[name]
    if not hasattr(obj, "shape"):
        raise FileFormatError(path, full, "is a group, expected a dataset")
    return obj[()]


def _strings(x) -> list[str]:
    return [v.decode() if isinstance(v, bytes) else str(v) for v in np.atleast_1d(x)]


def read_session(path: str | Path) -> Session:
    """Read and validate a session file."""
    with open_h5(path, FORMAT, VERSION) as f:
        if "people" not in f:
            raise FileFormatError(path, "/people", "missing")
        people = [_read_person(path, f["people"][pid], pid) for pid in _ordered(f["people"])]
        if "uwb" not in f:
            raise FileFormatError(path, "/uwb", "missing")
        g = f["uwb"]
        uwb = UwbTable(*(_read(path, g, k, f"/uwb/{k}") for k in ("t", "a", "b", "d")),
                       sensors=_strings(_read(path, g, "sensors", "/uwb/sensors")))
        anchors = {}
        if "anchors" in f:
            names = _strings(_read(path, f["anchors"], "name", "/anchors/name"))
            pos = _read(path, f["anchors"], "pos", "/anchors/pos")
            check_shape(path, "/anchors/pos", pos, (len(names), 3))
            anchors = dict(zip(names, pos.astype(np.float64)))
    session = Session(people, uwb, anchors)
    validate_session(session, path)
    return session


def _ordered(group) -> list[str]:
    """Member names in creation order (h5py iterates so where the file tracks it, else by name)."""
    return list(group.keys())


def _read_person(path, g, pid: str) -> PersonData:
    base = f"/people/{pid}"
    sensors = _strings(g.attrs.get("sensors", []))
    if tuple(sensors) != SENSOR_NAMES:
        raise FileFormatError(path, f"{base} attrs sensors", f"is {sensors}, expected {list(SENSOR_NAMES)} in that order")
    if "imu" not in g:
        raise FileFormatError(path, f"{base}/imu", "missing")
    imu = g["imu"]
    t, ori, acc = (_read(path, imu, k, f"{base}/imu/{k}") for k in ("t", "ori", "acc"))
    truth = None
    if "truth" in g:
        tg = g["truth"]
        truth = Truth(*(_read(path, tg, k, f"{base}/truth/{k}") for k in ("t", "pose", "trans", "betas")))
    return PersonData(pid, t, ori, acc, truth)


# --- writing -----------------------------------------------------------------------------

def write_session(session: Session, path: str | Path) -> None:
    """Validate, then write atomically."""
    import h5py

    validate_session(session, path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w", track_order=True) as f:
        f.attrs["format"], f.attrs["version"] = FORMAT, VERSION
        people = f.create_group("people", track_order=True)
        for p in session.people:
            g = people.create_group(p.id)
            g.attrs["sensors"] = list(SENSOR_NAMES)
            imu = g.create_group("imu")
            imu["t"] = np.asarray(p.t, np.float64)
            imu["ori"] = np.asarray(p.ori, np.float32)
            imu["acc"] = np.asarray(p.acc, np.float32)
            if p.truth is not None:
                tg = g.create_group("truth")
                tg["t"] = np.asarray(p.truth.t, np.float64)
                for k in ("pose", "trans", "betas"):
                    tg[k] = np.asarray(getattr(p.truth, k), np.float32)
        u = f.create_group("uwb")
        u["t"], u["a"], u["b"] = np.asarray(session.uwb.t, np.float64), np.asarray(session.uwb.a, np.int32), np.asarray(session.uwb.b, np.int32)
        u["d"] = np.asarray(session.uwb.d, np.float32)
        u["sensors"] = np.array(session.uwb.sensors, dtype=h5py.string_dtype())
        if session.anchors:
            a = f.create_group("anchors")
            a["name"] = np.array(list(session.anchors), dtype=h5py.string_dtype())
            a["pos"] = np.array(list(session.anchors.values()), np.float32)
