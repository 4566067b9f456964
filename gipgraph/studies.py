"""Studies behind issue 3's claims, each a table from fresh procedural sessions.

- `outlier_study`: the same sessions with and without 20 % gross NLOS outliers on the
  between-person ranges (configs/noise/gipdb_outliers.toml), solved by the graph and by the
  paper's L-BFGS on identical inputs.
- `people_study`: one scene per seed with N people; every person's error as more people join
  (the paper's Table 3 trend: each extra person adds ranges to everyone).
Oracle prior throughout; numbers are means over seeds. Each study takes a `cfg`
(`load_solver_config`'s, the defaults when None) for every solve it runs.
"""

from __future__ import annotations

import numpy as np

from gipgraph.evaluation import evaluate_priors, evaluate_result, online_rel_rmse_cm, prior_calibration
from gipgraph.graph.config import SolverConfig, load_solver_config
from gipgraph.metrics import mean_of, mean_std
from gipgraph.pipeline import Method, make_priors, make_result, solve
from gipgraph.priors import PriorNoise
from gipgraph.runtime import progress


def _solved(session, priors, method: Method, cfg, body):
    """One solve without covariances, and its translation metrics: (Solution, `evaluate`'s dict)."""
    sol = solve(session, priors, method, cfg, covariance=False)
    return sol, evaluate_result(make_result(priors, sol, method, cfg), session, body, with_pose=False)


def _metrics(session, method: Method, body, cfg) -> dict:
    """One solve (oracle prior, seed 0): mean rel_rmse_cm, mean Dist Err over 4-20 s, and
    pair12_cm, person 2's rel_rmse against person 1."""
    sol, out = _solved(session, make_priors(session, "oracle", 0, body), method, cfg, body)
    return {"rel_rmse_cm": out["mean"]["rel_rmse_cm"], "dist_err_cm": mean_of(out["mean"]["dist_err_cm"].values()),
            "dist_by_s": out["mean"]["dist_err_cm"],
            "pair12_cm": out["people"][session.people[1].id]["rel_rmse_cm"], "graph_s": sol.stats.get("graph_s")}


def _rel_rmse_cm(session, priors, method: Method, cfg, body) -> float:
    """The mean rel_rmse (cm) of one solve of the session with these priors."""
    return _solved(session, priors, method, cfg, body)[1]["mean"]["rel_rmse_cm"]


def _sessions(n_people: int, duration: float, seed: int, noises: list[str], body, room_m: float):
    from gipgraph.motion import generate_scene
    from gipgraph.synth import load_noise, simulate_session

    motions = generate_scene(n_people, duration, seed, room_m=room_m, body=body)
    return [simulate_session(motions, load_noise(n), seed, body=body)[0] for n in noises]


def outlier_study(seeds: list[int], duration: float = 30.0, cfg: SolverConfig | None = None) -> tuple[list[list], list[list]]:
    """Rows: method, rel_rmse and Dist Err without / with outliers ((mean, std) over seeds), growth
    of the mean in %; and per noise and method, Dist Err at each horizon (4, 8, 12, 16, 20 s),
    means over seeds."""
    from gipgraph.body import load_body_model

    body, cfg = load_body_model(), cfg or load_solver_config()
    acc = {(m, n): [] for m in (Method.GRAPH, Method.LBFGS) for n in ("gipdb", "gipdb_outliers")}
    for seed in progress(seeds, desc="study", unit="seed"):
        for noise, session in zip(("gipdb", "gipdb_outliers"), _sessions(2, duration, seed, ["gipdb", "gipdb_outliers"], body, 10.0)):
            for m in (Method.GRAPH, Method.LBFGS):
                acc[(m, noise)].append(_metrics(session, m, body, cfg))
    rows = []
    for m in (Method.GRAPH, Method.LBFGS):
        clean = mean_std(x["rel_rmse_cm"] for x in acc[(m, "gipdb")])
        dirty = mean_std(x["rel_rmse_cm"] for x in acc[(m, "gipdb_outliers")])
        d0 = mean_std(x["dist_err_cm"] for x in acc[(m, "gipdb")])
        d1 = mean_std(x["dist_err_cm"] for x in acc[(m, "gipdb_outliers")])
        rows.append([m.value, clean, dirty, float(100 * (dirty[0] / clean[0] - 1)), d0, d1])
    horizons = []
    for noise in ("gipdb", "gipdb_outliers"):
        for m in (Method.GRAPH, Method.LBFGS):
            runs = acc[(m, noise)]
            horizons.append([noise, m.value] + [mean_of(r["dist_by_s"][h] for r in runs) for h in runs[0]["dist_by_s"]])
    return rows, horizons



