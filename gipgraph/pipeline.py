"""Session -> priors -> fusion method -> result: the job behind `gipgraph solve`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from gipgraph.config import to_toml
from gipgraph.graph.config import SolverConfig
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.io.errors import FileFormatError
from gipgraph.io.result import PersonResult, Result
from gipgraph.priors import PersonPrior, PriorNoise, oracle_priors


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
    (the mean-pose baseline, for pose comparisons)."""
    try:
        if kind == "oracle":
            return oracle_priors(session, PriorNoise(), seed, body)
        if kind in ("network", "mean"):
            from gipgraph.net.infer import mean_pose_priors, network_priors

            return (network_priors if kind == "network" else mean_pose_priors)(session, body, weights)
    except FileFormatError as exc:
        raise FileFormatError(source, exc.field, exc.problem) from None
    raise FileFormatError(source, "--prior", f"{kind!r}: expected oracle, network or mean")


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
    anchor_names = list(session.anchors)
    anchors = np.array([session.anchors[a] for a in anchor_names], dtype=np.float64).reshape(-1, 3)
    t0 = time.perf_counter()
    covs: list = [None] * len(priors)
    stats: dict = {}
    if method == Method.NONE:
        trans = _none(priors, session, source)
    else:
        ranges = resolve_ranges(session, ids, anchor_names, source)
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
               source: object = "<session>") -> tuple[list, SolveReport]:
    """The live pipeline on a recording: network priors emitted as the frames arrive
    (gipgraph.net.live.LivePriors) straight into the online tracker. Returns (priors, report)."""
    from gipgraph.net.live import replay

    priors, sol = replay(session, body, cfg, weights, covariance=covariance, source=source)
    return priors, report(priors, sol.trans, sol.trans_cov, Method.ISAM2, cfg, sol.stats)
