"""A recording replayed through a `GroupTracker` as if live: the one driver behind
`gipgraph solve --method isam2` (priors computed over the whole recording, `track_session`)
and `--live` (the network stepped as the frames arrive, `pipeline.solve_live`).

The first person's frames are the clock. At each tick a feed hands over everybody's new prior
frames and the time up to which ranges go with them; the ranges measured up to then go to
`update` in the same call, and what it answers is kept for each person's newest frame.
"""

from __future__ import annotations

import time
from typing import Callable, Protocol, Sequence

import numpy as np

from gipgraph.graph.config import SolverConfig
from gipgraph.graph.ranges import Ranges
from gipgraph.priors import PersonPrior, PriorFrame


class Feed(Protocol):
    def until(self, t: float, last: bool) -> tuple[list[list[PriorFrame]], float]:
        """Every person's new prior frames up to time `t` (all that are left when `last`) and
        the time up to which ranges belong with them."""


class PriorFeed:
    """Frames of priors computed beforehand; ranges go up to the tick's time (all at the end),
    or `range_lag_s` behind it: ranges that reach the host late over their own link (studies)."""

    def __init__(self, priors: Sequence[PersonPrior], range_lag_s: float = 0.0) -> None:
        self.priors, self.fed, self.range_lag_s = list(priors), [0] * len(priors), range_lag_s

    def until(self, t: float, last: bool) -> tuple[list[list[PriorFrame]], float]:
        frames = []
        for p, pr in enumerate(self.priors):
            hi = len(pr.t) if last else int(np.searchsorted(pr.t, t, side="right"))
            frames.append([PriorFrame.of(pr, j) for j in range(self.fed[p], hi)])
            self.fed[p] = hi
        return frames, np.inf if last else t - self.range_lag_s


def replay(clock: np.ndarray, feed: Feed, ranges: Ranges, tracker,
           progress: Callable[[int, int], None] | None = None) -> list[np.ndarray]:
    """Drive `tracker` (a GroupTracker) through `clock` from `feed`, with the rows of `ranges`
    measured up to each tick's range time. Returns per person (n_fed, 3): what `update`
    answered for each frame as it arrived (NaN where a newer frame came in the same call)."""
    ranges = ranges.by_time()
    answers: list[dict[int, np.ndarray]] = [{} for _ in tracker.ids]
    fed, r_fed = [0] * len(tracker.ids), 0
    for i, t in enumerate(clock):
        frames, until = feed.until(float(t), i == len(clock) - 1)
        if any(frames):
            r_hi = int(np.searchsorted(ranges.t, until, side="right"))
            out = tracker.update(frames, ranges.select(slice(r_fed, r_hi)))
            r_fed = r_hi
            for p, new in enumerate(frames):
                fed[p] += len(new)
                if fed[p]:
                    answers[p][fed[p] - 1] = out[p]
        if progress is not None:
            progress(i + 1, len(clock))
    online = [np.full((n, 3), np.nan) for n in fed]
    for p, given in enumerate(answers):
        for j, x in given.items():
            online[p][j] = x
    return online


def track_session(priors: list[PersonPrior], ranges: Ranges, anchors: np.ndarray, cfg: SolverConfig,
                  covariance: bool = True, progress: Callable[[int, int], None] | None = None):
    """The priors replayed through a GroupTracker. Returns a graph.solve.Solution of the final
    (smoothed) estimate, with `online` (what `update` answered at each frame) and the per-call
    update times in its stats."""
    from gipgraph.graph.tracker import GroupTracker

    t_start = time.perf_counter()
    tracker = GroupTracker([p.id for p in priors], cfg, anchors, covariances=covariance, journal=False)  # never saved
    online = replay(priors[0].t, PriorFeed(priors), ranges, tracker, progress)
    online_s = time.perf_counter() - t_start
    sol = tracker.solution(priors, tracker.finish(), covariance)
    sol.stats.update(graph_s=time.perf_counter() - t_start, online_s=online_s)
    sol.online = online
    return sol
