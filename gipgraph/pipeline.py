"""Session -> priors -> fusion method -> result: the job behind `gipgraph solve`.

`solve_session` is the one entry point (CLI, batch, notebooks): it returns a complete `Result`,
ready for `write_result`. Underneath, `synchronised_priors` puts each person's IMU clock on the
UWB clock (gipgraph/clocks.py) and `make_priors` builds each person's prior, `solve` fuses
the priors with the session's ranges by a `Method` (its function from `fuser`) into a
`graph.solve.Solution`, and `make_result` is the one place a Result is assembled. A session
that cannot serve the job raises `errors.SessionError` naming the field; the caller who opened
the file names it (`errors.naming`).
"""

from __future__ import annotations

import logging
import time
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from gipgraph.config import to_toml
from gipgraph.errors import SessionError
from gipgraph.graph.config import PoseFitConfig, SolverConfig
from gipgraph.graph.ranges import Ranges, resolve_ranges
from gipgraph.io.result import PersonResult, Result
from gipgraph.priors import PersonPrior, PriorNoise, oracle_priors, still_across_gaps

if TYPE_CHECKING:
    from gipgraph.graph.solve import Solution

log = logging.getLogger(__name__)


class Method(str, Enum):
    GRAPH = "graph"  # batch factor graph (graph/solve.py)
    ISAM2 = "isam2"  # the online tracker, replayed (graph/replay.py)
    LBFGS = "lbfgs"  # the paper's fusion (baselines/lbfgs.py)
    NONE = "none"  # no fusion: each prior placed at its true start (needs truth)


# priors, ranges, anchors (A, 3), config, covariance -> Solution
Fuser = Callable[[list[PersonPrior], Ranges, np.ndarray, SolverConfig, bool], "Solution"]


def fuser(method: Method) -> Fuser:
    """The function behind each method that fuses ranges (every one but Method.NONE)."""
    from gipgraph.baselines.lbfgs import lbfgs_solution
    from gipgraph.graph.replay import track_session
    from gipgraph.graph.solve import solve_graph

    return {Method.GRAPH: solve_graph, Method.ISAM2: track_session, Method.LBFGS: lbfgs_solution}[method]


def select_people(session, n: int | None):
    """The session with its first `n` people only (all for None)."""
    if n is None:
        return session
    if n < 1 or n > len(session.people):
        raise SessionError("/people", f"{n} people asked for; the session has {len(session.people)}")
    session.people = session.people[:n]
    return session


def make_priors(session, kind: str, seed: int, body, weights: str | None = None,
                pose: PoseFitConfig | None = None, raw: list[PersonPrior] | None = None) -> list[PersonPrior]:
    """Per-person priors: `oracle` (truth + prior noise, seeded by `seed`), `network` (the S4
    estimator of `weights`, default the shipped one) or `mean` (the mean-pose baseline, for pose
    comparisons), each with the root motion of its pelvis IMU (`imu_trans`, gipgraph/inertial.py).
    The network's and the mean pose are fitted to each person's IMU orientations and same-person
    ranges (gipgraph/pose_fit.py, settings `pose`, default PoseFitConfig()), and their root motion
    then taken from every IMU (`pose.inertial_sensors`); the oracle's is truth.
    raw: the `source_priors` of this session already made (not made again)."""
    from gipgraph.pose_fit import fitted_priors

    raw = source_priors(session, kind, seed, body, weights) if raw is None else raw
    return raw if kind == "oracle" else fitted_priors(raw, session, body, pose or PoseFitConfig())


def source_priors(session, kind: str, seed: int, body, weights: str | None = None,
                  gap_s: float = SolverConfig.gap_s) -> list[PersonPrior]:
    """The priors as their source gives them, before any pose fit (`make_priors`); `gap_s`: the
    steps in an IMU stream that are gaps (the network's resampling does not cross them)."""
    if kind == "oracle":
        return oracle_priors(session, PriorNoise(), seed, body)
    if kind == "network":
        from gipgraph.net.infer import network_priors

        return network_priors(session, body, weights, gap_s)
    if kind == "mean":
        from gipgraph.net.infer import mean_pose_priors

        return mean_pose_priors(session, body, weights)
    raise ValueError(f"prior {kind!r}: expected oracle, network or mean")


