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
  development seeds (19.43 against 17.38 cm: docs/pipeline.md, "A sensor that dies").
Its ranges need nothing: a silent radio has none.

Live (`net/live.LivePriors`), `DeadWatch` makes the same test as the frames come: a sensor is
dead from the frame that completes `min_s` of its run (the run's earlier frames have gone
through as they read), and the same remedies follow from there.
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
        """`remedy` of its sensor."""
        return remedy(self.sensor)


def remedy(sensor: int) -> str:
    """What is done with a dead sensor (module docstring): "drop" its person's frames (the
    pelvis), "keep" it as it reads (the head) or "hold" it on the pelvis sensor."""
    return {PELVIS: "drop", HEAD: "keep"}.get(sensor, "hold")


def repeats(ori_before: np.ndarray, ori: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """(..., 6) True where a sensor's frame repeats the frame before it as a dead unit does: the
    same quaternion to the bit and zero free acceleration (ori (..., 6, 4), acc (..., 6, 3))."""
    return np.all(ori == ori_before, axis=-1) & np.all(acc == 0.0, axis=-1)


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
        same = repeats(person.ori[:-1], person.ori[1:], person.acc[1:])
        for j in range(len(SENSOR_NAMES)):
            frozen = np.concatenate([[False], same[:, j]])  # frame n repeats frame n - 1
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


class DeadWatch:
    """`dead_spans`' test for one person as their frames come (live). `push` takes each frame
    and the person's own ranges since the last one and says which sensors are dead at it; `hold`
    gives a frame the remedy of its dead wrists and knees (the pelvis's and the head's are the
    caller's: `DeadSpan.remedy`)."""

    def __init__(self, min_s: float) -> None:
        self.min_s = min_s
        self.before: tuple[np.ndarray, np.ndarray, float] | None = None  # the last frame's (ori, acc, t)
        self.since = np.full(len(SENSOR_NAMES), np.nan)  # stamp of the reading each sensor repeats
        self.run = np.zeros(len(SENSOR_NAMES), dtype=int)  # frames since that reading
        self.heard = np.full(len(SENSOR_NAMES), -np.inf)  # newest range stamp of each radio
        self.grip: list[np.ndarray | None] = [None] * len(SENSOR_NAMES)  # pelvis^T sensor at `since`
        self.dead = np.zeros(len(SENSOR_NAMES), dtype=bool)

    def push(self, t: float, ori: np.ndarray, acc: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """One frame (ori (6, 4), acc (6, 3)) at t and the own-range rows (R, 4: t, sensor a,
        sensor b, d) measured since the last -> (6,) True for the sensors dead at this frame."""
        if rows is not None and len(rows):
            for col in (1, 2):
                np.maximum.at(self.heard, rows[:, col].astype(int), rows[:, 0])
        if self.min_s <= 0:
            return self.dead
        if self.before is not None:
            same = repeats(self.before[0], ori, acc)
            for j in np.flatnonzero(same & (self.run == 0)):  # a run starts at the reading it repeats
                self.since[j] = self.before[2]
                self.grip[j] = _grip(self.before[0], j)
            self.run = np.where(same, self.run + 1, 0)
        self.since[self.run == 0] = np.nan
        self.dead = (self.run > 0) & (t - self.since >= self.min_s) & (self.heard < self.since)
        self.before = (ori, acc, t)
        return self.dead

    def hold(self, ori: np.ndarray, acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frame (ori (6, 4), acc (6, 3)) with each dead wrist and knee held on the pelvis
        sensor as it was when the sensor died (`_held`'s remedy, one frame)."""
        from gipgraph.rotations import matrix_to_quat, quat_to_matrix

        held = [j for j in np.flatnonzero(self.dead) if remedy(j) == "hold"]
        if not held:
            return ori, acc
        ori, acc = ori.copy(), acc.copy()
        pelvis = quat_to_matrix(np.asarray(ori[PELVIS], dtype=np.float64))
        for j in held:
            ori[j] = matrix_to_quat(pelvis @ self.grip[j])
            acc[j] = acc[PELVIS]
        return ori, acc


def _grip(ori: np.ndarray, sensor: int) -> np.ndarray:
    """(3, 3) the sensor's orientation against the pelvis sensor's, of one frame ori (6, 4)."""
    from gipgraph.rotations import quat_to_matrix

    rot = quat_to_matrix(np.asarray(ori[[PELVIS, sensor]], dtype=np.float64))
    return rot[0].T @ rot[1]


def _held(ori: np.ndarray, acc: np.ndarray, span: DeadSpan) -> tuple[np.ndarray, np.ndarray]:
    """The person's ori (N, 6, 4) and acc (N, 6, 3) with the dead sensor held against the pelvis
    sensor from the frame before the span."""
    from gipgraph.rotations import matrix_to_quat, quat_to_matrix

    ori, acc = ori.copy(), acc.copy()
    rows = slice(span.first, span.last + 1)
    pelvis = quat_to_matrix(ori[:, PELVIS].astype(np.float64))
    ori[rows, span.sensor] = matrix_to_quat(pelvis[rows] @ _grip(ori[span.first - 1], span.sensor)).astype(ori.dtype)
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
