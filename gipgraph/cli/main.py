"""`gipgraph` command line: one subcommand per job, each a thin wrapper over the library.

Exit codes (shared/FORMATS.md): 0 done; 2 bad input or usage, one line naming the file and
field; 1 an internal error (one line; `-v` adds the traceback). torch, smplx and gtsam are
imported only inside the jobs, so `--help` is instant. `python -m gipgraph` is the same command.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from gipgraph import __version__
from gipgraph.configs import names
from gipgraph.constants import EVALUATION_SEEDS

log = logging.getLogger("gipgraph")


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Help with every option's default (unless its text already names it, or it is unset)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        unset = action.default is None or action.default is argparse.SUPPRESS or action.default == []
        if "default" in text or unset or action.nargs == 0:
            return text
        return super()._get_help_string(action)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gipgraph", description=__doc__.splitlines()[0], formatter_class=_Help)
    p.add_argument("--version", action="version", version=f"gipgraph {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log lines on stderr (-v: steps and timings, -vv: debug)")
    common.add_argument("-q", "--quiet", action="store_true", help="errors only: no progress bars or log lines")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text, parents=[common], formatter_class=_Help)

    s = command("simulate", "synthesise a session file from motion")
    s.add_argument("--motion", action="append", default=[], metavar="NPZ", help="AMASS-style .npz, once per person")
    s.add_argument("--place", action="append", default=[], metavar="X,Y,YAW_DEG",
                   help="once per --motion, in order: move that person's start to (X, Y) m on the floor "
                        "and turn the motion by YAW_DEG about the vertical (default: the file's placement)")
    s.add_argument("--scene", type=int, default=2, help="people in a procedural scene (when no --motion)")
    s.add_argument("--duration", type=float, default=30.0, help="seconds of procedural motion")
    s.add_argument("--room", type=float, default=10.0, help="side of the procedural room, metres")
    s.add_argument("--repertoire", default="locomotion", choices=["locomotion", "full"],
                   help="procedural motion: locomotion (walk, talk, meet) or full (whole-body activities too)")
    s.add_argument("--noise", default="gipdb", help=f"noise preset ({' | '.join(names('noise'))}) or FILE.toml")
    s.add_argument("--set", action="append", default=[], dest="overrides", metavar="SECTION.KEY=VALUE",
                   help="override one key of the noise model, e.g. uwb.between.sigma=0.2 (repeatable)")
    s.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="dark:PERSON:T0:T1 (no IMU frames and no ranges of that person, index or id, "
                        "from T0 to T1 s; a T1 past the end: they leave), uwb:T0:T1 (no ranges at all) or "
                        "dead:PERSON:SENSOR:T0:T1 (that sensor's IMU lies still, its radio is silent); repeatable")
    s.add_argument("--seed", type=int, default=0, help="seed of the scene and of the sensor noise")
    s.add_argument("-o", "--output", required=True, help="session file to write (.h5)")

    v = command("solve", "fuse priors and ranges into shared-frame trajectories (one session, or a folder)")
    v.add_argument("session", help="session file (.h5), or a folder: every *.h5 in it -> OUTDIR/<name>.h5")
    v.add_argument("--people", type=int, default=None, help="track the first N people (default: all)")
    v.add_argument("--prior", default="network", choices=["network", "oracle", "mean"],
                   help="network (shipped weights), oracle (truth + prior noise; studies only), mean (pose baseline)")
    v.add_argument("--weights", default=None, help="network checkpoint (default: the shipped one)")
    v.add_argument("--method", default="graph", choices=["graph", "isam2", "lbfgs", "none"],
                   help="graph: batch LM; isam2: online GroupTracker replayed frame by frame; lbfgs: the paper's; "
                        "none: priors alone at the true start")
    v.add_argument("--config", default=None,
                   help="solver TOML: the keys it sets replace the defaults (`gipgraph config` prints them all)")
    v.add_argument("--set", action="append", default=[], dest="overrides", metavar="SECTION.KEY=VALUE",
                   help="override one solver key, e.g. between.sigma=0.2 or keyframe_hz=10 (repeatable)")
    v.add_argument("--seed", type=int, default=0, help="seed of the oracle prior's noise")
    v.add_argument("--no-cov", action="store_true", help="skip the marginal covariances")
    v.add_argument("--live", action="store_true",
                   help="with --method isam2: run the network live too (priors emitted as frames arrive)")
    v.add_argument("--jobs", type=int, default=1, help="folder: sessions solved at once, one process and core each")
    v.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="folder: run the sessions as Ray tasks (no ADDRESS: a local Ray; needs gipgraph[ray])")
    v.add_argument("--force", action="store_true", help="folder: solve again sessions whose result exists")
    v.add_argument("-o", "--output", required=True, help="result file (.h5), or the output folder for a folder")

    b = command("bench", "solve time and peak memory against length and people")
    b.add_argument("--lengths", default="10,30,120", help="session lengths, seconds, comma-separated")
    b.add_argument("--people", default="2,4,8", help="people per session, comma-separated")
    b.add_argument("--methods", default="graph,isam2,lbfgs", help="methods to time, comma-separated")
    b.add_argument("--seed", type=int, default=0, help="seed of the benchmark scenes")
    b.add_argument("--repeat", type=int, default=3, help="runs per cell (the fastest is reported)")
    b.add_argument("--batch", type=int, default=0, metavar="N",
                   help="instead: time `solve DIR` on N two-person sessions of the first --lengths seconds "
                        "with 1 and 2 worker processes")
    b.add_argument("--live", action="store_true",
                   help="instead: the live pipeline's real-time factor (network + tracker) per cell")
    b.add_argument("--set", action="append", default=[], dest="overrides", metavar="SECTION.KEY=VALUE",
                   help="override one solver key in every cell (as solve's --set; repeatable), e.g. "
                        "isam2_relinearize_threshold=0.2")
    b.add_argument("--json", default=None, metavar="FILE", help="also write the table as JSON")

    y = command("study", "tables behind the claims: outliers, people (solver), network (pose net), overconfident")
    y.add_argument("which", choices=["outliers", "people", "network", "overconfident"], help="which study")
    y.add_argument("--weights", default=None, help="network checkpoint (study network; default: the shipped one)")
    y.add_argument("--seeds", default=",".join(str(s) for s in EVALUATION_SEEDS),
                   help="scene seeds (the default: the ten evaluation seeds, disjoint from training)")
    y.add_argument("--duration", type=float, default=30.0, help="seconds per procedural scene")
    y.add_argument("--counts", default="2,3,4,6", help="people per scene (study people)")
    y.add_argument("--motion", default=None, metavar="DIR",
                   help="study network on the real clips of DIR instead: per clip pose errors, pair scenes' rel_rmse")
    y.add_argument("--config", default=None, help="solver TOML for every solve of the study (as solve's --config)")
    y.add_argument("--set", action="append", default=[], dest="overrides", metavar="SECTION.KEY=VALUE",
                   help="override one solver key for every solve of the study (as solve's --set; repeatable)")
    y.add_argument("--json", default=None, metavar="FILE", help="also write the tables as JSON")

    t = command("train", "train the per-person pose network (CPU is fine)")
    t.add_argument("-o", "--output", required=True, help="checkpoint path (written every --every steps)")
    t.add_argument("--steps", type=int, default=3000, help="optimiser steps")
    t.add_argument("--batch", type=int, default=16, help="windows per step")
    t.add_argument("--scenes", type=int, default=40, help="procedural two-person training scenes")
    t.add_argument("--scene-seconds", type=float, default=30.0, help="seconds per procedural scene")
    t.add_argument("--backbone", default="s4", choices=["s4", "lstm"], help="sequence model (lstm: the paper's ablation)")
    t.add_argument("--hidden", type=int, default=256, help="hidden width of the sequence models")
    t.add_argument("--seed", type=int, default=0, help="seed of the data and of the initialisation")
    t.add_argument("--every", type=int, default=250, help="checkpoint and validation interval, steps")
    t.add_argument("--repertoire", default="full", choices=["full", "locomotion"],
                   help="procedural motion of the training scenes (full: whole-body activities too)")
    t.add_argument("--clips", default=None, metavar="DIR",
                   help="folder of real AMASS-style clips to add, augmented (its validation clips, "
                        "gipgraph.motion.clips.VALIDATION_CLIPS, are kept out)")
    t.add_argument("--clip-variants", type=int, default=8, help="augmented copies of each training clip")
    t.add_argument("--no-mount", action="store_true", help="sensors exactly on the model's points (no random placement)")
    t.add_argument("--noises", default=None, metavar="PRESETS",
                   help="comma-separated noise presets (configs/noise/), one drawn per scene: repeat a name to "
                        "draw it more often (default: gipgraph.net.train.TrainConfig.noises)")
    t.add_argument("--amass", default=None, metavar="DIR", help="folder of AMASS-style .npz files to train on instead")
    t.add_argument("--resume", action="store_true", help="continue the -o checkpoint where it stopped")
    t.add_argument("--export", default=None, metavar="FILE", help="also write the weights alone (no optimiser state) here")
    t.add_argument("--recalibrate", action="store_true",
                   help="train nothing: recompute the sigma temperature of the -o checkpoint on its validation split")

    e = command("eval", "metrics of a result against a session's truth (or of a folder of results)")
    e.add_argument("result", help="result file (.h5), or a folder of results (from `solve DIR`)")
    e.add_argument("--truth", required=True, help="session file with truth, or the folder of sessions")
    e.add_argument("--json", default=None, metavar="FILE", help="also write the metrics as JSON")

    i = command("info", "what a session holds: each person's IMU rate, gaps and dead sensors, the ranges per pair")
    i.add_argument("session", help="session file (.h5)")
    i.add_argument("--config", default=None, help="solver TOML (its gap_s and dead_s find the gaps and dead sensors)")
    i.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                   help="override one solver key (repeatable)")
    i.add_argument("--json", default=None, metavar="FILE", help="also write the tables as JSON")

    m = command("import", "a released dataset -> one session file per sequence")
    m.add_argument("dataset", choices=["gipdb", "dip"],
                   help="gipdb: the GIP paper's real two-person capture (release layout); dip: DIP-IMU-style "
                        "pickles (real IMUs, SMPL truth), UWB ranges synthesised from their truth")
    m.add_argument("path", nargs="+", help="gipdb: the dataset's folder; dip: .pkl files and/or folders holding them")
    m.add_argument("--split", default="test", help="gipdb: which split's files to read (<split>.pt)")
    m.add_argument("--people", type=int, default=1,
                   help="dip: people per session, each run of N sequences one session (default 1)")
    m.add_argument("--noise", default="gipdb", help="dip: noise preset of the synthesised ranges, or FILE.toml")
    m.add_argument("--seed", type=int, default=0, help="dip: seed of the synthesised ranges (+ the session's index)")
    m.add_argument("--place", action="append", default=[], metavar="X,Y,YAW_DEG",
                   help="dip: one per person of a session, where they stand (default: 2 m apart along x)")
    m.add_argument("-o", "--output", required=True, help="folder for the session files")

    x = command("export", "write a result's trajectories for other tools, one file per person")
    x.add_argument("result", help="result file (.h5)")
    x.add_argument("--format", required=True, choices=["amass", "tum", "bvh"],
                   help="amass: <id>.npz, SMPL-H poses + trans (aitviewer, Blender, --motion); tum: <id>.txt for "
                        "evo; bvh: <id>.bvh, the SMPL skeleton, y-up, cm")
    x.add_argument("-o", "--output", required=True, help="folder for the files")

    g = command("plot", "a figure of a result: top down with covariances, distances, error against the truth")
    g.add_argument("result", help="result file (.h5)")
    g.add_argument("--truth", default=None, help="its session file: adds the truth, the raw ranges and the error")
    g.add_argument("-o", "--output", required=True, help="image to write (.png)")

    v = command("view", "a result in 3-D over time: a rerun recording (.rrd) and/or a video (.mp4)")
    v.add_argument("result", help="result file (.h5)")
    v.add_argument("--truth", default=None, help="its session file: adds the truth's skeletons and the UWB links")
    v.add_argument("-o", "--output", default=None, help="rerun recording to write (.rrd; needs gipgraph[view])")
    v.add_argument("--video", default=None, metavar="FILE.mp4", help="also (or instead) a video, for people without a viewer")
    v.add_argument("--still", default=None, metavar="FILE.png", help="also (or instead) one picture of the video")
    v.add_argument("--at", type=float, default=None, metavar="SECONDS", help="the still's time (default: the middle)")
    v.add_argument("--mesh", action="store_true", help="the recording shows the body model's mesh, not only the skeleton")
    v.add_argument("--fps", type=float, default=30.0, help="frames per second of the recording (default 30)")

    c = command("config", "print every solver setting as a solve would use it (TOML: a start for --config)")
    c.add_argument("--config", default=None, help="solver TOML whose keys replace the defaults")
    c.add_argument("--set", action="append", default=[], dest="overrides", metavar="SECTION.KEY=VALUE",
                   help="override one solver key (repeatable)")

    d = command("demo", "simulate a built-in scene, solve it every way, evaluate, plot")
    d.add_argument("-o", "--output", "--out", default="demo_out", help="folder for the demo's files")
    return p


def _run(args: argparse.Namespace):
    from gipgraph.cli import commands

    if args.command == "simulate":
        return commands.simulate(args.motion, args.scene, args.duration, args.noise, args.seed,
                                 args.output, args.room, args.place, args.repertoire, args.overrides, args.fault)
    if args.command == "solve":
        if Path(args.session).is_dir():
            return commands.solve_folder(args)  # (tables, exit code: 2 when a session failed)
        return commands.solve_file(args.session, args.output, args.people, args.prior, args.method,
                                   args.config, args.seed, covariance=not args.no_cov, weights=args.weights,
                                   live=args.live, overrides=args.overrides)
    if args.command == "bench":
        from gipgraph.cli.bench import run_batch_bench, run_bench, run_live_bench
        from gipgraph.graph.config import load_solver_config

        load_solver_config(None, args.overrides)  # a bad key fails here, not in a cell's child process
        overrides = tuple(args.overrides)
        if args.live:
            return [run_live_bench([float(x) for x in args.lengths.split(",")], [int(x) for x in args.people.split(",")],
                                   args.seed, overrides)]
        if args.batch:
            return [run_batch_bench(args.batch, [1, 2], float(args.lengths.split(",")[0]), args.seed, args.repeat,
                                    overrides)]
        return [run_bench([float(x) for x in args.lengths.split(",")], [int(x) for x in args.people.split(",")],
                          args.methods.split(","), args.seed, args.repeat, overrides)]
    if args.command == "study":
        return commands.study(args.which, [int(x) for x in args.seeds.split(",")], args.duration,
                              [int(x) for x in args.counts.split(",")], args.weights, args.motion,
                              args.config, args.overrides)
    if args.command == "train":
        return commands.train_network(args)
    if args.command == "eval":
        if Path(args.result).is_dir():
            return commands.evaluate_folders(args.result, args.truth, args.json)
        return commands.evaluate_files(args.result, args.truth, args.json)
    if args.command == "info":
        return commands.info(args.session, args.config, args.overrides)
    if args.command == "import":
        return commands.import_dataset(args.dataset, args.path, args.output, split=args.split, noise=args.noise,
                                       seed=args.seed, people=args.people, places=args.place)
    if args.command == "view":
        return commands.view(args.result, args.truth, args.output, args.video, args.fps, args.mesh, args.still, args.at)
    if args.command == "export":
        return commands.export(args.result, args.format, args.output)
    if args.command == "plot":
        return commands.plot(args.result, args.truth, args.output)
    if args.command == "config":
        return commands.solver_settings(args.config, args.overrides)
    if args.command == "demo":
        from gipgraph.cli.demo import run_demo

        return run_demo(args.output)
    raise AssertionError(args.command)


def _usage_errors(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.command != "solve":
        return
    folder = Path(args.session).is_dir()
    if args.live and (args.method != "isam2" or args.prior != "network"):
        parser.error("--live needs --method isam2 and --prior network")
    if not folder and (args.jobs != 1 or args.ray or args.force):
        parser.error(f"--jobs, --ray and --force apply to a folder of sessions; {args.session} is not a folder")
    if folder and args.live:
        parser.error("--live solves one session at a time; give a session file")
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")


def _print(output, json_path: str | None) -> None:
    from gipgraph.tables import Table

    if isinstance(output, list):  # tables: text on stdout, and JSON where asked
        print("\n\n".join(t.text() for t in output))
        if json_path:
            from gipgraph.cli.commands import write_json

            write_json(json_path, [t.as_json() for t in output if isinstance(t, Table)])
    elif isinstance(output, Table):
        print(output.text())
    else:
        print(output)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    _usage_errors(parser, args)
    level = logging.ERROR if args.quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(name)s: %(message)s", stream=sys.stderr, force=True)
    from gipgraph.errors import input_errors, one_line
    from gipgraph.runtime import configure_memory, configure_torch, set_progress

    set_progress(not args.quiet)
    configure_memory()
    try:
        configure_torch()
        output, code = _run(args), 0
        if isinstance(output, tuple):
            output, code = output
        _print(output, getattr(args, "json", None) if args.command in ("bench", "study", "info") else None)
    except input_errors() as exc:
        print(f"gipgraph {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - exit code 1, one line (the traceback with -v)
        if args.verbose:
            log.error("internal error", exc_info=True)
        print(f"gipgraph {args.command}: {one_line(exc)} (-v shows the traceback)", file=sys.stderr)
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
