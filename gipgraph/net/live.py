"""The network prior, live: IMU frames and same-person ranges in, `PriorFrame`s out.

`LivePriors` keeps each person's recent frames and, every `hop` frames, steps the estimator
through everybody's `hop` new frames (net/stream.py: a recurrent block per hop in two lanes
restarting as the offline windows do, everybody in one batch) and emits their priors. Every
emitted frame thus has what the offline pass gives it, between half a training window and one of
context (the network's regime: see `infer.predict`), at two recurrent passes over the hop
instead of a window's convolution per hop. The latency is at most `hop` frames (hop 10 at 60 Hz:
0.17 s), and with the pose fit its lag more (`pose.live_lag_frames`, 16: 0.27 s).
The sensor bones take their IMU's rotation as offline (gipgraph/pose_fit.py, step 1), and with
`pose_fit` the hips, shoulders, torso and shape are fitted to the same-person ranges and the
accelerations (step 2) a hop at a time for everybody stepped (`pose_fit.LivePoseFit`: a fixed
lag, each hop's frames held until the frames after them have come, the shape from a person's
first seconds, which are held until it). Three more things differ from the offline prior, all causal versions of it: distances are
normalised by the median of the ranges seen so far (offline: of the whole recording), a pair's
distance after its newest range holds that range's value (where its rows are sparse, for up
to RANGES_ON_TIME_S: later frames wait for the pair's next row), and each person's IMU
clock is put on the UWB clock by a lag refitted as frames come (`clocks.LiveClock`, with the
`[clock]` settings; offline: `clocks.estimate_offsets` over the whole recording). Frames are
emitted with UWB stamps; their jitter is not taken out (offline: `clocks.regular_stamps`).

Feed its output to `GroupTracker.update`: together they are the live pipeline
(`gipgraph.pipeline.solve_live` replays a recording through both). The network runs at its
training rate (60 Hz). IMUs at another rate need `resample=True`: each person's frames are then
put on a 60 Hz clock as they come (`Regrid`, one frame of latency; `network_priors` resamples
offline), and the priors come at 60 Hz.
"""

from __future__ import annotations

import logging
import time
from functools import partial

import numpy as np

from gipgraph.buffers import Growing
from gipgraph.clocks import LiveClock
from gipgraph.constants import FOOT_JOINTS, SENSOR_NAMES, SMPL_PARENTS, UNIT_QUATERNION_TOL, WORKING_FPS
from gipgraph.dead_sensors import DeadWatch
from gipgraph.geometry import clock_rate, floor_height, off_unit, runs_at
from gipgraph.graph.config import ClockConfig, PoseFitConfig, SolverConfig
from gipgraph.graph.ranges import ranges_reach
from gipgraph.inertial import PELVIS, LiveInertial
from gipgraph.net.features import DIST, N_IN, PAIRS, dense_distances, inputs, pair_index
from gipgraph.net.infer import context_window, load_estimator, mirror_averaged, network_local, to_prior
from gipgraph.net.output import NetOutput
from gipgraph.net.stream import StreamingEstimator
from gipgraph.pose_fit import LivePoseFit, imu_bone_sensors, misreading_deg, shape_basis, to_local
from gipgraph.priors import PriorFrame
from gipgraph.rotations import aa_to_matrix, global_rotations, matrix_to_aa, quat_to_matrix, slerp_quat

_RANGE_MEMORY = 20_000  # newest same-person rows kept per person (the normalising median uses them)
# A frame's distance interpolates the rows around it and needs one within 0.5 s
# (features.dense_distances): older rows than this before a block of frames change nothing.
_ROW_CONTEXT_S = 2.0
CHECK_RATE_AFTER = 120  # frames pushed before a person's IMU rate is checked (2 s at 60 Hz)
# Same-person ranges whose newest row is this close behind the person's newest frame are on
# time (the online tracker's half keyframe step); further behind, they come late over their own
# link and the frames wait for them (`LivePriors(range_wait_s=...)`).
RANGES_ON_TIME_S = 0.1
# A sensor pair whose rows come further apart than this is waited for (`LivePriors._in`), and
# not once silent for SILENT_STEPS of its usual steps between rows (over the newest _STEP_ROWS)
SPARSE_STEP_S = 0.2
SILENT_STEPS = 3.0
_STEP_ROWS = 16 * 15
log = logging.getLogger(__name__)


