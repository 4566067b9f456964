"""What a session holds, before anything is solved (`gipgraph info`): per person the IMU stream
(its rate, its gaps, its dead sensors) and the same-person ranges; per pair of people (and
person and anchor) the ranges between them; and notes on what the solver will do about it or
cannot (a rate it resamples, a person nothing places). The gaps and dead sensors are found as
the solver finds them (`gap_s`, `dead_s`: its keys)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from gipgraph.constants import ANCHOR, SENSOR_NAMES, WORKING_FPS
from gipgraph.geometry import clock_rate, runs_at
from gipgraph.tables import Table

SAME_PAIRS = len(SENSOR_NAMES) * (len(SENSOR_NAMES) - 1) // 2  # 15 sensor pairs on one person


@dataclass(frozen=True)
class PersonSummary:
    id: str
    frames: int
    start_s: float
    end_s: float
    imu_hz: float  # `geometry.clock_rate`: the mean of the steps that are not gaps
    resampled: bool  # not at the network's rate (`geometry.runs_at`): resampled to it
    gaps: list[tuple[float, float]]  # (from, to) s of each step longer than gap_s
    dead: list[tuple[str, float, float]]  # (sensor, from, to) s of each dead span
    own_rows: int  # same-person ranges
    missing_pairs: list[str]  # same-person sensor pairs never ranged ("lwrist-head")
    truth: bool


@dataclass(frozen=True)
class PairSummary:
    a: str  # person id
    b: str  # person id, or "anchors"
    rows: int
    rate_hz: float  # rows per second over the span both are recorded (a's span for anchors)
    sensor_pairs: int  # distinct (sensor of a, sensor of b) pairs ranged
    median_m: float | None


@dataclass(frozen=True)
class SessionSummary:
    people: list[PersonSummary]
    pairs: list[PairSummary]
    range_rows: int
    anchors: int
    notes: list[str]


def summarise(session, gap_s: float, dead_s: float) -> SessionSummary:
    """The summary of a `Session` (io/session.py), gaps and dead sensors as the solver's keys
    `gap_s` and `dead_s` find them."""
    from gipgraph.dead_sensors import dead_spans

    dead = dead_spans(session, dead_s)
    people = [_person(p, own, gap_s, [s for s in dead if s.person == p.id])
              for p, own in zip(session.people, session.own_ranges())]
    pairs = _pairs(session, people)
    return SessionSummary(people, pairs, len(session.uwb.t), len(session.anchors), _notes(session, people, pairs))


def _person(p, own, gap_s: float, dead) -> PersonSummary:
    t = np.asarray(p.t)
    steps = np.diff(t)
    gaps = [(float(t[i]), float(t[i + 1])) for i in np.flatnonzero(steps > gap_s)]
    ranged = {tuple(sorted(ab)) for ab in zip(own[1].tolist(), own[2].tolist())}
    missing = [f"{SENSOR_NAMES[i]}-{SENSOR_NAMES[j]}" for i, j in itertools.combinations(range(len(SENSOR_NAMES)), 2)
               if (i, j) not in ranged]
    return PersonSummary(p.id, len(t), float(t[0]), float(t[-1]), clock_rate(t, WORKING_FPS),
                         not runs_at(t, WORKING_FPS), gaps,
                         [(SENSOR_NAMES[s.sensor], float(t[s.first - 1]), float(t[s.last])) for s in dead],
                         len(own[0]), missing, p.truth is not None)


def _pairs(session, people: list[PersonSummary]) -> list[PairSummary]:
    """Every pair of people with ranges between them, then each person's ranges to anchors: the
    table's rows grouped by pair in one sort, not scanned once per pair (16 people: 136 pairs)."""
    oa, ja, ob, jb = session.columns().rows(session.uwb)
    n = len(people)
    lo, hi = np.minimum(oa, ob), np.maximum(oa, ob)
    a = np.where(lo == ANCHOR, hi, lo)  # the person of each row, the first of two
    b = np.where(lo == ANCHOR, n, hi)  # the other person, or n for an anchor
    between = np.flatnonzero((a >= 0) & (a != b))
    a, b = a[between], b[between]
    mine = np.where(oa[between] == a, ja[between], jb[between])  # a's sensor of each row, the other end's
    theirs = np.where(oa[between] == a, jb[between], ja[between])
    d = np.asarray(session.uwb.d, dtype=np.float64)[between]
    key = a * (n + 1) + b
    order = np.argsort(key, kind="stable")
    keys, starts = np.unique(key[order], return_index=True)
    out = []
    for k, rows in zip(keys.tolist(), np.split(order, starts[1:])):
        p, q = divmod(k, n + 1)
        one = people[p]
        span = one.end_s - one.start_s if q == n else (min(one.end_s, people[q].end_s)
                                                        - max(one.start_s, people[q].start_s))
        pairs = np.unique(np.stack([mine[rows], theirs[rows]]), axis=1).shape[1]  # distinct (a's, other's) sensors
        out.append(PairSummary(one.id, "anchors" if q == n else people[q].id, len(rows),
                               len(rows) / span if span > 0 else 0.0, pairs, float(np.median(d[rows]))))
    return sorted(out, key=lambda s: s.b == "anchors")  # people's pairs first (a stable sort)


