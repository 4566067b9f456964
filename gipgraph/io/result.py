"""Result files (`result.h5`, format version 1 of shared/FORMATS.md): write atomically, read, validate."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gipgraph.io.atomic import atomic_path
from gipgraph.io.errors import FileFormatError, open_h5

FORMAT, VERSION = "gipgraph.result", 1


@dataclass
class PersonResult:
    """One person of a result (shapes as in shared/FORMATS.md)."""

    id: str
    t: np.ndarray  # (N,)
    pose: np.ndarray  # (N, 24, 3) axis-angle, world root orientation
    trans: np.ndarray  # (N, 3) world, shared frame
    sensors: np.ndarray  # (N, 6, 3)
    prior_trans: np.ndarray  # (N, 3) per-person estimate before fusion, starting at 0
    prior_sensors: np.ndarray  # (N, 6, 3)
    trans_cov: np.ndarray | None = None  # (N, 3, 3)

    def cut(self, frames: np.ndarray) -> "PersonResult":
        """The person on these of their frames only (a mask or indices)."""
        return dataclasses.replace(self, **{f.name: getattr(self, f.name)[frames] for f in dataclasses.fields(self)
                                            if f.name != "id" and getattr(self, f.name) is not None})


@dataclass
class Result:
    """A solved session: per person the trajectory in the shared frame, and how it was made
    (method, prior, the resolved solver config as TOML, the session's SHA-256, timings)."""

    people: list[PersonResult]
    method: str
    prior: str
    config: str = ""
    session_sha256: str = ""
    timings: dict = field(default_factory=dict)


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _check_person(path, p: PersonResult) -> None:
    n = len(p.t)
    shapes = {"t": (n,), "pose": (n, 24, 3), "trans": (n, 3), "sensors": (n, 6, 3),
              "prior/trans": (n, 3), "prior/sensors": (n, 6, 3), "trans_cov": (n, 3, 3)}
    values = {"t": p.t, "pose": p.pose, "trans": p.trans, "sensors": p.sensors,
              "prior/trans": p.prior_trans, "prior/sensors": p.prior_sensors, "trans_cov": p.trans_cov}
    for name, x in values.items():
        if x is None:
            continue
        x = np.asarray(x)
        if x.shape != shapes[name]:
            raise FileFormatError(path, f"/people/{p.id}/{name}", f"shape {x.shape}, expected {shapes[name]}")
        if not np.isfinite(x).all():
            raise FileFormatError(path, f"/people/{p.id}/{name}", "NaN or inf")


def write_result(result: Result, path: str | Path) -> None:
    """Write `result` to `path` (shared/FORMATS.md) through a temporary file: an existing file
    is replaced only once the new one is complete."""
    import h5py

    for p in result.people:
        _check_person(path, p)
    with atomic_path(path) as tmp, h5py.File(tmp, "w", track_order=True) as f:
        f.attrs.update({"format": FORMAT, "version": VERSION, "method": result.method,
                        "prior": result.prior, "config": result.config,
                        "session_sha256": result.session_sha256, "timings": json.dumps(result.timings)})
        people = f.create_group("people", track_order=True)
        for p in result.people:
            g = people.create_group(p.id)
            g["t"] = np.asarray(p.t, np.float64)
            for k in ("pose", "trans", "sensors"):
                g[k] = np.asarray(getattr(p, k), np.float32)
            if p.trans_cov is not None:
                g["trans_cov"] = np.asarray(p.trans_cov, np.float32)
            g["prior/trans"] = np.asarray(p.prior_trans, np.float32)
            g["prior/sensors"] = np.asarray(p.prior_sensors, np.float32)


def read_result(path: str | Path) -> Result:
    """Read and validate a result file; errors name the file and field (FileFormatError)."""
    with open_h5(path, FORMAT, VERSION) as f:
        if "people" not in f or not len(f["people"]):
            raise FileFormatError(path, "/people", "missing or empty")
        people = []
        for pid in f["people"]:
            g = f["people"][pid]
            need = [k for k in ("t", "pose", "trans", "sensors", "prior/trans", "prior/sensors") if k not in g]
            if need:
                raise FileFormatError(path, f"/people/{pid}/{need[0]}", "missing")
            people.append(PersonResult(pid, g["t"][()], g["pose"][()], g["trans"][()], g["sensors"][()],
                                       g["prior/trans"][()], g["prior/sensors"][()],
                                       g["trans_cov"][()] if "trans_cov" in g else None))
        timings = json.loads(f.attrs.get("timings", "{}"))
        res = Result(people, str(f.attrs.get("method", "")), str(f.attrs.get("prior", "")),
                     str(f.attrs.get("config", "")), str(f.attrs.get("session_sha256", "")), timings)
    for p in res.people:
        _check_person(path, p)
    return res