class Regrid:
    """One person's IMU frames, at whatever rate they come, made frames on the network's clock
    t0 + k / WORKING_FPS as they come: each grid stamp between two frames takes their
    orientations slerped and their accelerations interpolated linearly (as `infer._at_rate` does
    offline). A step longer than `gap_s` is a gap: nothing is made up across it, and the grid
    starts again at the frame after it. A reading repeated (a dead unit's) stays the same to the
    bit, so that `DeadWatch` still sees it."""

    def __init__(self, gap_s: float) -> None:
        self.gap_s = gap_s
        self.last: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, quat (6, 4), acc (6, 3)) the newest frame
        self.t0, self.k = 0.0, 0  # the grid, and the step of it to make next

    def push(self, t: float, quat: np.ndarray, acc: np.ndarray) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """The grid frames (stamp, quat, acc) up to the frame at t (none, one or several)."""
        last, self.last = self.last, (t, quat, acc)
        if last is None or t - last[0] > self.gap_s:
            self.t0, self.k = t, 1
            return [(t, quat, acc)]
        out = []
        while (stamp := self.t0 + self.k / WORKING_FPS) <= t:
            w = (stamp - last[0]) / (t - last[0])
            out.append((stamp, slerp_quat(last[1], quat, w), last[2] + w * (acc - last[2])))
            self.k += 1
        return out


class _Person:
    def __init__(self, pid: str, clock: LiveClock | None, dead_s: float, regrid: Regrid | None) -> None:
        self.pid = pid
        self.fitted_upto = -np.inf  # the same-person rows up to this stamp have gone into the fit
        self.watch = DeadWatch(dead_s)  # its dead sensors (gipgraph/dead_sensors.py)
        self.regrid = regrid  # its frames put on the network's clock (None: they come at its rate)
        self.waiting: list[np.ndarray] = []  # same-person range rows pushed since the last frame the network takes
        self.t: list[float] = []  # frame stamps on the UWB clock (as pushed where there is no clock estimate)
        self.raw = -np.inf  # the newest stamp pushed
        self.pushed = -np.inf  # the newest stamp of a frame the network takes (the IMU clock; `raw` unless regridded)
        self.clock = clock
        # (6, 4) quaternions (w, x, y, z) sensor to world: made matrices a block at a time, in
        # `_features` (one scipy conversion per frame was most of what `push` cost at 8 people)
        self.quat: list[np.ndarray] = []
        self.acc: list[np.ndarray] = []  # (6, 3) world
        self.imu = LiveInertial()  # the pelvis acceleration integrated twice, frame by frame
        self.pos: list[np.ndarray] = []  # (3,) that double integral at each kept frame
        self.pushed_t: list[float] = []  # each frame's stamp as pushed (the IMU clock)
        self.hidden: list[bool] = []  # each frame: stepped through but not to be emitted (a dead pelvis)
        self.sent = Growing({"t": np.float64})  # the stamps as pushed (the IMU clock) of every frame emitted
        # same-person ranges, rows (t, sensor a, sensor b, d): at least the newest _RANGE_MEMORY
        self.rows = Growing({"row": np.float64}, start=1024, keep_last=_RANGE_MEMORY)
        self.newest_row = -np.inf  # the stamp of the newest same-person range pushed
        self.first = np.inf  # the stamp of the person's first frame
        self.stepped = 0  # how many of the frames held the network has stepped through
        # frames stepped through and not yet out, oldest first: [PriorFrame, to be emitted (not
        # hidden), stamp as pushed]; they wait for the live pose fit's lag (`LivePoseFit`)
        self.pending: list[list] = []
        self.trans = np.zeros(3)  # integrated root translation at the last frame stepped
        self.last: tuple[np.ndarray, NetOutput] | None = None  # the last stepped frame's orientations and outputs
        self.dark = False  # left out of the last step: no frames while the others had theirs

    def keep(self, frames: slice) -> None:
        """Keep only these of the frames held (the lists above that run along them)."""
        self.t, self.quat, self.acc = self.t[frames], self.quat[frames], self.acc[frames]
        self.pos, self.pushed_t, self.hidden = self.pos[frames], self.pushed_t[frames], self.hidden[frames]


