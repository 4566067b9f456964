"""The jobs behind each subcommand: thin glue between files and the library."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gipgraph.tables import Table, fmt, table


def parse_placements(places: list[str], n_files: int, what: str = "--motion files") -> list[tuple[float, float, float]]:
    """`--place X,Y,YAW_DEG` values, one per file placed (`what` names them in the error)."""
    from gipgraph.motion.amass import MotionFileError

    if len(places) != n_files:
        raise MotionFileError(f"--place: given {len(places)} times for {n_files} {what}; give one per file")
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
             out: str, room: float, places: list[str] | None = None, repertoire: str = "locomotion",
             overrides: list[str] | None = None, faults: list[str] | None = None) -> Table:
    from gipgraph.body import load_body_model
    from gipgraph.io.session import write_session
    from gipgraph.motion import generate_scene, load_amass
    from gipgraph.motion.amass import MotionFileError
    from gipgraph.motion.augment import placed
    from gipgraph.synth import load_noise, simulate_session
    from gipgraph.synth.faults import apply_faults, parse_fault

    model = load_noise(noise, overrides or ())
    parsed = [parse_fault(f) for f in faults or ()]
    if places and not motions:
        raise MotionFileError("--place: places --motion files; a procedural --scene places its people itself")
    if motions:
        source = [load_amass(m) for m in motions]
        if places:
            source = placed(source, parse_placements(places, len(source)), load_body_model())
    else:
        source = generate_scene(scene_people, duration, seed, room_m=room, repertoire=repertoire)
    session, rows = simulate_session(source, model, seed)
    apply_faults(session, parsed)
    write_session(session, out)
    owner = session.columns().owner
    same = owner[rows.a] == owner[rows.b]
    err = rows.d - rows.d_true
    rms = lambda m: float(np.sqrt(np.mean(err[m] ** 2)) * 100) if m.any() else None
    return Table(["session", "people", "frames", "ranges", "same RMSE cm", "between RMSE cm", "NLOS %"],
                 [[out, len(session.people), len(session.people[0].t), len(session.uwb.t), rms(same), rms(~same),
                   float(rows.nlos.mean() * 100) if len(rows.t) else None]])


def evaluate_files(result_path: str, truth_path: str, json_path: str | None) -> str:
    """`gipgraph eval RESULT --truth SESSION`: the metrics table; `json_path` gets the metrics."""
    from gipgraph.errors import naming
    from gipgraph.evaluation import evaluate_result, metrics_table
    from gipgraph.io.result import read_result

    result = read_result(result_path)
    with naming(truth_path):
        metrics = evaluate_result(result, truth_path)
    if json_path:
        write_json(json_path, metrics)
    return metrics_table(metrics, f"{result_path} ({result.method}, prior {result.prior})")


def write_json(path: str, data: object) -> None:
    """JSON to `path`, atomically."""
    from gipgraph.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(data, indent=2))


def _output_folder(out_dir: str) -> None:
    """-o names a folder to write into: refuse an existing file there, in one line."""
    from gipgraph.io.errors import FileFormatError

    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise FileFormatError(out_dir, "-o", "exists and is not a folder")


def import_dataset(dataset: str, paths: list[str], out_dir: str, split: str = "test", noise: str = "gipdb",
                   seed: int = 0, people: int = 1, places: list[str] | None = None) -> str:
    """`gipgraph import gipdb DIR` or `import dip PATH ...`: one session file per sequence (dip:
    per run of --people sequences); prints the files written."""
    from gipgraph.io.errors import FileFormatError

    _output_folder(out_dir)
    if dataset == "gipdb":
        from gipgraph.io.gipdb import import_gipdb

        if len(paths) != 1:
            raise FileFormatError(paths[1], "path", "import gipdb reads one dataset folder")
        return "\n".join(str(p) for p in import_gipdb(paths[0], out_dir, split))
    if dataset != "dip":
        raise AssertionError(dataset)
    from gipgraph.io.dip import find_recordings, import_dip
    from gipgraph.motion.amass import MotionFileError
    from gipgraph.synth import load_noise

    if people < 1:
        raise MotionFileError(f"--people: {people}; a session needs at least one person")
    placed = parse_placements(places, people, "people per session") if places else None
    written = import_dip(paths, out_dir, load_noise(noise), seed, people, placed)
    left = len(find_recordings(paths)) - people * len(written)
    note = f"\n({left} recording(s) left over: fewer than --people {people})" if left else ""
    return "\n".join(str(p) for p in written) + note


def export(result_path: str, fmt: str, out_dir: str) -> str:
    """`gipgraph export`: one file per person of the result; prints the paths written."""
    from gipgraph.io.export import export_result
    from gipgraph.io.result import read_result

    _output_folder(out_dir)
    return "\n".join(str(p) for p in export_result(read_result(result_path), fmt, out_dir))


def plot(result_path: str, truth_path: str | None, png: str) -> str:
    """`gipgraph plot`: the result's figure (gipgraph/viz/plot.py), written atomically."""
    from gipgraph.io.atomic import atomic_path
    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session
    from gipgraph.viz.plot import plot_result

    result = read_result(result_path)
    session = read_session(truth_path) if truth_path else None
    with atomic_path(png) as tmp:
        plot_result(result, tmp, session)
    return f"plot: {png}"


