"""The network prior, live: IMU frames and same-person ranges in, `PriorFrame`s out.

`LivePriors` keeps each person's recent frames and, every `hop` frames, runs the estimator once
on the last `window` frames of everybody (one batch) and emits priors for the `hop` newest of
them. Every emitted frame thus had at least window - hop frames of context, never more than the
training window (the network's regime: see `infer.predict`). The latency is at most `hop` frames
(hop 10 at 60 Hz: 0.17 s). Two things differ from the offline prior, both causal versions of it:
distances are normalised by the median of the ranges seen so far (offline: of the whole
recording), and a pair's distance after its newest range holds that range's value.

Feed its output to `GroupTracker.update`: together they are the live pipeline
(`gipgraph.pipeline.solve_live` replays a recording through both). Frames must come at
the network's rate (60 Hz); `network_priors` resamples other rates offline, this class refuses them.
"""

from __future__ import annotations

import numpy as np

from gipgraph.constants import WORKING_FPS
from gipgraph.inertial import PELVIS, LiveInertial
from gipgraph.net.features import dense_distances, inputs
from gipgraph.net.infer import context_window, estimate, load_estimator, mirror_averaged, to_prior
from gipgraph.priors import PriorFrame
from gipgraph.rotations import quat_to_matrix

_RANGE_MEMORY = 20_000  # newest same-person rows kept per person (the normalising median uses them)


class _Person:
    def __init__(self, pid: str) -> None:
        self.pid = pid
        self.t: list[float] = []
        self.ori: list[np.ndarray] = []  # (6, 3, 3) sensor to world
        self.acc: list[np.ndarray] = []  # (6, 3) world
        self.imu = LiveInertial()  # the pelvis acceleration integrated twice, frame by frame
        self.pos: list[np.ndarray] = []  # (3,) that double integral at each kept frame
        self.rows = np.zeros((0, 4))  # same-person ranges: t, sensor a, sensor b, d
        self.emitted = 0
        self.trans = np.zeros(3)  # integrated root translation at the last emitted frame


class LivePriors:
    """Per-person S4 estimator run as the data arrive, for any number of people."""

    def __init__(self, ids: list[str], body, weights: str | None = None, hop: int = 10) -> None:
        self.model, self.ck = load_estimator(weights)
        self.window = context_window(self.ck) or 200
        self.mirror = mirror_averaged(self.ck)
        if not 0 < hop <= self.window // 2:
            raise ValueError(f"hop must be in 1..{self.window // 2} (half the network's window)")
        self.hop, self.body = hop, body
        self.people = [_Person(i) for i in ids]

    def push(self, person: int, t: float, ori: np.ndarray, acc: np.ndarray, ranges: np.ndarray | None = None) -> None:
        """One IMU frame of one person: ori (6, 4) quaternions (w, x, y, z) sensor to world, acc
        (6, 3) free acceleration in the world frame; ranges (R, 4) rows (t, sensor a, sensor b, d)
        of that person's own sensors measured since their last push."""
        p = self.people[person]
        if p.t and t <= p.t[-1]:
            raise ValueError(f"person {p.pid!r}: IMU time {t} is not after {p.t[-1]}")
        if len(p.t) == 20 and abs(20.0 / (t - p.t[0]) - WORKING_FPS) > 0.05 * WORKING_FPS:  # 20 intervals so far
            raise ValueError(f"person {p.pid!r}: IMU at {20.0 / (t - p.t[0]):.1f} Hz; LivePriors runs the network "
                             f"at its training rate, {WORKING_FPS:g} Hz: resample before pushing")
        p.t.append(float(t))
        p.ori.append(quat_to_matrix(np.asarray(ori, dtype=np.float64)))
        p.acc.append(np.asarray(acc, dtype=np.float64))
        p.pos.append(p.imu.integrate(float(t), p.acc[-1][PELVIS]))
        if ranges is not None and len(ranges):
            p.rows = np.concatenate([p.rows, np.asarray(ranges, dtype=np.float64).reshape(-1, 4)])[-_RANGE_MEMORY:]
        keep = 2 * self.window  # frames older than any window to come are dropped
        if len(p.t) > keep:
            drop = len(p.t) - keep
            p.t, p.ori, p.acc, p.pos = p.t[drop:], p.ori[drop:], p.acc[drop:], p.pos[drop:]
            p.emitted -= drop

    def ready(self) -> list[list[PriorFrame]]:
        """Priors of every frame that can be emitted now, one list per person (empty lists until
        everybody has `hop` new frames)."""
        out: list[list[PriorFrame]] = [[] for _ in self.people]
        while all(len(p.t) - p.emitted >= self.hop for p in self.people):
            for k, frames in enumerate(self._step()):
                out[k] += frames
        return out

    def flush(self) -> list[list[PriorFrame]]:
        """At the end of a recording: `ready()`, then the last frames that did not fill a hop."""
        out = self.ready()
        if all(len(p.t) > p.emitted for p in self.people):
            hop = self.hop
            self.hop = min(len(p.t) - p.emitted for p in self.people)
            for k, frames in enumerate(self._step()):
                out[k] += frames
            self.hop = hop
        return out

    def _features(self, p: _Person, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(p.t[lo:hi])
        ori, acc = np.stack(p.ori[lo:hi]), np.stack(p.acc[lo:hi])
        rows = p.rows[p.rows[:, 0] <= t[-1]]
        dist, mask = dense_distances(t, rows[:, 0], rows[:, 1].astype(np.int64), rows[:, 2].astype(np.int64), rows[:, 3])
        x = inputs(ori, acc, dist, mask)
        if len(rows):  # normalise by the median of every range seen so far, not of this window only
            present = dist[mask > 0]
            window_scale = float(np.median(present)) if present.size else 1.0
            x[:, 66:81] *= window_scale / float(np.median(rows[:, 3]))
        return x, ori

    def _step(self) -> list[list[PriorFrame]]:
        """Run the window ending `hop` frames past each person's last emitted frame."""

        feats, spans = [], []
        for p in self.people:
            hi = p.emitted + self.hop
            lo = max(0, hi - self.window)
            feats.append(self._features(p, lo, hi))
            spans.append((lo, hi))
        width = max(x.shape[0] for x, _ in feats)
        batch = np.stack([np.pad(x, ((0, width - len(x)), (0, 0))) for x, _ in feats])
        raw = estimate(self.model, batch, mirror=self.mirror)
        emitted = []
        for k, (p, (x, ori), (lo, hi)) in enumerate(zip(self.people, feats, spans)):
            n = len(x)
            # Only the new frames (and the one before them, the base of the integration) become priors.
            a = max(0, n - self.hop - 1)
            t = np.asarray(p.t[lo + a:hi])
            prior = to_prior(p.pid, t, ori[a:], {key: v[k, a:n] for key, v in raw.items()}, self.body,
                             self.ck.get("sigma_scale"))
            first = len(t) - self.hop  # index of the first new frame: 1, or 0 at the very start
            rot = ori[a:, PELVIS]
            p.imu.fit(rot[first:], prior.sensor_offsets[first:, PELVIS])
            frames = []
            for i in range(first, len(t)):
                f = PriorFrame.of(prior, i)
                f.trans = p.trans + (prior.trans[i] - prior.trans[max(first - 1, 0)])
                f.imu_trans = p.imu.root(t[i], p.pos[lo + a + i], rot[i])
                frames.append(f)
            p.trans = frames[-1].trans
            p.emitted = hi
            emitted.append(frames)
        return emitted

