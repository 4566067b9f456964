"""Sensors that die during a recording: found in the session and kept away from the priors.

A sensor unit that stops (a flat battery, a loose connector, a unit out of radio reach of its
host) leaves its IMU columns holding the last reading, or reading still, while its radio falls
silent. Its person's other sensors carry on. A live IMU never repeats its quaternion to the bit
frame after frame, and a live radio ranges several times a second, so both together over
`min_s` are a dead unit (`dead_spans`); either alone is not (a still sensor under a noise-free
simulation, a burst of lost ranges).

What `without_dead` does with one:
- **The pelvis.** The network reads every other sensor in the pelvis sensor's frame and the IMU
  root motion is the pelvis's, so without it the prior knows nothing of the person. Their frames
  in that span are dropped: the person is dark to the priors there (`problem.blind_steps`), and
  the ranges of their live sensors still place them.
- **A wrist or a knee.** Its orientation is held where it was against the pelvis sensor when it
  died (the limb is taken to keep its pose on the body: a frozen orientation in the world would
  twist it as the person turns), and its free acceleration is the pelvis sensor's.
- **The head** is left as it reads. Held on the pelvis it did worse than frozen on 3 of 4
  development seeds (19.43 against 17.38 cm: README "A sensor that dies").
Its ranges need nothing: a silent radio has none.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from gipgraph.constants import SENSOR_NAMES
from gipgraph.errors import SessionError
from gipgraph.geometry import true_runs

PELVIS, HEAD = SENSOR_NAMES.index("pelvis"), SENSOR_NAMES.index("head")


@dataclass(frozen=True)
class DeadSpan:
    """Frames first .. last (inclusive) of one person's sensor during which it was dead."""

    person: str
    sensor: int  # SENSOR_NAMES index
    first: int
    last: int

    @property
    def remedy(self) -> str:
        """What `without_dead` does with it (module docstring): "drop" its person's frames (the
        pelvis), "keep" it as it reads (the head) or "hold" it on the pelvis sensor."""
        return {PELVIS: "drop", HEAD: "keep"}.get(self.sensor, "hold")


def dead_spans(session, min_s: float) -> list[DeadSpan]:
    """Every span of at least min_s seconds in which a sensor's IMU repeats its last reading with
    zero free acceleration (frame after frame, to the bit) and no range row touches its radio."""
    if min_s <= 0:
        return []
    columns = session.columns()
    ends = np.concatenate([session.uwb.a, session.uwb.b])
    times = np.concatenate([session.uwb.t, session.uwb.t])
    out = []
    for p, person in enumerate(session.people):
        if len(person.t) < 2:
            continue
        for j in range(len(SENSOR_NAMES)):
            same = np.all(person.ori[1:, j] == person.ori[:-1, j], axis=1) & np.all(person.acc[1:, j] == 0.0, axis=1)
            frozen = np.concatenate([[False], same])  # frame n repeats frame n - 1
            # each run from the reading it repeats to its last frame
            long = [(a, b - 1) for a, b in true_runs(frozen) if person.t[b - 1] - person.t[a - 1] >= min_s]
            if not long:
                continue
            heard = np.sort(times[np.isin(ends, np.flatnonzero((columns.owner == p) & (columns.index == j)))])
            for first, last in long:
                t0, t1 = person.t[first - 1], person.t[last]
                if np.searchsorted(heard, t1, side="right") - np.searchsorted(heard, t0, side="left") == 0:
                    out.append(DeadSpan(person.id, j, first, last))
    return out


def _held(ori: np.ndarray, acc: np.ndarray, span: DeadSpan) -> tuple[np.ndarray, np.ndarray]:
    """The person's ori (N, 6, 4) and acc (N, 6, 3) with the dead sensor held against the pelvis
    sensor from the frame before the span."""
    from gipgraph.rotations import matrix_to_quat, quat_to_matrix

    ori, acc = ori.copy(), acc.copy()
    rows = slice(span.first, span.last + 1)
    ref = span.first - 1
    pelvis = quat_to_matrix(ori[:, PELVIS].astype(np.float64))
    grip = pelvis[ref].T @ quat_to_matrix(ori[ref, span.sensor].astype(np.float64))
    ori[rows, span.sensor] = matrix_to_quat(pelvis[rows] @ grip).astype(ori.dtype)
    acc[rows, span.sensor] = acc[rows, PELVIS]
    return ori, acc


def without_dead(session, spans: list[DeadSpan]):
    """A shallow copy of the session with each dead span dealt with (module docstring); the
    people without one keep their arrays. SessionError where a dead pelvis leaves its person
    under two frames."""
    if not spans:
        return session
    people = []
    for person in session.people:
        mine = [s for s in spans if s.person == person.id]
        keep = np.ones(len(person.t), dtype=bool)
        ori, acc = person.ori, person.acc
        for span in mine:
            if span.remedy == "drop":
                keep[span.first:span.last + 1] = False
            elif span.remedy == "hold":
                ori, acc = _held(ori, acc, span)
        if not keep.all() and keep.sum() < 2:
            raise SessionError(f"/people/{person.id}/ori", "its pelvis sensor is dead all through the recording "
                               "(it repeats one reading and its radio is silent)")
        if mine:
            person = dataclasses.replace(person, t=person.t[keep], ori=ori[keep], acc=acc[keep])
        people.append(person)
    return dataclasses.replace(session, people=people)
