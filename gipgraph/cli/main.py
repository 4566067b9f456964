"""`gipgraph` command line: one subcommand per job, each a thin wrapper over the library.

Known errors (a bad file, option or config) print one line naming the file and field and exit 2.
torch, smplx and gtsam are imported only inside the jobs, so `--help` is instant.
"""

from __future__ import annotations

import argparse
import sys

from gipgraph.constants import EVALUATION_SEEDS


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gipgraph", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="synthesise a session file from motion")
    s.add_argument("--motion", action="append", default=[], help="AMASS-style .npz, once per person")
    s.add_argument("--place", action="append", default=[], metavar="X,Y,YAW_DEG",
                   help="once per --motion, in order: move that person's start to (X, Y) m on the floor "
                        "and turn the motion by YAW_DEG about the vertical (default: the file's placement)")
    s.add_argument("--scene", type=int, default=2, help="people in a procedural scene (when no --motion)")
    s.add_argument("--duration", type=float, default=30.0, help="seconds of procedural motion")
    s.add_argument("--room", type=float, default=10.0, help="side of the procedural room, metres")
    s.add_argument("--repertoire", default="locomotion", choices=["locomotion", "full"],
                   help="procedural motion: locomotion (walk, talk, meet; default) or full (whole-body activities too)")
    s.add_argument("--noise", default="gipdb", help="clean | gipdb | FILE.toml")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("-o", "--output", required=True)

    v = sub.add_parser("solve", help="fuse priors and ranges into shared-frame trajectories")
    v.add_argument("session")
    v.add_argument("--people", type=int, default=None, help="track the first N people")
    v.add_argument("--prior", default="network", choices=["network", "oracle", "mean"],
                   help="network (default, shipped weights), oracle (truth + prior noise), mean (pose baseline)")
    v.add_argument("--weights", default=None, help="network checkpoint (default: the shipped one)")
    v.add_argument("--method", default="graph", choices=["graph", "isam2", "lbfgs", "none"],
                   help="graph: batch LM; isam2: online GroupTracker replayed frame by frame; lbfgs: the paper's")
    v.add_argument("--config", default=None, help="solver TOML (default configs/solver.toml)")
    v.add_argument("--seed", type=int, default=0, help="seed of the oracle prior's noise")
    v.add_argument("--no-cov", action="store_true", help="skip the marginal covariances")
    v.add_argument("--live", action="store_true",
                   help="with --method isam2: run the network live too (priors emitted as frames arrive)")
    v.add_argument("-o", "--output", required=True)

    b = sub.add_parser("bench", help="solve time and memory against length and people")
    b.add_argument("--lengths", default="10,30,120")
    b.add_argument("--people", default="2,4,8")
    b.add_argument("--methods", default="graph,isam2,lbfgs")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--repeat", type=int, default=3, help="runs per cell (the fastest is reported)")

    y = sub.add_parser("study", help="tables behind the claims: outliers, people (solver), network (pose net)")
    y.add_argument("which", choices=["outliers", "people", "network", "overconfident"])
    y.add_argument("--weights", default=None, help="network checkpoint (study network)")
    y.add_argument("--seeds", default=",".join(str(s) for s in EVALUATION_SEEDS),
                   help="scene seeds (default: the ten evaluation seeds, disjoint from training)")
    y.add_argument("--duration", type=float, default=30.0)
    y.add_argument("--counts", default="2,3,4,6", help="people per scene (study people)")
    y.add_argument("--motion", default=None, metavar="DIR",
                   help="study network on the real clips of DIR instead: per clip pose errors, pair scenes' rel_rmse")

    t = sub.add_parser("train", help="train the per-person pose network (CPU is fine)")
    t.add_argument("-o", "--output", required=True, help="checkpoint path (written every --every steps)")
    t.add_argument("--steps", type=int, default=3000)
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--scenes", type=int, default=40, help="procedural two-person training scenes")
    t.add_argument("--scene-seconds", type=float, default=30.0)
    t.add_argument("--backbone", default="s4", choices=["s4", "lstm"])
    t.add_argument("--hidden", type=int, default=256)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--every", type=int, default=250, help="checkpoint and validation interval")
    t.add_argument("--repertoire", default="full", choices=["full", "locomotion"],
                   help="procedural motion of the training scenes (default full: whole-body activities too)")
    t.add_argument("--clips", default=None,
                   help="folder of real AMASS-style clips to add, augmented (its validation clips, "
                        "gipgraph.motion.clips.VALIDATION_CLIPS, are kept out)")
    t.add_argument("--clip-variants", type=int, default=8, help="augmented copies of each training clip")
    t.add_argument("--no-mount", action="store_true", help="sensors exactly on the model's points (no random placement)")
    t.add_argument("--amass", default=None, help="folder of AMASS-style .npz files to train on instead")
    t.add_argument("--resume", action="store_true")
    t.add_argument("--export", default=None, help="also write the weights alone (no optimiser state) here")
    t.add_argument("--recalibrate", action="store_true",
                   help="train nothing: recompute the sigma temperature of the -o checkpoint on its validation split")

    e = sub.add_parser("eval", help="metrics of a result against a session's truth")
    e.add_argument("result")
    e.add_argument("--truth", required=True)
    e.add_argument("--json", default=None)

    d = sub.add_parser("demo", help="simulate a built-in scene, evaluate, plot")
    d.add_argument("--out", default="demo_out")
    return p


def _run(args: argparse.Namespace) -> str:
    from gipgraph.cli import commands
    from gipgraph.runtime import configure_torch

    configure_torch()
    if args.command == "simulate":
        return commands.simulate(args.motion, args.scene, args.duration, args.noise, args.seed,
                                 args.output, args.room, args.place, args.repertoire)
    if args.command == "solve":
        return commands.solve_file(args.session, args.output, args.people, args.prior, args.method,
                                   args.config, args.seed, covariance=not args.no_cov, weights=args.weights,
                                   live=args.live)
    if args.command == "bench":
        from gipgraph.cli.bench import run_bench

        return run_bench([float(x) for x in args.lengths.split(",")], [int(x) for x in args.people.split(",")],
                         args.methods.split(","), args.seed, args.repeat)
    if args.command == "study":
        return commands.study(args.which, [int(x) for x in args.seeds.split(",")], args.duration,
                              [int(x) for x in args.counts.split(",")], args.weights, args.motion)
    if args.command == "train":
        return commands.train_network(args)
    if args.command == "eval":
        return commands.evaluate_files(args.result, args.truth, args.json)
    if args.command == "demo":
        from gipgraph.cli.demo import run_demo

        return run_demo(args.out)
    raise AssertionError(args.command)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "solve" and args.live and (args.method != "isam2" or args.prior != "network"):
        parser.error("--live needs --method isam2 and --prior network")
    from gipgraph.config import ConfigError
    from gipgraph.io.errors import FileFormatError
    from gipgraph.motion.amass import MotionFileError

    try:
        print(_run(args))
    except (FileFormatError, ConfigError, MotionFileError, FileNotFoundError) as exc:
        print(f"gipgraph {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
