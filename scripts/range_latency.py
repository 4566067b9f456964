"""Ranges that come late: the online tracker (`--method isam2`, network prior) fed each range
row LAG seconds after the IMU frames of its time, as a UWB system that sends its ranges over a
radio link of its own delivers them. Prints per lag the rel_rmse of what the tracker answered
live and of its smoothed result, 2 people x 20 s, gipdb noise.

    python scripts/range_latency.py 30001 30002 30003 30004 30005 30006 --lags 0,0.1,0.25,0.5,1
    python scripts/range_latency.py 30001 30002 30003 30004 30005 30006 --set online_range_wait_s=0
    python scripts/range_latency.py 30001 30002 30003 30004 --lags 0,0.25,0.5 --live

`--live`: the live pipeline (`solve --method isam2 --live`: the network stepped as the frames
come, its same-person ranges as late as the others), its smoothed rel_rmse and the mean angle
error (every joint's local rotation) of its priors' pose against the truth.

Development seeds only: nothing here is tuned on the evaluation seeds.
"""

import argparse

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import online_rel_rmse_cm
from gipgraph.graph.config import load_solver_config
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.graph.replay import PriorFeed, replay
from gipgraph.graph.tracker import GroupTracker
from gipgraph.metrics import Track, evaluate, mean_std, truth_tracks
from gipgraph.motion import generate_scene
from gipgraph.pipeline import _anchors, synchronised_priors
from gipgraph.priors import still_across_gaps
from gipgraph.runtime import configure_torch
from gipgraph.synth import load_noise, simulate_session
from gipgraph.tables import Table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=int, nargs="+")
    ap.add_argument("--lags", default="0,0.1,0.25,0.5,1", help="comma-separated seconds")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE")
    ap.add_argument("--live", action="store_true", help="the live pipeline (network and tracker)")
    args = ap.parse_args()
    configure_torch()
    body, cfg = load_body_model(), load_solver_config(None, args.overrides)
    lags = [float(x) for x in args.lags.split(",")]
    if args.live:
        return live(args.seeds, lags, body, cfg)
    online: dict[float, list[float]] = {lag: [] for lag in lags}
    smoothed: dict[float, list[float]] = {lag: [] for lag in lags}
    for seed in args.seeds:
        session, _ = simulate_session(generate_scene(2, 20.0, seed, body=body), load_noise("gipdb"), seed, body=body)
        synced, priors, _ = synchronised_priors(session, "network", 0, body, None, cfg)
        priors = [still_across_gaps(p, cfg.gap_s) for p in priors]
        ranges = resolve_ranges(synced, [p.id for p in priors])
        line = []
        for lag in lags:
            tracker = GroupTracker([p.id for p in priors], cfg, _anchors(synced), covariances=False, journal=False)
            answers = replay(priors[0].t, PriorFeed(priors, lag), ranges, tracker)
            pred = {p.id: Track(p.t, np.zeros((len(p.t), 24, 3)), tr) for p, tr in zip(priors, tracker.finish())}
            smoothed[lag].append(evaluate(pred, truth_tracks(session), None, 0.0, with_pose=False)["mean"]["rel_rmse_cm"])
            online[lag].append(online_rel_rmse_cm(answers, session))
            line.append(f"lag {lag:g} s: online {online[lag][-1]:.2f} smoothed {smoothed[lag][-1]:.2f}")
        print(seed, " | ".join(line), flush=True)
    print("\n" + Table(["lag s", "online rel_rmse cm", "smoothed rel_rmse cm"],
                       [[f"{lag:g}", mean_std(online[lag]), mean_std(smoothed[lag])] for lag in lags]).text())


def live(seeds: list[int], lags: list[float], body, cfg) -> None:
    from gipgraph.metrics import on_clock
    from gipgraph.pipeline import solve_live
    from gipgraph.rotations import aa_to_matrix, geodesic_deg

    rel: dict[float, list[float]] = {lag: [] for lag in lags}
    angle: dict[float, list[float]] = {lag: [] for lag in lags}
    for seed in seeds:
        session, _ = simulate_session(generate_scene(2, 20.0, seed, body=body), load_noise("gipdb"), seed, body=body)
        truth = truth_tracks(session)
        line = []
        for lag in lags:
            priors, sol, stamps, _ = solve_live(session, body, cfg, covariance=False, range_lag_s=lag)
            pred = {p.id: Track(t, p.pose, tr) for p, t, tr in zip(priors, stamps, sol.trans)}
            rel[lag].append(evaluate(pred, truth, None, 0.0, with_pose=False)["mean"]["rel_rmse_cm"])
            # every joint's local rotation in the priors' pose against the truth's
            angle[lag].append(float(np.mean([geodesic_deg(aa_to_matrix(p.pose), aa_to_matrix(on_clock(truth[p.id], t).pose)).mean()
                                             for p, t in zip(priors, stamps)])))
            line.append(f"lag {lag:g} s: rel_rmse {rel[lag][-1]:.2f} joint angle {angle[lag][-1]:.2f}")
        print(seed, " | ".join(line), flush=True)
    print("\n" + Table(["lag s", "rel_rmse cm", "local joint angle err deg"],
                       [[f"{lag:g}", mean_std(rel[lag]), mean_std(angle[lag])] for lag in lags]).text())


if __name__ == "__main__":
    main()
