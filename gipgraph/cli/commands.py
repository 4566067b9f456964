"""The jobs behind each subcommand: thin glue between files and the library."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gipgraph.cli.tables import table
from gipgraph.constants import WORKING_FPS


def simulate(motions: list[str], scene_people: int, duration: float, noise: str, seed: int,
             out: str, room: float) -> str:
    from gipgraph.io.session import write_session
    from gipgraph.motion import generate_scene, load_amass
    from gipgraph.synth import load_noise, simulate_session

    model = load_noise(noise)
    if motions:
        source = [load_amass(m) for m in motions]
    else:
        source = generate_scene(scene_people, duration, seed, room_m=room)
    session, rows = simulate_session(source, model, seed)
    write_session(session, out)
    owner = session.columns().owner
    same = owner[rows.a] == owner[rows.b]
    err = rows.d - rows.d_true
    rms = lambda m: float(np.sqrt(np.mean(err[m] ** 2)) * 100) if m.any() else None
    return table(["session", "people", "frames", "ranges", "same RMSE cm", "between RMSE cm", "NLOS %"],
                 [[out, len(session.people), len(session.people[0].t), len(rows.t), rms(same), rms(~same),
                   float(rows.nlos.mean() * 100) if len(rows.t) else None]])


def truth_tracks(session) -> dict:
    from gipgraph.metrics import Track

    tracks = {}
    for p in session.people:
        if p.truth is None:
            continue
        tracks[p.id] = Track(p.truth.t, p.truth.pose, p.truth.trans, p.truth.betas)
    return tracks


def evaluate_files(result_path: str, truth_path: str, json_path: str | None) -> str:
    from gipgraph.body import load_body_model
    from gipgraph.io.errors import FileFormatError
    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session
    from gipgraph.metrics import Track, evaluate

    result = read_result(result_path)
    truth = truth_tracks(read_session(truth_path))
    pred = {p.id: Track(p.t, p.pose, p.trans) for p in result.people}
    missing = [pid for pid in pred if pid not in truth]
    if missing:
        raise FileFormatError(truth_path, f"/people/{missing[0]}/truth", "missing: cannot evaluate this person")
    fps = 1.0 / float(np.median(np.diff(result.people[0].t))) if len(result.people[0].t) > 1 else WORKING_FPS
    metrics = evaluate(pred, truth, load_body_model(), fps)
    if json_path:
        from gipgraph.io.atomic import atomic_path

        with atomic_path(json_path) as tmp:
            Path(tmp).write_text(json.dumps(metrics, indent=2))
    return metrics_table(metrics, f"{result_path} ({result.method}, prior {result.prior})")


METRIC_COLUMNS = [("sip_err_deg", "SIP°"), ("angle_err_deg", "ang°"), ("joint_err_cm", "joint"),
                  ("vertex_err_cm", "vert"), ("jitter_km_s3", "jitter"), ("trans_err_3m_cm", "T@3m"),
                  ("trans_err_6m_cm", "T@6m"), ("rel_rmse_cm", "rel_rmse"), ("rmse_cm", "rmse"),
                  ("mae_cm", "mae")]


def metrics_table(metrics: dict, title: str) -> str:
    rows = [[pid] + [m.get(k) for k, _ in METRIC_COLUMNS] for pid, m in metrics["people"].items()]
    rows.append(["mean"] + [metrics["mean"].get(k) for k, _ in METRIC_COLUMNS])
    dist = metrics["mean"]["dist_err_cm"]
    dist_line = "Dist Err (cm): " + "  ".join(f"{s}s {dist[s]:.1f}" if dist[s] is not None else f"{s}s -" for s in dist)
    return f"{title}\n" + table(["person"] + [h for _, h in METRIC_COLUMNS], rows) + "\n" + dist_line


def solve_file(session_path: str, out: str, people: int | None, prior: str, method: str,
               config: str | None, seed: int, covariance: bool = True, weights: str | None = None,
               live: bool = False) -> str:
    """`gipgraph solve`: read, build priors, fuse, write the result atomically, summarise."""
    import time

    from tqdm import tqdm

    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.result import file_sha256, write_result
    from gipgraph.io.session import read_session
    from gipgraph.pipeline import Method, make_priors, select_people, solve

    t0 = time.perf_counter()
    cfg = load_solver_config(config)
    session = select_people(read_session(session_path), people, session_path)
    duration = float(session.people[0].t[-1] - session.people[0].t[0])
    steps = tqdm(total=3, desc="solve", unit="step", disable=duration < 60.0, leave=False)
    t1 = time.perf_counter()
    if live:  # network and tracker interleaved, frame by frame: the network's time is measured inside
        from gipgraph.pipeline import solve_live

        priors, report = solve_live(session, load_body_model(), cfg, weights, covariance, session_path)
        t2 = t1 + report.stats["network_s"]
        steps.update(2)
    else:
        priors = make_priors(session, prior, seed, load_body_model(), session_path, weights)
        t2 = time.perf_counter()
        steps.update(1)
        report = solve(session, priors, Method(method), cfg, session_path, covariance=covariance)
        steps.update(1)
    result = report.result
    result.prior, result.session_sha256 = prior, file_sha256(session_path)
    result.timings = {"total_s": time.perf_counter() - t0, "network_s": t2 - t1,
                      "graph_s": report.stats.get("graph_s", 0.0),
                      **{k: v for k, v in report.stats.items() if isinstance(v, (int, float))}}
    write_result(result, out)
    steps.update(1)
    steps.close()
    st = report.stats
    summary = table(["result", "people", "frames", "ranges used", "outliers", "graph s", "total s"],
                    [[out, len(priors), len(priors[0].t), st.get("ranges_used"), st.get("outliers"),
                      st.get("graph_s"), result.timings["total_s"]]], digits=3)
    if "update_ms_mean" in st:
        summary += "\n" + table(["updates", "update ms mean", "p95", "max"],
                                 [[st["updates"], st["update_ms_mean"], st["update_ms_p95"], st["update_ms_max"]]], digits=2)
    return summary


def study(which: str, seeds: list[int], duration: float, counts: list[int], weights: str | None = None) -> str:
    from gipgraph import studies

    if which == "network":
        r = studies.network_study(seeds, weights, duration)
        keys = ("sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm", "jitter_km_s3")
        pose = table(["prior"] + list(keys), [[n] + [r[f"{n}.{k}"] for k in keys] for n in ("network", "mean")])
        solver = table(["prior", "graph rel_rmse cm", "isam2 rel_rmse cm", "isam2 online cm", "lbfgs rel_rmse cm"],
                       [[n, r[f"{n}.graph.rel_rmse_cm"], r[f"{n}.isam2.rel_rmse_cm"], r[f"{n}.isam2.online_cm"],
                         r[f"{n}.lbfgs.rel_rmse_cm"]] for n in ("network", "oracle")])
        cal = table(["quantity", "inside 1 sigma", "inside 2 sigma"],
                    [["sensor offsets", *r["off_cal"]], ["root velocity", *r["vel_cal"]], ["Gaussian", 0.683, 0.954]], digits=3)
        return (f"held-out procedural sessions, 2 people x {duration:g} s, seeds {seeds}, gipdb noise\n{pose}\n\n{cal}\n\n"
                f"{solver}\nnetwork inference, 2 people: {r['network_s']:.3f} s")
    if which == "outliers":
        rows, horizons = studies.outlier_study(seeds, duration)
        head = ["method", "rel_rmse gipdb", "rel_rmse +20% outliers", "growth %", "Dist Err gipdb", "Dist Err +outliers"]
        title = f"2 people x {duration:g} s, seeds {seeds}, oracle prior; cm, Dist Err = mean over 4-20 s"
        by_s = table(["noise", "method", "Dist Err 4 s", "8 s", "12 s", "16 s", "20 s"], horizons)
        return title + "\n" + table(head, rows) + "\n\n" + by_s
    else:
        rows = studies.people_study(counts, seeds, duration)
        head = ["people", "p2 vs p1 rel_rmse", "mean rel_rmse", "mean Dist Err", "graph s"]
        title = f"graph, {duration:g} s, seeds {seeds}, gipdb noise, oracle prior; cm"
    return title + "\n" + table(head, rows)


def train_network(args) -> str:
    from gipgraph.net.model import NetConfig
    from gipgraph.net.train import TrainConfig, train

    if args.recalibrate:
        from gipgraph.net.train import recalibrate

        scale = recalibrate(args.output)
        return f"{args.output}: sigma temperature offsets {scale['off']:.3f}, velocity {scale['vel']:.3f}"
    cfg = TrainConfig(steps=args.steps, batch=args.batch, train_scenes=args.scenes, scene_s=args.scene_seconds,
                      seed=args.seed, checkpoint_every=args.every)
    hist = train(args.output, cfg, NetConfig(backbone=args.backbone, hidden=args.hidden), args.amass, args.resume)
    if args.export:
        from gipgraph.net.train import export_weights

        export_weights(args.output, args.export)
    rows = [[s, tr, va] for s, tr, va in zip(hist["step"], hist["train"], hist["val"])]
    return (f"{args.output}: data {hist['data_s']:.0f} s, training {hist['train_s']:.0f} s\n"
            + table(["step", "train loss", "val loss"], rows, digits=3))