def synchronised_priors(session, kind: str, seed: int, body, weights: str | None, cfg: SolverConfig):
    """`make_priors` on the session with its frame stamps made steady (`clocks.regularised`,
    cfg.clock.regular_stamps) and put on the UWB clock first (cfg.clock, gipgraph/clocks.py:
    each person's IMU clock offset and drift from where their IMUs put their sensors against
    their same-person ranges; up to cfg.clock.passes rounds, each on the priors of the last, as
    a network whose inputs were misaligned leans toward the ranges' timing). Returns (that
    session, its priors, the ClockFit of each person by id); the session as it came (its stamps
    steadied) where the estimate is off or finds nothing to correct."""
    from gipgraph.clocks import ClockFit, estimate_offsets, regularised, synchronised
    from gipgraph.geometry import frames_spanning
    from gipgraph.pose_fit import imu_bone_sensors, shape_basis
    from gipgraph.rotations import quat_to_matrix

    if cfg.clock.regular_stamps:
        session = regularised(session)
    raw = source_priors(session, kind, seed, body, weights, cfg.gap_s)
    fits = {p.id: ClockFit() for p in session.people}
    if not cfg.clock.estimate:
        return session, make_priors(session, kind, seed, body, weights, cfg.pose, raw), fits
    shape = shape_basis(body)
    oris = [quat_to_matrix(np.asarray(p.ori, dtype=np.float64)) for p in session.people]  # no round moves them
    # the network's guessed joints lean toward the ranges' timing: averaged (the oracle's read no ranges)
    smooth = [frames_spanning(p.t, cfg.clock.pose_smooth_s if kind == "network" else 0.0) for p in session.people]
    for _ in range(cfg.clock.passes):
        sensors = [imu_bone_sensors(pr.pose, ori, shape, k) for pr, ori, k in zip(raw, oris, smooth)]
        found = estimate_offsets(session, sensors, cfg.clock)
        if not any(fit.windows for fit in found.values()):
            break
        session = synchronised(session, found)
        fits = {pid: fits[pid] + fit for pid, fit in found.items()}
        raw = source_priors(session, kind, seed, body, weights, cfg.gap_s)  # the network reads the ranges with the IMUs
    for pid, fit in fits.items():
        if fit.windows:
            log.info("%s: IMU clock %+.1f ms against UWB (drift %+.0f ppm, %d windows)", pid,
                     1e3 * fit.offset_s, 1e6 * fit.drift, fit.windows)
    return session, make_priors(session, kind, seed, body, weights, cfg.pose, raw), fits