def view(result_path: str, truth_path: str | None, rrd: str | None, video: str | None, fps: float,
         mesh: bool, still: str | None = None, at_s: float | None = None) -> str:
    """`gipgraph view`: the result's rerun recording, video and/or still (gipgraph/viz/view.py)."""
    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session
    from gipgraph.viz.view import view_result

    result = read_result(result_path)
    session = read_session(truth_path) if truth_path else None
    return "\n".join(f"view: {p}" for p in view_result(result, session, rrd, video, fps=fps, mesh=mesh,
                                                                  still=still, at_s=at_s))


def solve_file(session_path: str, out: str, people: int | None, prior: str, method: str,
               config: str | None, seed: int, covariance: bool = True, weights: str | None = None,
               live: bool = False, overrides: list[str] | None = None) -> str:
    """`gipgraph solve SESSION -o RESULT`: solve, write the result atomically, summarise."""
    from gipgraph.errors import naming
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.result import write_result
    from gipgraph.pipeline import solve_session

    cfg = load_solver_config(config, overrides or ())
    with naming(session_path):
        result = solve_session(session_path, people, prior, method, cfg, seed=seed, covariance=covariance,
                               weights=weights, live=live)
    write_result(result, out)
    return solve_summary(out, result)


def info(session_path: str, config: str | None, overrides: list[str]) -> list:
    """`gipgraph info`: the session's summary tables (gipgraph/summary.py)."""
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.session import read_session
    from gipgraph.summary import summarise, summary_tables

    cfg = load_solver_config(config, overrides)
    return summary_tables(summarise(read_session(session_path), cfg.gap_s, cfg.dead_s), session_path)


def solver_settings(config: str | None, overrides: list[str]) -> str:
    """`gipgraph config`: the resolved solver settings as TOML (what a result file stores)."""
    from gipgraph.config import to_toml
    from gipgraph.graph.config import load_solver_config

    head = f"# solver settings: defaults (gipgraph/graph/config.py){f', {config}' if config else ''}"
    head += "".join(f", --set {o}" for o in overrides)
    return head + "\n" + to_toml(load_solver_config(config, overrides)).rstrip()


def solve_summary(out: str, result) -> str:
    """The table `gipgraph solve` prints for one result."""
    st = result.timings
    summary = table(["result", "people", "frames", "ranges used", "outliers", "graph s", "total s"],
                    [[out, len(result.people), len(result.people[0].t), st.get("ranges_used"), st.get("outliers"),
                      st.get("graph_s"), st["total_s"]]], digits=3)
    if "update_ms_mean" in st:
        summary += "\n" + table(["updates", "update ms mean", "p95", "max"],
                                 [[st["updates"], st["update_ms_mean"], st["update_ms_p95"], st["update_ms_max"]]], digits=2)
    if "network_step_ms_p95" in st:  # --live
        summary += "\n" + table(["network s", "network step ms p95", "max"],
                                 [[st["network_s"], st["network_step_ms_p95"], st["network_step_ms_max"]]], digits=2)
    return summary