def _notes(session, people: list[PersonSummary], pairs: list[PairSummary]) -> list[str]:
    """What the solver will do about what the summary shows, or cannot do."""
    notes = []
    placed = {p.a for p in pairs} | {p.b for p in pairs}
    for p in people:
        if p.resampled:
            notes.append(f"{p.id}: IMU at {p.imu_hz:.1f} Hz, resampled to the network's {WORKING_FPS:g} Hz")
        if p.id not in placed:
            notes.append(f"{p.id}: no ranges to another person or an anchor: solve cannot place them")
        if p.own_rows == 0:
            notes.append(f"{p.id}: no same-person ranges: the network and the pose fit go without distances")
        elif p.missing_pairs:
            notes.append(f"{p.id}: {len(p.missing_pairs)} of {SAME_PAIRS} same-person sensor pairs never ranged "
                         f"({', '.join(p.missing_pairs)})")
    t = np.asarray(session.uwb.t)
    if len(t):
        lo, hi = min(p.start_s for p in people), max(p.end_s for p in people)
        outside = int(((t < lo) | (t > hi)).sum())
        if outside:
            notes.append(f"{outside} range rows lie outside every IMU stream ({lo:.2f}-{hi:.2f} s) and are not used")
    return notes


def summary_tables(s: SessionSummary, name: str) -> list[Table]:
    """The summary as the tables `gipgraph info` prints (and writes with --json)."""
    who = Table(["person", "frames", "from s", "to s", "IMU Hz", "gaps", "dead sensors", "own ranges /s", "truth"],
                [[p.id, p.frames, p.start_s, p.end_s, round(p.imu_hz, 1), _gaps(p.gaps),
                  ", ".join(f"{n} {a:.1f}-{b:.1f} s" for n, a, b in p.dead) or "none",
                  p.own_rows / (p.end_s - p.start_s) if p.end_s > p.start_s else 0.0, "yes" if p.truth else "no"]
                 for p in s.people],
                title=f"{name}: {len(s.people)} people, {s.range_rows} range rows, {s.anchors} anchors", digits=2)
    between = Table(["between", "ranges", "ranges /s", "sensor pairs", "median m"],
                    [[f"{p.a} - {p.b}", p.rows, p.rate_hz, p.sensor_pairs, p.median_m] for p in s.pairs],
                    title="ranges between people (and to anchors)", notes=[f"note: {n}" for n in s.notes])
    return [who, between]


def _gaps(gaps: list[tuple[float, float]]) -> str:
    if not gaps:
        return "none"
    longest = max(b - a for a, b in gaps)
    return f"{len(gaps)}, longest {longest:.2f} s at {max(gaps, key=lambda g: g[1] - g[0])[0]:.1f} s"