class LivePriors:
    """Per-person S4 estimator run as the data arrive, for any number of people. A person whose
    newest frame is `dark_s` behind the newest of anybody's is dark (a sensor or an app dropped
    out): the others go on without them, and when they are back their network state starts
    again from zero and their integrated trans holds where it was (the tracker's steps across
    the gap are blind). A person's sensor that is dead (`dead_s`, the solver's key: its IMU
    repeats itself and its radio is silent) is dealt with from the frame it is found, as offline
    (gipgraph/dead_sensors.py): while the pelvis is dead the network still steps through the
    person's frames, so that it need not start afresh when the pelvis is back
    (docs/pipeline.md, "A sensor that dies"), but none is emitted, from its death on as far as
    those are not yet out, so the tracker sees a gap; a dead wrist or knee is held on the pelvis
    sensor. `dead_found` lists (person id, sensor name, stamp of the reading it repeats, stamp
    where it was found; as pushed) of each. `clock`: the settings of each person's IMU clock estimate (the `[clock]`
    table; None, or estimate off: the stamps as pushed). `resample`: IMU frames may come at any
    rate and are put on the network's (`Regrid`; steps over `gap_s` are gaps); without it,
    frames at another rate than 60 Hz are refused. `range_wait_s`: same-person ranges that come
    late (their newest row more than RANGES_ON_TIME_S behind the frames) are waited for, at most
    this long, before the frames they belong to are stepped (their distances would be stale).
    `pose_fit`: the settings of step 2 of the pose fit (the solver's `[pose]` table, default its
    defaults; None, or `fit` or `live_fit` off: step 1 alone)."""

    def __init__(self, ids: list[str], body, weights: str | None = None, hop: int = 10, dark_s: float = 1.0,
                 imu_bones: bool = True, clock: ClockConfig | None = ClockConfig(), dead_s: float = 0.5,
                 resample: bool = False, gap_s: float = SolverConfig.gap_s,
                 range_wait_s: float = SolverConfig.online_range_wait_s,
                 pose_fit: PoseFitConfig | None = PoseFitConfig()) -> None:
        self.model, self.ck = load_estimator(weights)
        self.window = context_window(self.ck) or 200
        self.mirror = mirror_averaged(self.ck)
        if not 0 < hop <= self.window // 2:
            raise ValueError(f"hop must be in 1..{self.window // 2} (half the network's window)")
        self.hop, self.body, self.dark_s, self.resample = hop, body, dark_s, resample
        self.range_wait_s = range_wait_s
        self.imu_bones = imu_bones  # the sensor bones take their IMU's rotation (pose_fit.py, step 1)
        # each person's IMU clock against the UWB clock (gipgraph/clocks.py), refitted in turns
        self.estimate = estimate = clock is not None and clock.estimate
        fit = pose_fit is not None and pose_fit.enabled and pose_fit.fit and pose_fit.live_fit
        self.shape = shape_basis(body) if estimate or fit else None
        # where the IMUs put the sensors of the poses emitted, their own joints averaged (as offline)
        smooth = max(1, round(clock.pose_smooth_s * WORKING_FPS)) if estimate else 1
        sensors_of = partial(imu_bone_sensors, shape=self.shape, smooth=smooth) if estimate else None
        self.people = [_Person(i, LiveClock(clock, turn=k / len(ids), sensors_of=sensors_of) if estimate else None,
                               dead_s, Regrid(gap_s) if resample else None) for k, i in enumerate(ids)]
        self.fitter = LivePoseFit(len(ids), self.shape, pose_fit) if fit else None  # step 2, a hop at a time
        self.dead_found: list[tuple[str, str, float, float]] = []
        self.stream = StreamingEstimator(self.model, len(ids), self.window, self.mirror)

    def push(self, person: int, t: float, ori: np.ndarray, acc: np.ndarray, ranges: np.ndarray | None = None) -> None:
        """One IMU frame of one person: ori (6, 4) quaternions (w, x, y, z) sensor to world, acc
        (6, 3) free acceleration in the world frame; ranges (R, 4) rows (t, sensor a, sensor b, d)
        of that person's own sensors measured since their last push."""
        p = self.people[person]
        if t <= p.raw:
            raise ValueError(f"person {p.pid!r}: IMU time {t} is not after {p.raw}")
        # checked once CHECK_RATE_AFTER steps have come, so that stamp jitter has averaged out
        if p.regrid is None and len(p.t) == CHECK_RATE_AFTER and not runs_at(np.append(p.t, t), WORKING_FPS):
            raise ValueError(f"person {p.pid!r}: IMU at {clock_rate(np.append(p.t, t), WORKING_FPS):.1f} Hz; "
                             f"LivePriors runs the network at its training rate, {WORKING_FPS:g} Hz: "
                             f"pass resample=True (or resample before pushing)")
        quat = np.asarray(ori, dtype=np.float64)
        if quat.shape != (6, 4) or off_unit(quat).any():
            raise ValueError(f"person {p.pid!r}: ori at t={t} must be (6, 4) unit quaternions, got shape {quat.shape}"
                             + ("" if quat.shape != (6, 4) else f" with norms off 1 by more than {UNIT_QUATERNION_TOL:g}"))
        p.raw = float(t)
        acc = np.asarray(acc, dtype=np.float64)
        if ranges is not None and len(ranges):
            rows = np.asarray(ranges, dtype=np.float64).reshape(-1, 4)
            p.rows.extend(row=rows)
            p.waiting.append(rows)
            p.newest_row = max(p.newest_row, float(rows[:, 0].max()))
        for stamp, q, a in [(p.raw, quat, acc)] if p.regrid is None else p.regrid.push(p.raw, quat, acc):
            rows = np.concatenate(p.waiting) if p.waiting else None
            p.waiting = []
            self._take(p, stamp, q, a, rows)

    def _take(self, p: _Person, t: float, quat: np.ndarray, acc: np.ndarray, rows: np.ndarray | None) -> None:
        """One frame at the network's rate into the person's buffers, the range rows since the
        one before it with it."""
        p.pushed = t
        was = p.watch.dead.copy()
        dead = p.watch.push(p.pushed, quat, acc, rows)
        for j in np.flatnonzero(dead & ~was):
            self.dead_found.append((p.pid, SENSOR_NAMES[j], float(p.watch.since[j]), p.pushed))
            log.warning("%s's %s is dead at %.2f s (its IMU repeats itself, its radio is silent)", p.pid,
                        SENSOR_NAMES[j], p.pushed)
        if dead[PELVIS]:  # stepped through, but not emitted, until the pelvis is back
            if not was[PELVIS]:  # its frames since it died, where not yet emitted, too
                since = int(p.watch.run[PELVIS]) - 1
                hide = min(since, len(p.t) - p.stepped)
                if hide > 0:
                    p.hidden[-hide:] = [True] * hide
                for held in p.pending[len(p.pending) - min(since - hide, len(p.pending)):]:
                    held[1] = False
        quat, acc = p.watch.hold(quat, acc)
        p.t.append(p.pushed if p.clock is None else p.clock.stamp(p.pushed, 1.0 / WORKING_FPS))
        p.first = min(p.first, p.t[-1])
        p.pushed_t.append(p.pushed)
        p.hidden.append(bool(dead[PELVIS]))
        p.quat.append(quat)
        p.acc.append(acc)
        p.pos.append(p.imu.integrate(p.pushed, acc[PELVIS]))  # over the IMU clock's own steps
        keep = 2 * self.window  # frames long stepped through are dropped
        if len(p.t) > keep and p.stepped > 0:
            drop = min(len(p.t) - keep, p.stepped)
            p.keep(slice(drop, None))
            p.stepped -= drop

    def stamps(self, person: int) -> np.ndarray:
        """The stamps as pushed (the IMU clock; on the 60 Hz grid where resampled) of the
        person's frames emitted so far: not those of a dead pelvis."""
        sent = self.people[person].sent
        return sent.view("t").copy() if len(sent) else np.zeros(0)

    def ready(self) -> list[list[PriorFrame]]:
        """Priors of every frame that can be emitted now, one list per person (empty lists until
        everybody has `hop` new frames)."""
        out: list[list[PriorFrame]] = [[] for _ in self.people]
        while True:
            live = self._live()
            if not any(live) or any(on and self._in(p) - p.stepped < self.hop for p, on in zip(self.people, live)):
                return out
            for k, frames in enumerate(self._step(self.hop, live)):
                out[k] += frames

    def flush(self) -> list[list[PriorFrame]]:
        """At the end of a recording: `ready()`, then the last frames that did not fill a hop,
        and every frame still held for the pose fit's lag."""
        out = self.ready()
        while any(left := [len(p.t) > p.stepped for p in self.people]):  # people left with unequal counts
            hop = min(len(p.t) - p.stepped for p, on in zip(self.people, left) if on)
            for k, frames in enumerate(self._step(hop, left)):
                out[k] += frames
        for k, frames in self._release([k for k, p in enumerate(self.people) if p.pending]).items():
            out[k] += frames
        return out

    def _in(self, p: _Person) -> int:
        """How many of the frames held are in with their same-person ranges
        (`graph.ranges.ranges_reach`, rows within RANGES_ON_TIME_S of the newest frame being on
        time). Where a sensor pair's rows come more than SPARSE_STEP_S apart (a shared channel:
        8 people within 2640 ranges/s, 2.3 a second), a frame more than RANGES_ON_TIME_S after
        the pair's newest row waits for its next too, and its distance interpolates the two, as
        offline (`_feature_rows`), unless the pair has been silent for SILENT_STEPS of its usual
        time between rows or for range_wait_s (a dead sensor, a blocked path): a distance held
        from its newest row would be up to a step stale, and the network, trained on fresh ones,
        misreads the pose. Denser pairs are not waited for: their held distances are at most
        ~0.2 s old, and a wait lets the network lean further toward the ranges' timing, which
        the clock estimate then finds less of (docs/live.md, "Sparse same-person ranges"). A
        person with no same-person range range_wait_s after their first frame has none to wait
        for."""
        if len(p.t) - p.stepped < self.hop:  # not a hop to step yet: nothing to wait for
            return len(p.t)
        if not np.isfinite(p.newest_row) and p.t[-1] - p.first > self.range_wait_s:
            return len(p.t)
        reach = ranges_reach(p.t[-1], p.newest_row, self.range_wait_s, RANGES_ON_TIME_S)
        newest, step = _pair_steps(p.rows.view("row") if len(p.rows) else np.zeros((0, 4)))
        patience = np.minimum(self.range_wait_s, SILENT_STEPS * step)  # NaN below two rows: not waited for
        heard = (step > SPARSE_STEP_S) & (p.t[-1] - newest < patience)
        if heard.any():
            reach = min(reach, float(newest[heard].min()) + RANGES_ON_TIME_S)
        return len(p.t) if reach >= p.t[-1] else int(np.searchsorted(p.t, reach, side="right"))

    def _live(self) -> list[bool]:
        """Who is stepped next: everybody but the dark (no frames yet, or `dark_s` behind)."""
        newest = [p.t[-1] if p.t else -np.inf for p in self.people]
        top = max(newest)
        return [t > -np.inf and t >= top - self.dark_s for t in newest]

    def _features(self, p: _Person, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(p.t[lo:hi])
        ori, acc = quat_to_matrix(np.stack(p.quat[lo:hi])), np.stack(p.acc[lo:hi])
        seen = p.rows.view("row") if len(p.rows) else np.zeros((0, 4))
        rows = _feature_rows(seen, t[0], t[-1])
        seen = seen[seen[:, 0] <= t[-1]]
        dist, mask = dense_distances(t, rows[:, 0], rows[:, 1].astype(np.int64), rows[:, 2].astype(np.int64), rows[:, 3])
        x = inputs(ori, acc, dist, mask)
        if len(seen):  # normalise by the median of every range seen so far, not of these frames only
            present = dist[mask > 0]
            window_scale = float(np.median(present)) if present.size else 1.0
            x[:, DIST] *= window_scale / float(np.median(seen[-_RANGE_MEMORY:, 3]))
        return x, ori

    def _step(self, hop: int, live: list[bool]) -> list[list[PriorFrame]]:
        """Step the network through the next `hop` frames of each person who is `live`, hold
        their priors for the pose fit, and emit those it lets out (the others' rows get zeros;
        theirs held go out as they are fitted now)."""
        feats = [self._features(p, p.stepped, p.stepped + hop) if on else None for p, on in zip(self.people, live)]
        for k, (p, on) in enumerate(zip(self.people, live)):
            if on and p.dark:  # back: start afresh
                self.stream.reset(k)
                p.last = None
            p.dark = not on
        blank = np.zeros((hop, N_IN), dtype=np.float32)
        out = self.stream.step(np.stack([blank if f is None else f[0] for f in feats]))  # (P, hop, .)
        # Everybody's new frames (after the frame before them: the base of the integration) in one
        # prior, then cut per person: the body model and rotation conversions once per hop, not
        # once per person (8 people x 30 s: to_prior and the IMU bones 2.7 -> 1.4 s).
        stepped = [k for k, f in enumerate(feats) if f is not None]
        oris, raws, times = [], [], []
        for k in stepped:
            p, ori, raw = self.people[k], feats[k][1], out.map(lambda v, k=k: v[k])
            if p.last is not None:
                ori = np.concatenate([p.last[0][None], ori])
                raw = NetOutput.combine(lambda last, v: np.concatenate([last[None], v]), p.last[1], raw)
            hi = p.stepped + hop
            oris.append(ori)
            raws.append(raw)
            times.append(np.asarray(p.t[hi - len(ori):hi]))
        bounds = np.cumsum([0] + [len(o) for o in oris])
        together = misread = None
        if stepped:
            ori_all = np.concatenate(oris)
            raw_all = NetOutput.combine(lambda *v: np.concatenate(v), *raws)
            local = network_local(ori_all, raw_all)
            misread = None if self.fitter is None else misreading_deg(local, ori_all)  # (the live fit's torso gate)
            together = to_prior("", np.concatenate(times), ori_all, raw_all, self.body, self.ck.get("sigma_scale"),
                                starts=bounds[:-1], imu_bones=self.imu_bones, local=local)
        priors = [together.cut(int(bounds[n]), int(bounds[n + 1])) for n in range(len(stepped))]
        released = None if misread is None else \
            self._fitted(stepped, priors, hop, [misread[bounds[n + 1] - hop:bounds[n + 1]] for n in range(len(stepped))])
        for n, k in enumerate(stepped):
            p, ori, t, prior = self.people[k], oris[n], times[n], priors[n]
            hi = p.stepped + hop
            first = len(t) - hop  # index of the first new frame: 1, or 0 at the very start
            rot = ori[:, PELVIS]
            p.imu.fit(rot[first:], priors[n].sensor_offsets[first:, PELVIS])  # the network's offsets, as offline
            frames = []
            for i in range(first, len(t)):
                f = PriorFrame.of(prior, i)
                f.trans = p.trans + (prior.trans[i] - prior.trans[max(first - 1, 0)])
                f.imu_trans = p.imu.root(t[i], p.pos[hi - len(t) + i], rot[i])
                frames.append(f)
            p.trans = frames[-1].trans
            if p.clock is not None and len(p.rows):
                p.clock.add(t[first:], pose=prior.pose[first:], ori=ori[first:])
                p.clock.refit(p.rows.view("row"))
            p.pending += [[f, not p.hidden[i], p.pushed_t[i]] for f, i in zip(frames, range(hi - len(frames), hi))]
            p.stepped = hi
            p.last = (ori[-1], raws[n].map(lambda v: v[-1]))
        emitted = [[] for _ in self.people]
        going = self._release(stepped) if released is None else self._emit(stepped, released)
        # who went dark (or was not stepped) with frames held: out now, as far as they came
        going.update(self._release([k for k, p in enumerate(self.people) if p.pending and k not in stepped]))
        for k, frames in going.items():
            emitted[k] = frames
        return emitted

    def _fitted(self, stepped: list[int], priors: list, hop: int, misread: list) -> list:
        """Step 2 of the pose fit for persons `stepped` (their priors' last `hop` frames new, the
        network's misreading of those `misread`): each one's new frames and same-person rows
        after the hop before, up to their last frame (those the network has read; a row just
        after it goes to the next hop's first frame), into `LivePoseFit`; its answer (per person,
        how many of their frames go out, fitted or None)."""
        t = np.stack([prior.t[-hop:] for prior in priors])
        glob = global_rotations(aa_to_matrix(np.concatenate([prior.pose[-hop:] for prior in priors])),
                                SMPL_PARENTS).reshape(len(priors), hop, 24, 3, 3)
        rows, acc = [], []
        for k, stamps in zip(stepped, t):
            p = self.people[k]
            seen = p.rows.view("row") if len(p.rows) else np.zeros((0, 4))
            new = seen[(seen[:, 0] > p.fitted_upto) & (seen[:, 0] <= stamps[-1])]
            p.fitted_upto = stamps[-1]
            rows.append((new[:, 0], new[:, 1].astype(np.int64), new[:, 2].astype(np.int64), new[:, 3]))
            acc.append(np.stack(p.acc[p.stepped:p.stepped + hop]))
        return self.fitter.fit(stepped, t, glob, rows, np.stack(acc), np.stack(misread))

    def _release(self, who: list[int]) -> dict[int, list[PriorFrame]]:
        """Every frame that persons `who` hold for the fit's lag, fitted with what came, out."""
        if not who or self.fitter is None:
            return self._emit(who, [(len(self.people[k].pending), None) for k in who])
        return self._emit(who, self.fitter.release(who))

    def _emit(self, who: list[int], answers: list[tuple[int, np.ndarray | None]]) -> dict[int, list[PriorFrame]]:
        """Per person of `who` and (count, global rotations (count, 24, 3, 3) or None) of
        `answers` (`LivePoseFit.fit`'s): the person's oldest `count` frames held go out, with the
        fitted pose, the feet and floor height that follow from it and (with `sensor_offsets`
        "fitted") the fitted pose and shape's sensor offsets at `live_offset_sigma` of the
        network's sigmas, as `pose_fit.fitted_priors` does offline; None: as they are. The frames
        out and not hidden, per person."""
        out = [(k, count, glob) for k, (count, glob) in zip(who, answers)]
        fitted = [(k, glob) for k, count, glob in out if count and glob is not None]
        if fitted:  # the body model once for everybody
            glob = np.concatenate([g for _, g in fitted])
            poses = matrix_to_aa(to_local(glob))
            joints = self.body.joints_np(poses)
            feet, floors = joints[:, list(FOOT_JOINTS)], floor_height(joints)
            sensors = np.concatenate([self.shape.sensors(g, self.fitter.betas[k]) for k, g in fitted])
            by_offsets = self.fitter.cfg.sensor_offsets == "fitted"
        i, emitted = 0, {}
        for k, count, glob in out:
            p = self.people[k]
            taken, p.pending = p.pending[:count], p.pending[count:]
            for f, _, _ in taken if glob is not None else ():
                f.pose, f.foot_offsets, f.floor_height = poses[i], feet[i], float(floors[i])
                if by_offsets:
                    f.sensor_offsets, f.offset_sigma = sensors[i], f.offset_sigma * self.fitter.cfg.live_offset_sigma
                i += 1
            shown = [(f, stamp) for f, keep, stamp in taken if keep]
            emitted[k] = [f for f, _ in shown]
            p.sent.extend(t=np.array([stamp for _, stamp in shown], dtype=np.float64))
        return emitted


def _pair_steps(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(15,) each sensor pair's newest stamp (-inf: none) and mean time between its rows (NaN:
    fewer than two) over the newest _STEP_ROWS of same-person rows (t, a, b, d) in stamp order:
    a fixed number of rows, so that it costs the same at any rate (it runs at every hop), and a
    pair gone silent keeps the step it had."""
    recent = rows[-_STEP_ROWS:]
    pair = pair_index(recent[:, 1], recent[:, 2])
    ok = pair >= 0
    pair, t = pair[ok], recent[ok, 0]
    newest, oldest = np.full(len(PAIRS), -np.inf), np.full(len(PAIRS), np.inf)
    np.maximum.at(newest, pair, t)
    np.minimum.at(oldest, pair, t)
    count = np.bincount(pair, minlength=len(PAIRS))
    with np.errstate(invalid="ignore"):
        step = np.where(count >= 2, (newest - oldest) / np.maximum(count - 1, 1), np.nan)
    return newest, step


def _feature_rows(rows: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """The same-person rows (t, sensor a, sensor b, d) that frames t0..t1 read their distances
    from: those up to t1 but for the ones more than _ROW_CONTEXT_S before t0, which cannot change
    them, and the first row after t1 of each sparse pair (rows more than SPARSE_STEP_S apart)
    whose newest by t1 is more than RANGES_ON_TIME_S old (the frames waited for it:
    `LivePriors._in`). Later rows wait for the frames of their time, so the features do not
    depend on when rows came."""
    upto = rows[:, 0] <= t1
    before, later = rows[upto & (rows[:, 0] >= t0 - _ROW_CONTEXT_S)], rows[~upto]
    if not len(later):
        return before
    newest = _pair_steps(before)[0]
    sparse = _pair_steps(rows)[1] > SPARSE_STEP_S  # the steps `_in` waited by
    pair = pair_index(later[:, 1], later[:, 2])
    order = np.lexsort((later[:, 0], pair))
    first = order[np.r_[True, pair[order][1:] != pair[order][:-1]]]  # each pair's earliest row
    first = first[pair[first] >= 0]
    last = newest[pair[first]]
    waited = sparse[pair[first]] & np.isfinite(last) & (last < t1 - RANGES_ON_TIME_S)
    return np.concatenate([before, later[first[waited]]])


class RecordingFeed:
    """A recording's IMU frames and same-person ranges pushed into LivePriors as the replay clock
    reaches them (graph/replay.Feed): each tick hands over the priors emitted, and ranges go up
    to the newest frame that everybody has (`range_lag_s` behind that: ranges that reach the
    host late over their own link, for studies). `network_s`: the time spent in the network so
    far, `step_ms` that of each tick that emitted frames; `priors()`: everything emitted, one
    PersonPrior per person."""

    def __init__(self, session, live: LivePriors, range_lag_s: float = 0.0) -> None:
        from gipgraph.errors import SessionError

        for person in session.people:
            if not live.resample and not runs_at(person.t, WORKING_FPS):
                raise SessionError(f"/people/{person.id}/imu/t",
                                   f"{clock_rate(person.t, WORKING_FPS):.1f} Hz: the live network runs at "
                                   f"{WORKING_FPS:g} Hz (LivePriors(resample=True) takes other rates)")
        self.session, self.live, self.range_lag_s = session, live, range_lag_s
        self.own = [np.stack(rows, axis=1) for rows in session.own_ranges()]
        self.fed, self.own_fed = [0] * len(session.people), [0] * len(session.people)
        self.emitted: list[list[PriorFrame]] = [[] for _ in session.people]
        self.network_s = 0.0
        self.step_ms: list[float] = []  # the time of each call that emitted frames: the live output's lag

    def until(self, t: float, last: bool) -> tuple[list[list[PriorFrame]], float]:
        for k, person in enumerate(self.session.people):
            hi = len(person.t) if last else int(np.searchsorted(person.t, t, side="right"))
            for j in range(self.fed[k], hi):
                end = len(self.own[k]) if last and j == hi - 1 else int(
                    np.searchsorted(self.own[k][:, 0], person.t[j] - self.range_lag_s, side="right"))
                r_hi = max(self.own_fed[k], end)
                self.live.push(k, person.t[j], person.ori[j], person.acc[j], self.own[k][self.own_fed[k]:r_hi])
                self.own_fed[k] = r_hi
            self.fed[k] = hi
        start = time.perf_counter()
        frames = self.live.flush() if last else self.live.ready()
        took = time.perf_counter() - start
        self.network_s += took
        if any(frames):
            self.step_ms.append(1000.0 * took)
        for k, new in enumerate(frames):
            self.emitted[k] += new
        upto = min((f[-1].t for f in frames if f), default=-np.inf)
        return frames, upto if last else upto - self.range_lag_s

    def priors(self) -> list:
        """Every frame emitted so far as one PersonPrior per person (priors.stack_frames)."""
        from gipgraph.priors import stack_frames

        return [stack_frames(p.id, frames) for p, frames in zip(self.session.people, self.emitted)]