def people_study(counts: list[int], seeds: list[int], duration: float = 30.0, cfg: SolverConfig | None = None) -> list[list]:
    """Rows: people, then (mean, std) over seeds of person 2's rel_rmse against person 1, mean
    rel_rmse, mean Dist Err, graph seconds.

    Per seed one scene of max(counts) people; each row tracks its first n, so the first two
    people are the same in every row and only the company changes.
    """
    import copy

    from gipgraph.body import load_body_model

    body, cfg = load_body_model(), cfg or load_solver_config()
    scenes = [_sessions(max(counts), duration, seed, ["gipdb"], body, 10.0)[0] for seed in seeds]
    rows = []
    for n in counts:
        runs = []
        for scene in scenes:
            session = copy.copy(scene)
            session.people = scene.people[:n]
            runs.append(_metrics(session, Method.GRAPH, body, cfg))
        rows.append([n] + [mean_std(r[k] for r in runs) for k in ("pair12_cm", "rel_rmse_cm", "dist_err_cm", "graph_s")])
    return rows


def network_study(seeds: list[int], weights: str | None = None, duration: float = 30.0,
                  cfg: SolverConfig | None = None) -> dict:
    """Held-out procedural sessions (2 people, gipdb): pose metrics of the network (fitted to the
    sensors, gipgraph/pose_fit.py, as every solve uses it), of its raw answer (`unfitted`) and of
    the fitted mean-pose baseline, calibration of the network prior's sigmas (`evaluation.prior_calibration`,
    as for the real clips), inference time, and the solver's rel_rmse with network / oracle
    priors (graph, isam2 smoothed and live, lbfgs, on identical priors).
    Scalars are (mean, std) over seeds; the calibration fractions are means."""
    import time

    from gipgraph.body import load_body_model
    from gipgraph.net.infer import load_estimator, network_priors
    from gipgraph.pose_fit import fitted_priors

    body, cfg = load_body_model(), cfg or load_solver_config()
    model, _ = load_estimator(weights)
    acc: dict[str, list] = {}

    def add(key, value):
        acc.setdefault(key, []).append(value)

    for seed in progress(seeds, desc="study", unit="seed"):
        session = _sessions(2, duration, seed, ["gipdb"], body, 10.0)[0]
        model.clear_cache()  # each timing includes computing the S4 kernels
        t = time.perf_counter()
        unfitted = network_priors(session, body, weights)
        add("network_s", time.perf_counter() - t)
        t = time.perf_counter()
        net = fitted_priors(unfitted, session, body, cfg.pose)
        add("pose_fit_s", time.perf_counter() - t)
        mean = make_priors(session, "mean", seed, body, weights, cfg.pose)
        for name, priors in (("network", net), ("unfitted", unfitted), ("mean", mean)):
            m = evaluate_priors(priors, session, body)["mean"]
            for k in ("sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm", "jitter_km_s3"):
                add(f"{name}.{k}", m[k])
        for prior, person in zip(net, session.people):
            cal = prior_calibration(prior, person, body, cfg)
            add("off_cal", cal["off"])
            add("vel_cal", cal["vel"])
        for prior_name, priors in (("network", net), ("oracle", make_priors(session, "oracle", 0, body))):
            for method in (Method.GRAPH, Method.ISAM2, Method.LBFGS):
                sol, out = _solved(session, priors, method, cfg, body)
                add(f"{prior_name}.{method.value}.rel_rmse_cm", out["mean"]["rel_rmse_cm"])
                if method == Method.ISAM2:
                    add(f"{prior_name}.isam2.online_cm", online_rel_rmse_cm(sol.online, session))
    return {k: (np.mean(np.array(v), axis=0).tolist() if isinstance(v[0], tuple) else mean_std(v)) for k, v in acc.items()}


