"""Faults a real session has and a clean simulation does not, applied to a simulated session.

`gipgraph simulate --fault SPEC` (repeatable), SPEC one of:
- `dark:P:T0:T1`: person P (index from 0, or id) sends nothing from T0 to T1 seconds: no IMU
  frames and no ranges touching them (walked out of range, an app restarted).
- `uwb:T0:T1`: a burst of lost ranges: no range row of anybody from T0 to T1.
- `dead:P:SENSOR:T0:T1`: one sensor of person P (a name of SENSOR_NAMES, or its index) dies
  from T0 to T1: its IMU reads as if it lay still (orientation frozen at T0, zero free
  acceleration) and its radio is silent (no range row touching it); the others carry on.
- A person who leaves for good is `dark:P:T0:T1` with T1 past the end.
The truth is kept whole, so the result can be scored over the fault.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class FaultSpecError(ValueError):
    """A --fault that cannot be read or names nobody; the message names the spec."""


@dataclass(frozen=True)
class Fault:
    kind: str  # "dark" | "uwb" | "dead"
    t0: float
    t1: float
    person: str | None = None  # dark, dead: an index ("0") or an id
    sensor: int | None = None  # dead: index into SENSOR_NAMES


def parse_fault(spec: str) -> Fault:
    """`dark:P:T0:T1`, `uwb:T0:T1` or `dead:P:SENSOR:T0:T1` -> Fault; FaultSpecError naming the
    spec otherwise."""
    from gipgraph.constants import SENSOR_NAMES

    parts = spec.split(":")
    try:
        if parts[0] == "dark" and len(parts) == 4:
            fault = Fault("dark", float(parts[2]), float(parts[3]), parts[1])
        elif parts[0] == "uwb" and len(parts) == 3:
            fault = Fault("uwb", float(parts[1]), float(parts[2]))
        elif parts[0] == "dead" and len(parts) == 5:
            name = parts[2]
            sensor = SENSOR_NAMES.index(name) if name in SENSOR_NAMES else int(name)
            if not 0 <= sensor < len(SENSOR_NAMES):
                raise ValueError
            fault = Fault("dead", float(parts[3]), float(parts[4]), parts[1], sensor)
        else:
            raise ValueError
    except ValueError:
        raise FaultSpecError(f"--fault {spec!r}: expected dark:PERSON:T0:T1, uwb:T0:T1 or dead:PERSON:SENSOR:T0:T1 "
                             f"(seconds; SENSOR one of {', '.join(SENSOR_NAMES)} or 0-5)") from None
    if not fault.t0 < fault.t1:
        raise FaultSpecError(f"--fault {spec!r}: T0 must be before T1")
    return fault


def _person_index(session, who: str) -> int:
    ids = [p.id for p in session.people]
    if who in ids:
        return ids.index(who)
    if who.isdigit() and int(who) < len(ids):
        return int(who)
    raise FaultSpecError(f"--fault: person {who!r}: no such person (ids {', '.join(ids)}, or 0..{len(ids) - 1})")


def apply_faults(session, faults: list[Fault]):
    """The session (changed in place and returned) with each fault applied."""
    u = session.uwb
    columns = session.columns()  # the person and sensor of each /uwb/sensors column
    owner = columns.owner
    for fault in faults:
        cut = (u.t >= fault.t0) & (u.t <= fault.t1)
        if fault.kind == "dark":
            k = _person_index(session, fault.person)
            person = session.people[k]
            keep = (person.t < fault.t0) | (person.t > fault.t1)
            person.t, person.ori, person.acc = person.t[keep], person.ori[keep], person.acc[keep]
            cut &= (owner[u.a] == k) | (owner[u.b] == k)
        elif fault.kind == "dead":
            k, j = _person_index(session, fault.person), fault.sensor
            person = session.people[k]
            frames = np.flatnonzero((person.t >= fault.t0) & (person.t <= fault.t1))
            if len(frames):
                person.ori[frames, j] = person.ori[frames[0], j]
                person.acc[frames, j] = 0.0
            mine = (owner == k) & (columns.index == j)  # this sensor's column(s)
            cut &= mine[u.a] | mine[u.b]
        for f in ("t", "a", "b", "d"):
            setattr(u, f, getattr(u, f)[~cut])
    return session
