"""The network prior, live: IMU frames and same-person ranges in, `PriorFrame`s out.

`LivePriors` keeps each person's recent frames and, every `hop` frames, runs the estimator once
on the last `window` frames of everybody (one batch) and emits priors for the `hop` newest of
them. Every emitted frame thus had at least window - hop frames of context, never more than the
training window (the network's regime: see `infer.predict`). The latency is at most `hop` frames
(hop 10 at 60 Hz: 0.17 s). Two things differ from the offline prior, both causal versions of it:
distances are normalised by the median of the ranges seen so far (offline: of the whole
recording), and a pair's distance after its newest range holds that range's value.

Feed its output to `GroupTracker.update`: together they are the live pipeline. Frames must come at
the network's rate (60 Hz); `network_priors` resamples other rates offline, this class refuses them.
"""

from __future__ import annotations

import numpy as np

from gipgraph.constants import WORKING_FPS
from gipgraph.graph.tracker import PriorFrame
from gipgraph.net.features import dense_distances, inputs
from gipgraph.net.infer import context_window, load_estimator, predict, to_prior
from gipgraph.rotations import quat_to_matrix

_RANGE_MEMORY = 20_000  # newest same-person rows kept per person (the normalising median uses them)


class _Person:
    def __init__(self, pid: str) -> None:
        self.pid = pid
        self.t: list[float] = []
        self.ori: list[np.ndarray] = []  # (6, 3, 3) sensor to world
        self.acc: list[np.ndarray] = []  # (6, 3) world
        self.rows = np.zeros((0, 4))  # same-person ranges: t, sensor a, sensor b, d
        self.emitted = 0
        self.trans = np.zeros(3)  # integrated root translation at the last emitted frame


class LivePriors:
    """Per-person S4 estimator run as the data arrive, for any number of people."""

    def __init__(self, ids: list[str], body, weights: str | None = None, hop: int = 10) -> None:
        self.model, self.ck = load_estimator(weights)
        self.window = context_window(self.ck) or 200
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
        if len(p.t) == 20 and abs(19.0 / (t - p.t[0]) - WORKING_FPS) > 0.05 * WORKING_FPS:
            raise ValueError(f"person {p.pid!r}: IMU at {19.0 / (t - p.t[0]):.1f} Hz; LivePriors runs the network "
                             f"at its training rate, {WORKING_FPS:g} Hz: resample before pushing")
        p.t.append(float(t))
        p.ori.append(quat_to_matrix(np.asarray(ori, dtype=np.float64)))
        p.acc.append(np.asarray(acc, dtype=np.float64))
        if ranges is not None and len(ranges):
            p.rows = np.concatenate([p.rows, np.asarray(ranges, dtype=np.float64).reshape(-1, 4)])[-_RANGE_MEMORY:]
        keep = 2 * self.window  # frames older than any window to come are dropped
        if len(p.t) > keep:
            drop = len(p.t) - keep
            p.t, p.ori, p.acc = p.t[drop:], p.ori[drop:], p.acc[drop:]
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
        raw = predict(self.model, batch)
        emitted = []
        for k, (p, (x, ori), (lo, hi)) in enumerate(zip(self.people, feats, spans)):
            n = len(x)
            # Only the new frames (and the one before them, the base of the integration) become priors.
            a = max(0, n - self.hop - 1)
            t = np.asarray(p.t[lo + a:hi])
            prior = to_prior(p.pid, t, ori[a:], {key: v[k, a:n] for key, v in raw.items()}, self.body,
                             self.ck.get("sigma_scale"))
            first = len(t) - self.hop  # index of the first new frame: 1, or 0 at the very start
            frames = []
            for i in range(first, len(t)):
                f = PriorFrame.of(prior, i)
                f.trans = p.trans + (prior.trans[i] - prior.trans[max(first - 1, 0)])
                frames.append(f)
            p.trans = frames[-1].trans
            p.emitted = hi
            emitted.append(frames)
        return emitted


def replay(session, body, cfg, weights: str | None = None, hop: int = 10, covariance: bool = True,
           source: object = "<session>"):
    """A recording replayed as if live through LivePriors and a GroupTracker: each IMU frame of
    the first person's clock is pushed (with everybody's frames and ranges up to it), priors are
    emitted every `hop` frames and go straight to `GroupTracker.update`. Returns (the emitted
    priors as PersonPriors, the tracker's Solution; stats as track_session's, with network_s,
    the time spent in the network)."""
    import time

    from gipgraph.graph.ranges import resolve_ranges
    from gipgraph.graph.solve import Solution, frame_covariances
    from gipgraph.graph.tracker import GroupTracker, stack_frames
    from gipgraph.net.data import same_person_rows

    from gipgraph.io.errors import FileFormatError

    for person in session.people:
        rate = 1.0 / float(np.median(np.diff(person.t))) if len(person.t) > 1 else WORKING_FPS
        if abs(rate - WORKING_FPS) > 0.05 * WORKING_FPS:
            raise FileFormatError(source, f"/people/{person.id}/imu/t", f"{rate:.1f} Hz: --live runs the network at "
                                  f"{WORKING_FPS:g} Hz only (without --live, other rates are resampled)")
    ids = list(session.ids)
    anchor_names = list(session.anchors)
    anchors = np.array([session.anchors[a] for a in anchor_names], dtype=np.float64).reshape(-1, 3)
    ranges = resolve_ranges(session, ids, anchor_names, source)
    ranges = ranges.select(np.argsort(ranges.t, kind="stable"))
    own = [np.stack(same_person_rows(session, k), axis=1) for k in range(len(ids))]
    live, tracker = LivePriors(ids, body, weights, hop), GroupTracker(ids, cfg, anchors)
    emitted: list[list[PriorFrame]] = [[] for _ in ids]
    fed, own_fed, r_fed, network_s = [0] * len(ids), [0] * len(ids), 0, 0.0
    t_start = time.perf_counter()
    clock = session.people[0].t
    for i, t in enumerate(clock):
        for k, person in enumerate(session.people):
            hi = len(person.t) if i == len(clock) - 1 else int(np.searchsorted(person.t, t, side="right"))
            for j in range(fed[k], hi):
                r_hi = int(np.searchsorted(own[k][:, 0], person.t[j], side="right"))
                live.push(k, person.t[j], person.ori[j], person.acc[j], own[k][own_fed[k]:r_hi])
                own_fed[k] = r_hi
            fed[k] = hi
        t_net = time.perf_counter()
        frames = live.flush() if i == len(clock) - 1 else live.ready()
        network_s += time.perf_counter() - t_net
        if any(frames):
            newest = min(f[-1].t for f in frames if f)
            r_hi = int(np.searchsorted(ranges.t, newest, side="right"))
            tracker.update(frames, ranges.select(slice(r_fed, r_hi)))
            r_fed = r_hi
            for k, f in enumerate(frames):
                emitted[k] += f
    trans = tracker.finish()
    priors = [stack_frames(pid, frames) for pid, frames in zip(ids, emitted)]
    covs = [None] * len(ids)
    if covariance and (kf_covs := tracker.root_covariances()) is not None:
        covs = frame_covariances(priors, tracker._keyframes(), kf_covs)
    ms = np.asarray(tracker.update_ms)
    stats = {"graph_s": time.perf_counter() - t_start - network_s, "network_s": network_s,
             "keyframes": len(tracker.kf_t), "ranges_used": tracker.rows_used, "updates": len(ms),
             "update_ms_mean": float(ms.mean()), "update_ms_p95": float(np.percentile(ms, 95)),
             "update_ms_max": float(ms.max())}
    return priors, Solution(trans, covs, tracker.offsets, stats)