def solve_session(session, people: int | None = None, prior: str = "network", method: str = "graph",
                  config=None, *, seed: int = 0, covariance: bool = True, weights: str | None = None,
                  live: bool = False, body=None) -> Result:
    """Solve one recording: a `Session` or the path of a session file -> a complete `Result`.

    people: track the first N people (default all). prior: "network" (the shipped or `weights`
    checkpoint), "oracle" (truth + prior noise, seeded by `seed`; studies only) or "mean".
    method: a `Method` value. live: run the network as the frames arrive (isam2 and the network
    prior only). config: a SolverConfig, a solver TOML path, or None for the defaults.
    `result.timings` holds total_s, network_s, graph_s and the method's statistics
    (ranges_used, outliers, ...). A file that cannot be read raises FileFormatError naming it;
    a session that cannot serve the job, SessionError naming the field.
    """
    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.result import file_sha256
    from gipgraph.io.session import read_session
    from gipgraph.runtime import progress

    t0 = time.perf_counter()
    name, sha = str(session) if isinstance(session, (str, Path)) else "<session>", ""
    if isinstance(session, (str, Path)):
        path, session = session, read_session(session)
        sha = file_sha256(path)
    method = Method(method)
    if live and (method != Method.ISAM2 or prior != "network"):
        raise ValueError("live=True needs method='isam2' and prior='network'")
    cfg = config if isinstance(config, SolverConfig) else load_solver_config(config)
    body = body or load_body_model()
    session = select_people(session, people)
    steps = progress(total=2, desc="solve", unit="step")
    if live:  # network and tracker interleaved, frame by frame: the network's time is measured inside
        priors, sol, stamps, written = solve_live(session, body, cfg, weights, covariance)
        network_s = sol.stats["network_s"]
        steps.update(1)
    else:
        t1 = time.perf_counter()
        session, dead = _without_dead(session, cfg.dead_s, name)
        stamps, written = [p.t for p in session.people], None  # the dead spans are out of the priors already
        synced, priors, fits = synchronised_priors(session, prior, seed, body, weights, cfg)
        network_s = time.perf_counter() - t1
        log.info("%s: %s priors of %d people in %.2f s", name, prior, len(priors), network_s)
        steps.update(1)
        sol = solve(synced, priors, method, cfg, covariance=covariance)
        lags = [fit.largest(p.t) for p, fit in zip(session.people, fits.values()) if fit.windows]
        sol.stats.update(clock_people=float(len(lags)), clock_offset_ms_max=1e3 * max(lags, default=0.0),
                         dead_sensor_spans=float(dead))
    steps.update(1)
    steps.close()
    log.info("%s: %s in %.2f s (%s)", name, method.value, sol.stats["graph_s"],
             ", ".join(f"{k} {v:.3g}" for k, v in sol.stats.items() if k != "graph_s"))
    result = make_result(priors, sol, method, cfg, prior, sha, network_s=network_s,
                         total_s=time.perf_counter() - t0)
    for k, out in enumerate(result.people):
        out.t = stamps[k]  # on the person's own clock, as their IMU frames and truth are
        if written is not None:
            result.people[k] = out.cut(written[k])
    return result


def _without_dead(session, min_s: float, name: str):
    """(the session with its dead sensors dealt with (gipgraph/dead_sensors.py), how many dead
    spans it had); each span is logged."""
    from gipgraph.constants import SENSOR_NAMES
    from gipgraph.dead_sensors import dead_spans, without_dead

    spans = dead_spans(session, min_s)
    for s in spans:
        t = session.person(s.person).t
        log.warning("%s: %s's %s is dead from %.2f to %.2f s (its IMU repeats itself, its radio is silent)%s", name,
                    s.person, SENSOR_NAMES[s.sensor], t[s.first - 1], t[s.last],
                    {"drop": ": no prior there", "keep": "", "hold": ": held on the pelvis sensor"}[s.remedy])
    return without_dead(session, spans), len(spans)


def solve(session, priors: list[PersonPrior], method: Method, cfg: SolverConfig,
          covariance: bool = True) -> Solution:
    """Fuse the priors with the session's ranges by `method`; stats get graph_s (the fusion's
    own time where it reports one), method_s (all of it) and ranges_used."""
    t0 = time.perf_counter()
    if method == Method.NONE:
        sol = at_true_start(priors, session)
    else:
        ranges = resolve_ranges(session, [p.id for p in priors])
        priors = [still_across_gaps(p, cfg.gap_s) for p in priors]
        sol = fuser(method)(priors, ranges, _anchors(session), cfg, covariance)
        sol.stats.setdefault("ranges_used", len(ranges))
    elapsed = time.perf_counter() - t0
    sol.stats.setdefault("graph_s", elapsed)
    sol.stats["method_s"] = elapsed
    return sol


def make_result(priors: list[PersonPrior], sol: Solution, method: Method, cfg: SolverConfig, prior: str = "",
                session_sha256: str = "", **timings: float) -> Result:
    """The Result of a fusion: per person the prior's pose, the fused trans and sensors; the
    solution's stats and `timings` as its timings."""
    people = [PersonResult(pr.id, pr.t, pr.pose, tr, tr[:, None] + pr.sensor_offsets, pr.trans, pr.sensors, cov)
              for pr, tr, cov in zip(priors, sol.trans, sol.trans_cov)]
    return Result(people, method.value, prior, to_toml(cfg), session_sha256, {**sol.stats, **timings})


