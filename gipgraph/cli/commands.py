"""The jobs behind each subcommand: thin glue between files and the library."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gipgraph.cli.tables import table
from gipgraph.constants import WORKING_FPS


def parse_placements(places: list[str], n_motions: int) -> list[tuple[float, float, float]]:
    """`--place X,Y,YAW_DEG` values, one per --motion."""
    from gipgraph.motion.amass import MotionFileError

    if len(places) != n_motions:
        raise MotionFileError(f"--place: given {len(places)} times for {n_motions} --motion files; give one per motion")
    out = []
    for text in places:
        parts = text.split(",")
        try:
            x, y, yaw = (float(v) for v in parts)
        except ValueError:
            raise MotionFileError(f"--place: {text!r} is not X,Y,YAW_DEG (three numbers)") from None
        if not all(np.isfinite([x, y, yaw])):
            raise MotionFileError(f"--place: {text!r} holds NaN or inf")
        out.append((x, y, yaw))
    return out


def simulate(motions: list[str], scene_people: int, duration: float, noise: str, seed: int,
             out: str, room: float, places: list[str] | None = None, repertoire: str = "locomotion") -> str:
    from gipgraph.body import load_body_model
    from gipgraph.io.session import write_session
    from gipgraph.motion import generate_scene, load_amass
    from gipgraph.motion.amass import MotionFileError
    from gipgraph.motion.augment import place
    from gipgraph.synth import load_noise, simulate_session

    model = load_noise(noise)
    if places and not motions:
        raise MotionFileError("--place: places --motion files; a procedural --scene places its people itself")
    if motions:
        source = [load_amass(m) for m in motions]
        if places:
            body = load_body_model()
            source = [place(m, x, y, yaw, body.rest_joints(m.betas)[0])
                      for m, (x, y, yaw) in zip(source, parse_placements(places, len(source)))]
    else:
        source = generate_scene(scene_people, duration, seed, room_m=room, repertoire=repertoire)
    session, rows = simulate_session(source, model, seed)
    write_session(session, out)
    owner = session.columns().owner
    same = owner[rows.a] == owner[rows.b]
    err = rows.d - rows.d_true
    rms = lambda m: float(np.sqrt(np.mean(err[m] ** 2)) * 100) if m.any() else None
    return table(["session", "people", "frames", "ranges", "same RMSE cm", "between RMSE cm", "NLOS %"],
                 [[out, len(session.people), len(session.people[0].t), len(rows.t), rms(same), rms(~same),
                   float(rows.nlos.mean() * 100) if len(rows.t) else None]])


def evaluate_files(result_path: str, truth_path: str, json_path: str | None) -> str:
    from gipgraph.body import load_body_model
    from gipgraph.io.errors import FileFormatError
    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session
    from gipgraph.metrics import evaluate, tracks, truth_tracks

    result = read_result(result_path)
    truth = truth_tracks(read_session(truth_path))
    pred = tracks(result.people)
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


def _pm(cell) -> str:
    """A (mean, std) cell as 'mean +- std'."""
    mean, std = cell
    return "-" if mean is None else f"{mean:.2f} +- {std:.2f}"


def study(which: str, seeds: list[int], duration: float, counts: list[int], weights: str | None = None,
          motion: str | None = None) -> str:
    from gipgraph import studies

    if which == "network" and motion:
        clips, pairs = studies.real_motion_study(motion, seeds, weights)
        head = ["clip", "split", "sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm",
                "offsets in 1 sigma", "velocity in 1 sigma"]
        rows = [r[:2] + [_pm(c) for c in r[2:]] for r in clips]
        val = [r for r in clips if r[1] == "validation"]
        if val:
            rows.append(["mean", "validation"] + [_pm((float(np.mean([r[i][0] for r in val])),
                                                       float(np.mean([r[i][1] for r in val])))) for i in range(2, len(head))])
        pair = table(["validation scene, 1.5-3 m apart", "network graph rel_rmse cm", "oracle graph rel_rmse cm",
                      "network isam2 rel_rmse cm"], [[r[0]] + [_pm(c) for c in r[1:]] for r in pairs])
        return (f"real clips of {motion}, gipdb noise, seeds {seeds} (mean +- std over seeds; the validation "
                f"mean row averages the clips' means and stds)\n{table(head, rows)}\n\n{pair}")
    if which == "network":
        r = studies.network_study(seeds, weights, duration)
        keys = ("sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm", "jitter_km_s3")
        pose = table(["prior"] + list(keys), [[n] + [_pm(r[f"{n}.{k}"]) for k in keys] for n in ("network", "mean")])
        solver = table(["prior", "graph rel_rmse cm", "isam2 rel_rmse cm", "isam2 online cm", "lbfgs rel_rmse cm"],
                       [[n] + [_pm(r[f"{n}.{m}"]) for m in ("graph.rel_rmse_cm", "isam2.rel_rmse_cm", "isam2.online_cm",
                                                            "lbfgs.rel_rmse_cm")] for n in ("network", "oracle")])
        cal = table(["quantity", "inside 1 sigma", "inside 2 sigma"],
                    [["sensor offsets", *r["off_cal"]], ["root velocity", *r["vel_cal"]], ["Gaussian", 0.683, 0.954]], digits=3)
        return (f"held-out procedural sessions, 2 people x {duration:g} s, seeds {seeds}, gipdb noise\n{pose}\n\n{cal}\n\n"
                f"{solver}\nnetwork inference, 2 people: {_pm(r['network_s'])} s")
    if which == "overconfident":
        rows = studies.overconfident_study(seeds, duration)
        return (f"oracle prior with 3x the velocity noise and drift, 2 people x {duration:g} s, seeds {seeds}, gipdb noise\n"
                + table(["sigmas the prior states", "prior check", "graph rel_rmse cm"], [[a, b, _pm(c)] for a, b, c in rows]))
    if which == "outliers":
        rows, horizons = studies.outlier_study(seeds, duration)
        head = ["method", "rel_rmse gipdb", "rel_rmse +20% outliers", "growth %", "Dist Err gipdb", "Dist Err +outliers"]
        title = (f"2 people x {duration:g} s, seeds {seeds}, oracle prior; cm (mean +- std over seeds), "
                 "Dist Err = mean over 4-20 s")
        by_s = table(["noise", "method", "Dist Err 4 s", "8 s", "12 s", "16 s", "20 s"], horizons)
        rows = [[r[0], _pm(r[1]), _pm(r[2]), r[3], _pm(r[4]), _pm(r[5])] for r in rows]
        return title + "\n" + table(head, rows) + "\n\n" + by_s
    else:
        rows = [[r[0]] + [_pm(c) for c in r[1:]] for r in studies.people_study(counts, seeds, duration)]
        head = ["people", "p2 vs p1 rel_rmse", "mean rel_rmse", "mean Dist Err", "graph s"]
        title = f"graph, {duration:g} s, seeds {seeds}, gipdb noise, oracle prior; cm (mean +- std over seeds)"
    return title + "\n" + table(head, rows)


def train_network(args) -> str:
    from gipgraph.net.model import NetConfig
    from gipgraph.net.train import TrainConfig, train

    if args.recalibrate:
        from gipgraph.net.train import recalibrate

        scale = recalibrate(args.output)
        return f"{args.output}: sigma temperature offsets {scale['off']:.3f}, velocity {scale['vel']:.3f}"
    cfg = TrainConfig(steps=args.steps, batch=args.batch, train_scenes=args.scenes, scene_s=args.scene_seconds,
                      seed=args.seed, checkpoint_every=args.every, repertoire=args.repertoire,
                      clips=args.clips or "", clip_variants=args.clip_variants, mount=not args.no_mount)
    hist = train(args.output, cfg, NetConfig(backbone=args.backbone, hidden=args.hidden), args.amass, args.resume)
    if args.export:
        from gipgraph.net.train import export_weights

        export_weights(args.output, args.export)
    real = hist.get("val_real") or [None] * len(hist["step"])
    rows = [list(r) for r in zip(hist["step"], hist["train"], hist["val"], real)]
    return (f"{args.output}: data {hist['data_s']:.0f} s, training {hist['train_s']:.0f} s\n"
            + table(["step", "train loss", "val loss", "real val loss"], rows, digits=3))
