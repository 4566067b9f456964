"""One sensor of person p1 dies for 10-20 s of a 30 s two-person scene (its IMU lies still, its
radio is silent): rel_rmse with the dead sensors found and dealt with (gipgraph/dead_sensors.py)
and without (`dead_s=0`), per dead sensor, network prior, graph, gipdb noise. A dead pelvis's
result has no frames in its dead span, so the last column scores the result without on the
frames of the one with (`on_frames_of`).

    python scripts/dead_sensor.py 30001 30002 30003 30004
    python scripts/dead_sensor.py 30001 30002 --set gap_accel_sigma=0.2 --sensors pelvis
    python scripts/dead_sensor.py 30001 30002 30003 30004 --sensors none,pelvis,lwrist,rknee,head --live

The same sessions as `gipgraph simulate --scene 2 --duration 30 --seed S [--fault
dead:p1:SENSOR:10:20]`, solved as `gipgraph solve --no-cov [--set dead_s=0]` (`--live`: with
`--method isam2 --live`). Development seeds
only: nothing here is tuned.
"""

import copy
import dataclasses

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.graph.config import load_solver_config
from gipgraph.motion import generate_scene
from gipgraph.pipeline import solve_session
from gipgraph.runtime import configure_torch
from gipgraph.synth import load_noise, simulate_session
from gipgraph.synth.faults import apply_faults, parse_fault

SENSORS = ("none", "pelvis", "head", "lwrist", "rknee")


def on_frames_of(result, other):
    """The result with each person's frames cut to those that `other` has (a dead pelvis's
    result has none in its dead span), so that both are scored on the same frames."""
    people = [person.cut(np.isin(person.t, ref.t)) for person, ref in zip(result.people, other.people)]
    return dataclasses.replace(result, people=people)


def main(seeds: list[int], sets: list[str], sensors: tuple[str, ...] = SENSORS, live: bool = False) -> None:
    configure_torch()
    body = load_body_model()
    configs = {"found": load_solver_config(None, sets), "ignored": load_solver_config(None, sets + ["dead_s=0"])}
    runs: dict[tuple[str, str], list[float]] = {}
    for seed in seeds:
        motions = generate_scene(2, 30.0, seed, body=body)
        clean, _ = simulate_session(motions, load_noise("gipdb"), seed, body=body)
        for sensor in sensors:
            session = clean if sensor == "none" else apply_faults(copy.deepcopy(clean), [parse_fault(f"dead:p1:{sensor}:10:20")])
            for name, cfg in configs.items():
                if sensor == "none" and name == "ignored":
                    continue
                result = solve_session(session, config=cfg, covariance=False, body=body,
                                       **(dict(method="isam2", live=True) if live else {}))
                rel = evaluate_result(result, session, body)["mean"]["rel_rmse_cm"]
                runs.setdefault((sensor, name), []).append(rel)
                print(f"seed {seed} dead {sensor} ({name}): rel_rmse {rel:.2f} cm", flush=True)
                if name == "found":
                    found = result
                elif name == "ignored":
                    same = evaluate_result(on_frames_of(result, found), session, body)["mean"]["rel_rmse_cm"]
                    runs.setdefault((sensor, "ignored, found's frames"), []).append(same)
                    print(f"seed {seed} dead {sensor} (ignored, scored on found's frames): rel_rmse {same:.2f} cm")
    names = list(configs) + ["ignored, found's frames"]
    print("dead sensor   " + "   ".join(f"{n:14s}" for n in names))
    for sensor in sensors:
        cells = [f"{np.mean(v):6.2f} +- {np.std(v):5.2f}" if (v := runs.get((sensor, name))) else "      -       "
                 for name in names]
        print(f"{sensor:10s} " + "  ".join(cells))


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("seeds", type=int, nargs="+")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a solver key (repeatable)")
    ap.add_argument("--sensors", default=",".join(SENSORS), help="comma-separated: none and the sensors to kill")
    ap.add_argument("--live", action="store_true", help="the live pipeline (--method isam2 --live) instead of graph")
    args = ap.parse_args()
    main(args.seeds, args.set, tuple(args.sensors.split(",")), args.live)