def at_true_start(priors: list[PersonPrior], session) -> Solution:
    """Method.NONE: the priors alone, each placed at its person's true start position."""
    from gipgraph.graph.solve import Solution

    out = []
    for pr, p in zip(priors, session.people):
        if p.truth is None:
            raise SessionError(f"/people/{p.id}/truth", "missing: the 'none' method places priors at the true start")
        out.append(pr.trans + (p.truth.trans[0] - pr.trans[0]))
    return Solution(out, [None] * len(priors), None)


def _anchors(session) -> np.ndarray:
    """The session's anchor positions (A, 3), in /anchors order (the order of `Session.columns`)."""
    return np.array(list(session.anchors.values()), dtype=np.float64).reshape(-1, 3)


def solve_live(session, body, cfg: SolverConfig, weights: str | None = None, covariance: bool = True,
               hop: int = 10, range_lag_s: float = 0.0
               ) -> tuple[list[PersonPrior], Solution, list[np.ndarray], list[np.ndarray]]:
    """The live pipeline on a recording: the network stepped as the frames arrive
    (gipgraph.net.live.LivePriors, fed by RecordingFeed), its priors straight into the online
    tracker (graph/replay.py); IMUs at another rate than the network's are put on its clock as
    their frames come (`LivePriors(resample=True)`: the priors, and the result, at 60 Hz);
    `range_lag_s`: every range handed over that long after the frames of its time (studies).
    Returns (the priors emitted, the tracker's Solution: its stats
    as track_session's, with network_s, the time spent in the network, apart from graph_s, and
    network_step_ms_p95 / _max, that of its steps that emitted frames;
    per person the IMU stamps of the priors' frames (none where the pelvis was found dead); per
    person a mask of the priors' frames to write: not those from a dead pelvis's death to where
    it was found, which went out as they read, so that the result leaves the whole span out, as
    the batch's does)."""
    from gipgraph.constants import WORKING_FPS
    from gipgraph.geometry import runs_at
    from gipgraph.graph.replay import replay
    from gipgraph.graph.tracker import GroupTracker
    from gipgraph.net.live import LivePriors, RecordingFeed

    ids = list(session.ids)
    ranges = resolve_ranges(session, ids)
    other_rate = not all(runs_at(p.t, WORKING_FPS) for p in session.people)  # put on the network's clock as they come
    live = LivePriors(ids, body, weights, hop, imu_bones=cfg.pose.enabled and cfg.pose.imu_bones, clock=cfg.clock,
                      dead_s=cfg.dead_s, resample=other_rate, gap_s=cfg.gap_s, range_wait_s=cfg.online_range_wait_s,
                      pose_fit=cfg.pose)
    feed = RecordingFeed(session, live, range_lag_s)
    tracker = GroupTracker(ids, cfg, _anchors(session), covariances=covariance, journal=False)  # replayed: never saved
    t_start = time.perf_counter()
    online = replay(session.people[0].t, feed, ranges, tracker)
    priors = feed.priors()
    sol = tracker.solution(priors, tracker.finish(), covariance)
    step_ms = np.asarray(feed.step_ms or [0.0])
    sol.stats.update(graph_s=time.perf_counter() - t_start - feed.network_s, network_s=feed.network_s,
                     network_step_ms_p95=float(np.percentile(step_ms, 95)), network_step_ms_max=float(step_ms.max()),
                     dead_sensor_spans=float(len(live.dead_found)))
    sol.online = online
    stamps = [live.stamps(k) for k in range(len(ids))]
    written = [np.ones(len(t), dtype=bool) for t in stamps]
    for pid, sensor, died, found in live.dead_found:
        if sensor == "pelvis":
            k = ids.index(pid)
            written[k] &= (stamps[k] <= died) | (stamps[k] >= found)
    return priors, sol, stamps, written
