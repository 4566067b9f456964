"""The same two-person scenes recorded at the network's rate (60 Hz) and at another IMU rate:
rel_rmse and angle error per method (`isam2`, `live`: isam2 with `--live`, `graph`), gipdb
noise, network prior. Offline, other rates are resampled for the network and its outputs
interpolated back (`infer._at_rate`, not across a gap); live, each person's frames are put on
the 60 Hz clock as they come (`net.live.Regrid`), and the result is at 60 Hz.

    python scripts/imu_rate.py 20001 20002 20003 20004 20005 20006 20007 20008 20009 20010 --fps 100
    python scripts/imu_rate.py 30001 30002 30003 30004 --duration 30 --methods graph --fault dark:p2:10:20

Each scene is `generate_scene(2, DURATION, seed)` resampled to FPS (`motion.resample`) before
the sensors are simulated, so the two rates have their own noise draws. Nothing is tuned here.
"""

import argparse
import time

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.metrics import mean_std
from gipgraph.motion import generate_scene, resample
from gipgraph.pipeline import solve_session
from gipgraph.runtime import configure_torch
from gipgraph.synth import load_noise, simulate_session
from gipgraph.synth.faults import apply_faults, parse_fault
from gipgraph.tables import Table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=int, nargs="+")
    ap.add_argument("--fps", type=float, default=100.0, help="the other IMU rate (default 100)")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--methods", default="isam2,live", help="comma-separated: isam2, live, graph")
    ap.add_argument("--fault", action="append", default=[], help="as simulate's --fault (repeatable)")
    args = ap.parse_args()
    configure_torch()
    body, noise = load_body_model(), load_noise("gipdb")
    runs = [(rate, m) for rate in (60.0, args.fps) for m in args.methods.split(",")]
    names = [f"{rate:g} Hz {m}" for rate, m in runs]
    rel: dict[str, list[float]] = {n: [] for n in names}
    angle: dict[str, list[float]] = {n: [] for n in names}
    for seed in args.seeds:
        motions = generate_scene(2, args.duration, seed, body=body)
        sessions = {rate: simulate_session(motions if rate == 60.0 else [resample(m, rate) for m in motions], noise,
                                           seed, body=body)[0] for rate in (60.0, args.fps)}
        for session in sessions.values():
            apply_faults(session, [parse_fault(f) for f in args.fault])
        line = []
        for name, (rate, method) in zip(names, runs):
            session = sessions[rate]
            start = time.perf_counter()
            result = solve_session(session, method="isam2" if method == "live" else method, live=method == "live",
                                   body=body, covariance=False)
            mean = evaluate_result(result, session, body)["mean"]
            rel[name].append(mean["rel_rmse_cm"])
            angle[name].append(mean["angle_err_deg"])
            line.append(f"{name} {mean['rel_rmse_cm']:.2f} cm {mean['angle_err_deg']:.2f} deg "
                        f"({time.perf_counter() - start:.1f} s)")
        print(seed, " | ".join(line), flush=True)
    print("\n" + Table(["run", "rel_rmse cm", "angle err deg"],
                       [[n, mean_std(rel[n]), mean_std(angle[n])] for n in names]).text())


if __name__ == "__main__":
    main()
