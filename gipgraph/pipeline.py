"""Session -> priors -> fusion method -> result: the job behind `gipgraph solve`.

`solve_session` is the one entry point (CLI, batch, notebooks): it returns a complete `Result`,
ready for `write_result`. `evaluate_result` scores a result against a session's truth.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from gipgraph.config import to_toml
from gipgraph.graph.config import SolverConfig
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.io.errors import FileFormatError
from gipgraph.io.result import PersonResult, Result
from gipgraph.priors import PersonPrior, PriorNoise, oracle_priors

log = logging.getLogger(__name__)


class Method(str, Enum):
    GRAPH = "graph"
    ISAM2 = "isam2"
    LBFGS = "lbfgs"
    NONE = "none"


@dataclass
class SolveReport:
    result: Result
    stats: dict = field(default_factory=dict)


def select_people(session, n: int | None, source: object):
    if n is None:
        return session
    if n < 1 or n > len(session.people):
        raise FileFormatError(source, "/people", f"--people {n}: the session has {len(session.people)} people")
    session.people = session.people[:n]
    return session


def make_priors(session, kind: str, seed: int, body, source: object, weights: str | None = None) -> list[PersonPrior]:
    """Per-person priors: `oracle` (truth + prior noise), `network` (the S4 estimator) or `mean`
    (the mean-pose baseline, for pose comparisons), each with the root motion of its pelvis IMU
    (`imu_trans`, gipgraph/inertial.py)."""
    try:
        if kind == "oracle":
            return oracle_priors(session, PriorNoise(), seed, body)
        if kind in ("network", "mean"):
            from gipgraph.net.infer import mean_pose_priors, network_priors

            return (network_priors if kind == "network" else mean_pose_priors)(session, body, weights)
    except FileFormatError as exc:
        raise FileFormatError(source, exc.field, exc.problem) from None
    raise FileFormatError(source, "--prior", f"{kind!r}: expected oracle, network or mean")


def solve_session(session, people: int | None = None, prior: str = "network", method: str = "graph",
                  config=None, *, seed: int = 0, covariance: bool = True, weights: str | None = None,
                  live: bool = False, body=None) -> Result:
    """Solve one recording: a `Session` or the path of a session file -> a complete `Result`.

    people: track the first N people (default all). prior: "network" (the shipped or `weights`
    checkpoint), "oracle" (truth + prior noise, seeded by `seed`; studies only) or "mean".
    method: "graph" (batch), "isam2" (the online tracker replayed; `live=True` runs the network
    live too), "lbfgs" (the paper's) or "none" (priors at the true start). config: a
    SolverConfig, a solver TOML path, or None for configs/solver.toml. `result.timings` holds
    total_s, network_s, graph_s and the method's numeric statistics (ranges_used, outliers, ...).
    Errors in the input raise FileFormatError naming the file (or "<session>") and field.
    """
    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.result import file_sha256
    from gipgraph.io.session import read_session
    from gipgraph.runtime import progress

    t0 = time.perf_counter()
    source = str(session) if isinstance(session, (str, Path)) else "<session>"
    sha = ""
    if isinstance(session, (str, Path)):
        path, session = session, read_session(session)
        sha = file_sha256(path)
    if live and (Method(method) != Method.ISAM2 or prior != "network"):
        raise ValueError("live=True needs method='isam2' and prior='network'")
    cfg = config if isinstance(config, SolverConfig) else load_solver_config(config)
    body = body or load_body_model()
    session = select_people(session, people, source)
    steps = progress(total=2, desc="solve", unit="step")
    t1 = time.perf_counter()
    if live:  # network and tracker interleaved, frame by frame: the network's time is measured inside
        priors, rep = solve_live(session, body, cfg, weights, covariance, source)
        network_s = rep.stats["network_s"]
        steps.update(1)
    else:
        priors = make_priors(session, prior, seed, body, source, weights)
        network_s = time.perf_counter() - t1
        log.info("%s: %s priors of %d people in %.2f s", source, prior, len(priors), network_s)
        steps.update(1)
        rep = solve(session, priors, Method(method), cfg, source, covariance=covariance)
    steps.update(1)
    steps.close()
    result = rep.result
    result.prior, result.session_sha256 = prior, sha
    numeric = {k: v for k, v in rep.stats.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    result.timings = {**numeric, "total_s": time.perf_counter() - t0, "network_s": network_s,
                      "graph_s": rep.stats.get("graph_s", 0.0)}
    log.info("%s: %s in %.2f s (%s)", source, method, result.timings["graph_s"],
             ", ".join(f"{k} {v:.3g}" for k, v in numeric.items() if k != "graph_s"))
    return result


def evaluate_result(result, truth, body=None, with_pose: bool = True) -> dict:
    """Metrics of a result (a `Result` or a result file's path) against the truth of a session
    (a `Session` or its path), as `gipgraph eval --json` writes them (shared/FORMATS.md)."""
    from gipgraph.body import load_body_model
    from gipgraph.constants import WORKING_FPS
    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session
    from gipgraph.metrics import evaluate, tracks, truth_tracks
    from gipgraph.net.infer import imu_rate

    truth_source = str(truth) if isinstance(truth, (str, Path)) else "<session>"
    result = read_result(result) if isinstance(result, (str, Path)) else result
    truth = truth_tracks(read_session(truth) if isinstance(truth, (str, Path)) else truth)
    pred = tracks(result.people)
    missing = [pid for pid in pred if pid not in truth]
    if missing:
        raise FileFormatError(truth_source, f"/people/{missing[0]}/truth", "missing: cannot evaluate this person")
    fps = imu_rate(result.people[0].t, WORKING_FPS)
    return evaluate(pred, truth, body or load_body_model(), fps, with_pose)


def _anchors(session) -> np.ndarray:
    """The session's anchor positions (A, 3), in /anchors order (the order of `Session.columns`)."""
    return np.array(list(session.anchors.values()), dtype=np.float64).reshape(-1, 3)


def _none(priors, session, source) -> list[np.ndarray]:
    """Priors alone, each placed at its true start position."""
    out = []
    for pr, p in zip(priors, session.people):
        if p.truth is None:
            raise FileFormatError(source, f"/people/{p.id}/truth", "missing: --method none places priors at the true start")
        out.append(pr.trans + (p.truth.trans[0] - pr.trans[0]))
    return out


def solve(session, priors: list[PersonPrior], method: Method, cfg: SolverConfig, source: object = "<session>",
          covariance: bool = True) -> SolveReport:
    """Fuse the priors with the session's ranges by `method`."""
    from gipgraph.baselines.lbfgs import solve_lbfgs
    from gipgraph.graph.solve import solve_graph
    from gipgraph.graph.tracker import track_session

    ids = [p.id for p in priors]
    anchors = _anchors(session)
    t0 = time.perf_counter()
    covs: list = [None] * len(priors)
    stats: dict = {}
    if method == Method.NONE:
        trans = _none(priors, session, source)
    else:
        ranges = resolve_ranges(session, ids, source)
        stats["ranges_used"] = int(len(ranges))
        if method in (Method.GRAPH, Method.ISAM2):
            run = solve_graph if method == Method.GRAPH else track_session
            sol = run(priors, ranges, anchors, cfg, covariance=covariance)
            trans, covs, stats = sol.trans, sol.trans_cov, {**stats, **sol.stats}
        else:
            trans = solve_lbfgs(priors, ranges)
    graph_s = time.perf_counter() - t0
    stats.setdefault("graph_s", graph_s)
    stats["method_s"] = graph_s
    return report(priors, trans, covs, method, cfg, stats)


def report(priors: list[PersonPrior], trans: list[np.ndarray], covs: list, method: Method, cfg: SolverConfig,
           stats: dict) -> SolveReport:
    """The result of a fusion: per person the prior's pose, the fused trans and sensors."""
    people = [PersonResult(pr.id, pr.t, pr.pose, tr, tr[:, None] + pr.sensor_offsets, pr.trans, pr.sensors, cov)
              for pr, tr, cov in zip(priors, trans, covs)]
    return SolveReport(Result(people, method.value, "", to_toml(cfg)), stats)


def solve_live(session, body, cfg: SolverConfig, weights: str | None = None, covariance: bool = True,
               source: object = "<session>", hop: int = 10) -> tuple[list, SolveReport]:
    """The live pipeline on a recording: network priors emitted as the frames arrive
    (gipgraph.net.live.LivePriors) straight into the online tracker. Returns (priors, report)."""
    priors, sol = _replay(session, body, cfg, weights, hop, covariance, source)
    return priors, report(priors, sol.trans, sol.trans_cov, Method.ISAM2, cfg, sol.stats)


def _replay(session, body, cfg: SolverConfig, weights: str | None, hop: int, covariance: bool, source: object):
    """A recording replayed as if live through LivePriors and a GroupTracker: each IMU frame of
    the first person's clock is pushed (with everybody's frames and ranges up to it), priors are
    emitted every `hop` frames and go straight to `GroupTracker.update`. Returns (the emitted
    priors as PersonPriors, the tracker's Solution; stats as track_session's, with network_s,
    the time spent in the network)."""
    import time

    from gipgraph.constants import WORKING_FPS
    from gipgraph.graph.ranges import resolve_ranges
    from gipgraph.graph.tracker import GroupTracker
    from gipgraph.net.infer import imu_rate
    from gipgraph.net.live import LivePriors
    from gipgraph.priors import stack_frames

    for person in session.people:
        rate = imu_rate(person.t, WORKING_FPS)
        if abs(rate - WORKING_FPS) > 0.05 * WORKING_FPS:
            raise FileFormatError(source, f"/people/{person.id}/imu/t", f"{rate:.1f} Hz: --live runs the network at "
                                  f"{WORKING_FPS:g} Hz only (without --live, other rates are resampled)")
    ids = list(session.ids)
    anchors = _anchors(session)
    ranges = resolve_ranges(session, ids, source)
    ranges = ranges.by_time()
    own = [np.stack(rows, axis=1) for rows in session.own_ranges()]
    live, tracker = LivePriors(ids, body, weights, hop), GroupTracker(ids, cfg, anchors, covariances=covariance)
    emitted: list[list] = [[] for _ in ids]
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
    sol = tracker.solution(priors, trans, covariance)
    sol.stats.update(graph_s=time.perf_counter() - t_start - network_s, network_s=network_s)
    return priors, sol