def solve_folder(args) -> tuple[list[Table], int]:
    """`gipgraph solve DIR -o OUTDIR [--jobs N | --ray [ADDRESS]]`: a summary table of every
    session, and the exit code (2 when a session failed; the others are still solved)."""
    from gipgraph.batch import FAILED, SolveOptions, solve_folder as run
    from gipgraph.graph.config import load_solver_config

    load_solver_config(args.config, args.overrides)  # a bad config fails once, before any worker starts
    opts = SolveOptions(args.people, args.prior, args.method, args.config, tuple(args.overrides), args.seed,
                        not args.no_cov, args.weights)
    items = run(args.session, args.output, opts, args.jobs, args.ray, args.force)
    rows = [[i.name, i.status, i.people, i.frames, i.timings.get("ranges_used"), i.seconds, i.error or ""]
            for i in items]
    failed = sum(i.status == FAILED for i in items)
    engine = f"Ray ({args.ray})" if args.ray else f"{args.jobs} worker process{'es' if args.jobs > 1 else ''}"
    counts = {s: sum(i.status == s for i in items) for s in ("solved", "skipped", "failed")}
    return [Table(["session", "status", "people", "frames", "ranges used", "seconds", "error"], rows,
                  f"{args.session} -> {args.output}, {engine}", digits=2,
                  notes=[", ".join(f"{n} {s}" for s, n in counts.items())])], (2 if failed else 0)


def evaluate_folders(results: str, truth: str, json_path: str | None) -> Table:
    """`gipgraph eval OUTDIR --truth DIR`: one row per session and mean +- std over sessions."""
    from gipgraph.batch import evaluate_folder
    from gipgraph.evaluation import METRIC_COLUMNS

    metrics = evaluate_folder(results, truth)
    if json_path:
        write_json(json_path, metrics)
    rows = [[name] + [m["mean"].get(k) for k, _ in METRIC_COLUMNS] for name, m in metrics["sessions"].items()]
    rows.append(["mean +- std"] + [(metrics["mean"][k], metrics["std"][k]) for k, _ in METRIC_COLUMNS])
    return Table(["session"] + [h for _, h in METRIC_COLUMNS], rows,
                 f"{results} against {truth}: {len(metrics['sessions'])} sessions (each row: its mean over people)")


def study(which: str, seeds: list[int], duration: float, counts: list[int], weights: str | None = None,
          motion: str | None = None, config: str | None = None, overrides=()) -> list[Table]:
    """`gipgraph study WHICH`: its tables (mean +- std over seeds), every solve with the solver
    settings of `config` and `overrides` (the defaults when neither is given); a table of a study
    run with other settings says so in a note."""
    from gipgraph.graph.config import load_solver_config

    cfg = load_solver_config(config, overrides)
    tables = _study_tables(which, seeds, duration, counts, weights, motion, cfg)
    if config or overrides:
        settings = ", ".join(([f"--config {config}"] if config else []) + [f"--set {o}" for o in overrides])
        for t in tables:
            t.notes = list(t.notes) + [f"solver settings: {settings}"]
    return tables