def _group_placements(n: int, rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """n people on a circle of radius 1.2 - 2 m (neighbours 1.5 - 3 m apart for 4), random headings."""
    radius, turn = rng.uniform(1.2, 2.0), rng.uniform(0, 2 * np.pi)
    return [(float(radius * np.cos(turn + 2 * np.pi * k / n)), float(radius * np.sin(turn + 2 * np.pi * k / n)),
             float(rng.uniform(-180, 180))) for k in range(n)]


def _pair_placements(rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """First person at the origin, the second 1.5 - 3 m away in a random direction; random headings."""
    gap, bearing = rng.uniform(1.5, 3.0), rng.uniform(-np.pi, np.pi)
    return [(0.0, 0.0, float(rng.uniform(-180, 180))),
            (float(gap * np.cos(bearing)), float(gap * np.sin(bearing)), float(rng.uniform(-180, 180)))]


def real_motion_study(folder: str, seeds: list[int], weights: str | None = None, noise: str = "gipdb",
                      pair_s: float = 12.0, cfg: SolverConfig | None = None) -> tuple[list[list], list[list]]:
    """Real clips through the network, and pair scenes of them through the graph.

    Per clip of `folder` (its split: validation or train, `motion.clips`), per seed: one
    person simulated with `noise`, the network prior's pose errors and calibration. Per pair of
    validation clips, per seed: both clips played to pair_s (short ones forwards and
    backwards), placed 1.5 - 3 m apart with random headings, solved by the graph with the
    network and with the oracle prior; and all validation clips in one scene (on a circle,
    neighbours 1.5 - 3 m apart for four), also by the online tracker; every scene also by the live
    pipeline (`solve --method isam2 --live`). Returns (clip rows, scene rows: name, network graph,
    oracle graph, network isam2 (None for pairs), network live) of (mean, std) cells.
    """
    from itertools import combinations

    from gipgraph.body import load_body_model
    from gipgraph.motion import load_amass
    from gipgraph.motion.augment import extend_to, placed
    from gipgraph.motion.clips import VALIDATION_CLIPS, split_clips
    from gipgraph.synth import load_noise, simulate_session

    body, cfg, model = load_body_model(), cfg or load_solver_config(), load_noise(noise)
    fit, val = split_clips(folder)
    keys = ("sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm")
    clip_rows = []
    for f in val + fit:
        motion = load_amass(f)
        runs = []
        for seed in seeds:
            session, _ = simulate_session([motion], model, seed, body=body)
            prior = make_priors(session, "network", seed, body, weights, cfg.pose)[0]
            m = evaluate_priors([prior], session, body)["mean"]
            cal = prior_calibration(prior, session.people[0], body, cfg)
            runs.append({**{k: m[k] for k in keys}, "off_1sigma": cal["off"][0], "vel_1sigma": cal["vel"][0]})
        split = "validation" if f.stem in VALIDATION_CLIPS else "train"
        clip_rows.append([f.stem, split] + [mean_std(r[k] for r in runs) for k in keys + ("off_1sigma", "vel_1sigma")])
    clips = {f.stem: extend_to(load_amass(f), int(pair_s * 60)) for f in val}

    def scene_rel(names, places, seed, runs):
        motions = placed([clips[n] for n in names], places, body)
        session, _ = simulate_session(motions, model, seed, body=body)
        return [_live_rel_rmse_cm(session, method, cfg, body, weights) if kind == "live" else
                _rel_rmse_cm(session, make_priors(session, kind, seed, body, weights, cfg.pose), method, cfg, body)
                for kind, method in runs]

    pair_rows = []
    runs = [("network", Method.GRAPH), ("oracle", Method.GRAPH), ("live", Method.ISAM2)]
    for a, b in combinations(sorted(clips), 2):
        rel = [scene_rel((a, b), _pair_placements(np.random.default_rng(seed)), seed, runs) for seed in seeds]
        row = [mean_std(r[i] for r in rel) for i in range(len(runs))]
        pair_rows.append([f"{a} + {b}"] + row[:2] + [(None, None)] + row[2:])
    if len(clips) > 2:  # everybody at once: the batch solve against the online tracker
        runs = [("network", Method.GRAPH), ("oracle", Method.GRAPH), ("network", Method.ISAM2), ("live", Method.ISAM2)]
        names = sorted(clips)
        rel = [scene_rel(names, _group_placements(len(names), np.random.default_rng(seed)), seed, runs) for seed in seeds]
        pair_rows.append([" + ".join(names)] + [mean_std(r[i] for r in rel) for i in range(len(runs))])
    return clip_rows, pair_rows


def _live_rel_rmse_cm(session, method: Method, cfg: SolverConfig, body, weights: str | None) -> float:
    """The mean rel_rmse (cm) of the live pipeline on the session (`solve --method isam2 --live`:
    the network stepped as the frames come, its pose fitted live, into the online tracker)."""
    from gipgraph.pipeline import solve_session

    result = solve_session(session, method=method.value, live=True, config=cfg, body=body, covariance=False,
                           weights=weights)
    return evaluate_result(result, session, body, with_pose=False)["mean"]["rel_rmse_cm"]


def overconfident_study(seeds: list[int], duration: float = 30.0, drift: float = 3.0,
                        cfg: SolverConfig | None = None) -> list[list]:
    """The oracle prior made `drift` times noisier in velocity (white noise, scale drift and its
    random walk), once with the sigmas it then states (honest) and once with the original
    oracle's sigmas (overconfident by that factor), solved by the graph with and without the
    prior check. Rows: sigmas, prior check, rel_rmse (mean, std) over seeds, in cm."""
    import dataclasses

    from gipgraph.body import load_body_model
    from gipgraph.priors import oracle_priors

    body, cfg = load_body_model(), cfg or load_solver_config()
    noisy = PriorNoise(vel_white=PriorNoise.vel_white * drift, scale_drift=PriorNoise.scale_drift * drift,
                       drift_walk=PriorNoise.drift_walk * drift)
    off = dataclasses.replace(cfg, prior_check=dataclasses.replace(cfg.prior_check, rounds=0))
    rel: dict[tuple[str, str], list] = {}
    for seed in progress(seeds, desc="study", unit="seed"):
        session = _sessions(2, duration, seed, ["gipdb"], body, 10.0)[0]
        honest = oracle_priors(session, noisy, seed, body)
        claimed = [dataclasses.replace(p, disp_sigma=p.disp_sigma / drift) for p in honest]
        for sig_name, priors in (("original (1x)", claimed), (f"honest ({drift:g}x)", honest)):
            for check_name, c in (("on", cfg), ("off", off)):
                rel.setdefault((sig_name, check_name), []).append(_rel_rmse_cm(session, priors, Method.GRAPH, c, body))
    return [[s, c, mean_std(v)] for (s, c), v in rel.items()]


def noise_sweep(conditions: dict[str, list[str]], solvers: dict[str, tuple[str, str, object]], seeds: list[int],
                people: int = 2, duration: float = 30.0, with_pose: bool = False) -> dict[tuple[str, str], list[dict]]:
    """The same procedural scenes under several noise models, each solved several ways: per
    (condition, solver) the `evaluate` means, one per seed. conditions: name -> `--set` overrides
    of the gipdb preset; solvers: name -> (prior kind, method, SolverConfig or None). Each cell is
    `gipgraph simulate --scene people --duration D --seed S --set ...`, `solve`, `eval`."""
    from gipgraph.body import load_body_model
    from gipgraph.motion import generate_scene
    from gipgraph.pipeline import solve_session
    from gipgraph.synth import load_noise, simulate_session

    body = load_body_model()
    out: dict[tuple[str, str], list[dict]] = {(c, s): [] for c in conditions for s in solvers}
    for seed in progress(seeds, desc="sweep", unit="seed"):
        motions = generate_scene(people, duration, seed, body=body)
        for cond, sets in conditions.items():
            session, _ = simulate_session(motions, load_noise("gipdb", sets), seed, body=body)
            for name, (prior, method, cfg) in solvers.items():
                res = solve_session(session, prior=prior, method=method, config=cfg, covariance=False, body=body)
                out[(cond, name)].append(evaluate_result(res, session, body, with_pose=with_pose)["mean"])
    return out


def sweep_table(runs: dict[tuple[str, str], list[dict]], metric: str, head: str = "condition") -> str:
    """`noise_sweep`'s runs as text: a row per condition, a column per solver, mean +- std over seeds."""
    from gipgraph.tables import table

    conds = list(dict.fromkeys(c for c, _ in runs))
    solvers = list(dict.fromkeys(s for _, s in runs))
    return table([head] + solvers, [[c] + [mean_std(m[metric] for m in runs[(c, s)]) for s in solvers] for c in conds])
