"""Studies behind issue 3's claims, each a table from fresh procedural sessions.

- `outlier_study`: the same sessions with and without 20 % gross NLOS outliers on the
  between-person ranges (configs/noise/gipdb_outliers.toml), solved by the graph and by the
  paper's L-BFGS on identical inputs.
- `people_study`: one scene per seed with N people; every person's error as more people join
  (the paper's Table 3 trend: each extra person adds ranges to everyone).
Oracle prior throughout; numbers are means over seeds.
"""

from __future__ import annotations

import numpy as np

from gipgraph.graph.config import load_solver_config
from gipgraph.metrics import Track, evaluate
from gipgraph.pipeline import Method, make_priors, solve


def _metrics(session, method: Method, body, cfg) -> dict:
    """One solve (oracle prior, seed 0): mean rel_rmse_cm, mean Dist Err over 4-20 s, and
    pair12_cm, person 2's rel_rmse against person 1."""
    priors = make_priors(session, "oracle", 0, body, "<study>")
    report = solve(session, priors, method, cfg, covariance=False)
    pred = {p.id: Track(p.t, p.pose, p.trans) for p in report.result.people}
    truth = {p.id: Track(p.truth.t, p.truth.pose, p.truth.trans, p.truth.betas) for p in session.people}
    out = evaluate(pred, truth, body, 60.0, with_pose=False)
    dist = [v for v in out["mean"]["dist_err_cm"].values() if v is not None]
    return {"rel_rmse_cm": out["mean"]["rel_rmse_cm"], "dist_err_cm": float(np.mean(dist)) if dist else None,
            "pair12_cm": out["people"][session.people[1].id]["rel_rmse_cm"], "graph_s": report.stats.get("graph_s")}


def _sessions(n_people: int, duration: float, seed: int, noises: list[str], body, room_m: float):
    from gipgraph.motion import generate_scene
    from gipgraph.synth import load_noise, simulate_session

    motions = generate_scene(n_people, duration, seed, room_m=room_m, body=body)
    return [simulate_session(motions, load_noise(n), seed, body=body)[0] for n in noises]


def outlier_study(seeds: list[int], duration: float = 30.0) -> list[list]:
    """Rows: method, rel_rmse and Dist Err without / with outliers, growth in %."""
    from gipgraph.body import load_body_model

    body, cfg = load_body_model(), load_solver_config()
    acc = {(m, n): [] for m in (Method.GRAPH, Method.LBFGS) for n in ("gipdb", "gipdb_outliers")}
    for seed in seeds:
        for noise, session in zip(("gipdb", "gipdb_outliers"), _sessions(2, duration, seed, ["gipdb", "gipdb_outliers"], body, 10.0)):
            for m in (Method.GRAPH, Method.LBFGS):
                acc[(m, noise)].append(_metrics(session, m, body, cfg))
    rows = []
    for m in (Method.GRAPH, Method.LBFGS):
        clean = np.mean([x["rel_rmse_cm"] for x in acc[(m, "gipdb")]])
        dirty = np.mean([x["rel_rmse_cm"] for x in acc[(m, "gipdb_outliers")]])
        d0 = np.mean([x["dist_err_cm"] for x in acc[(m, "gipdb")]])
        d1 = np.mean([x["dist_err_cm"] for x in acc[(m, "gipdb_outliers")]])
        rows.append([m.value, float(clean), float(dirty), float(100 * (dirty / clean - 1)), float(d0), float(d1)])
    return rows


def people_study(counts: list[int], seeds: list[int], duration: float = 30.0) -> list[list]:
    """Rows: people, person 2's rel_rmse against person 1, mean rel_rmse, mean Dist Err, graph seconds.

    Per seed one scene of max(counts) people; each row tracks its first n, so the first two
    people are the same in every row and only the company changes.
    """
    import copy

    from gipgraph.body import load_body_model

    body, cfg = load_body_model(), load_solver_config()
    scenes = [_sessions(max(counts), duration, seed, ["gipdb"], body, 10.0)[0] for seed in seeds]
    rows = []
    for n in counts:
        runs = []
        for scene in scenes:
            session = copy.copy(scene)
            session.people = scene.people[:n]
            runs.append(_metrics(session, Method.GRAPH, body, cfg))
        rows.append([n] + [float(np.mean([r[k] for r in runs])) for k in ("pair12_cm", "rel_rmse_cm", "dist_err_cm", "graph_s")])
    return rows