def _study_tables(which, seeds, duration, counts, weights, motion, cfg) -> list[Table]:
    from gipgraph import studies

    if which == "network" and motion:
        clips, pairs = studies.real_motion_study(motion, seeds, weights, cfg=cfg)
        head = ["clip", "split", "sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm",
                "offsets in 1 sigma", "velocity in 1 sigma"]
        rows = [list(r) for r in clips]
        val = [r for r in clips if r[1] == "validation"]
        if val:
            rows.append(["mean", "validation"] + [(float(np.mean([r[i][0] for r in val])),
                                                   float(np.mean([r[i][1] for r in val]))) for i in range(2, len(head))])
        title = (f"real clips of {motion}, gipdb noise, seeds {seeds} (mean +- std over seeds; the validation "
                 "mean row averages the clips' means and stds)")
        return [Table(head, rows, title),
                Table(["validation scene, 1.5-3 m apart", "network graph rel_rmse cm", "oracle graph rel_rmse cm",
                       "network isam2 rel_rmse cm", "network live rel_rmse cm"], [list(r) for r in pairs])]
    if which == "network":
        r = studies.network_study(seeds, weights, duration, cfg)
        keys = ("sip_err_deg", "angle_err_deg", "joint_err_cm", "vertex_err_cm", "jitter_km_s3")
        pose = Table(["prior"] + list(keys), [[n] + [r[f"{n}.{k}"] for k in keys] for n in ("network", "unfitted", "mean")],
                     f"held-out procedural sessions, 2 people x {duration:g} s, seeds {seeds}, gipdb noise "
                     "(network: fitted to the sensors, as every solve uses it; unfitted: its raw answer)")
        cal = Table(["quantity", "inside 1 sigma", "inside 2 sigma"],
                    [["sensor offsets", *r["off_cal"]], ["root velocity", *r["vel_cal"]], ["Gaussian", 0.683, 0.954]],
                    digits=3)
        methods = ("graph.rel_rmse_cm", "isam2.rel_rmse_cm", "isam2.online_cm", "lbfgs.rel_rmse_cm")
        solver = Table(["prior", "graph rel_rmse cm", "isam2 rel_rmse cm", "isam2 online cm", "lbfgs rel_rmse cm"],
                       [[n] + [r[f"{n}.{m}"] for m in methods] for n in ("network", "oracle")],
                       notes=[f"network inference, 2 people: {fmt(r['network_s'])} s; pose fit: {fmt(r['pose_fit_s'])} s"])
        return [pose, cal, solver]
    if which == "overconfident":
        rows = studies.overconfident_study(seeds, duration, cfg=cfg)
        return [Table(["sigmas the prior states", "prior check", "graph rel_rmse cm"], [list(r) for r in rows],
                      f"oracle prior with 3x the velocity noise and drift, 2 people x {duration:g} s, seeds {seeds}, "
                      "gipdb noise")]
    if which == "outliers":
        rows, horizons = studies.outlier_study(seeds, duration, cfg)
        head = ["method", "rel_rmse gipdb", "rel_rmse +20% outliers", "growth %", "Dist Err gipdb", "Dist Err +outliers"]
        title = (f"2 people x {duration:g} s, seeds {seeds}, oracle prior; cm (mean +- std over seeds), "
                 "Dist Err = mean over 4-20 s")
        return [Table(head, [list(r) for r in rows], title),
                Table(["noise", "method", "Dist Err 4 s", "8 s", "12 s", "16 s", "20 s"], horizons)]
    rows = [list(r) for r in studies.people_study(counts, seeds, duration, cfg)]
    head = ["people", "p2 vs p1 rel_rmse", "mean rel_rmse", "mean Dist Err", "graph s"]
    return [Table(head, rows, f"graph, {duration:g} s, seeds {seeds}, gipdb noise, oracle prior; cm (mean +- std over seeds)")]


def train_network(args) -> str:
    from gipgraph.net.model import NetConfig
    from gipgraph.net.train import TrainConfig, train

    if args.recalibrate:
        from gipgraph.net.train import recalibrate

        scale = recalibrate(args.output)
        return f"{args.output}: sigma temperature offsets {scale['off']:.3f}, velocity {scale['vel']:.3f}"
    from gipgraph.config import ConfigError
    from gipgraph.synth import load_noise

    noises = TrainConfig.noises if args.noises is None else tuple(n.strip() for n in args.noises.split(",") if n.strip())
    if not noises:
        raise ConfigError("--noises: name at least one noise preset")
    for name in noises:
        load_noise(name, flag="--noises")  # an unknown preset fails here, not after minutes of data
    cfg = TrainConfig(steps=args.steps, batch=args.batch, train_scenes=args.scenes, scene_s=args.scene_seconds,
                      seed=args.seed, checkpoint_every=args.every, repertoire=args.repertoire,
                      clips=args.clips or "", clip_variants=args.clip_variants, mount=not args.no_mount,
                      noises=noises)
    hist = train(args.output, cfg, NetConfig(backbone=args.backbone, hidden=args.hidden), args.amass, args.resume)
    if args.export:
        from gipgraph.net.train import export_weights

        export_weights(args.output, args.export)
    real = hist.get("val_real") or [None] * len(hist["step"])
    rows = [list(r) for r in zip(hist["step"], hist["train"], hist["val"], real)]
    return (f"{args.output}: data {hist['data_s']:.0f} s, training {hist['train_s']:.0f} s\n"
            + table(["step", "train loss", "val loss", "real val loss"], rows, digits=3))
