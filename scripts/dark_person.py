"""One of four people goes dark (no IMU frames, no ranges) for 10-20 s of a 30 s scene: the
others' rel_rmse with and without the fault, and when the returning person is back under
15 cm against the first person (the online issue's targets), two ways: the first time after
which it stays under 15 cm for 5 s, and the last frame over 15 cm. Oracle prior, gipdb noise.

    python scripts/dark_person.py 20001 20002 20003 20004 20005
    python scripts/dark_person.py --network 20001 20002 ...   # network prior: isam2 offline and --live
    python scripts/dark_person.py 30001 30002 --set gap_accel_sigma=0.2   # solver keys (repeatable)

The same sessions as `gipgraph simulate --scene 4 --duration 30 --seed S [--fault dark:p3:10:20]`,
solved as `gipgraph solve --prior oracle [--method isam2]` (with --network: `gipgraph solve
--method isam2 [--live]`).
"""

import copy

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.graph.config import load_solver_config
from gipgraph.evaluation import evaluate_result
from gipgraph.metrics import on_clock, truth_tracks
from gipgraph.motion import generate_scene
from gipgraph.pipeline import Method, solve_session
from gipgraph.synth import load_noise, simulate_session
from gipgraph.synth.faults import apply_faults, parse_fault

DARK, T0, T1 = "p3", 10.0, 20.0
SETTLE_S = 5.0  # "back": under 15 cm for this long


def back_after_s(result, session) -> tuple[float, float]:
    """The dark person's error against the first person after T1: (seconds until it is under
    15 cm and stays there for the next SETTLE_S (or to the recording's end), inf if never;
    seconds until the last frame at 15 cm or more, 0 if none). The second counts a rise in the
    recording's last frames, which the batch solve's end gives everybody, as not being back."""
    truth = truth_tracks(session)
    me, first = result.people[2], result.people[0]
    j = np.clip(np.searchsorted(first.t, me.t), 0, len(first.t) - 1)
    err = np.linalg.norm((me.trans - first.trans[j]) - (on_clock(truth[me.id], me.t).trans
                                                         - on_clock(truth[first.id], me.t).trans), axis=1)
    after = me.t > T1
    t, bad = me.t[after], err[after] >= 0.15
    last = float(t[bad][-1] - T1) if bad.any() else 0.0
    # the first frame with no bad frame in the SETTLE_S after it
    next_bad = np.searchsorted(t[bad], t)  # index of the first bad frame at or after each frame
    clear = np.append(t[bad], np.inf)[next_bad] > t + SETTLE_S
    settled = float(t[np.argmax(clear)] - T1) if clear.any() else np.inf
    return settled, last


RUNS = {"oracle": [("graph", "oracle", Method.GRAPH, False), ("isam2", "oracle", Method.ISAM2, False)],
        "network": [("isam2", "network", Method.ISAM2, False), ("live", "network", Method.ISAM2, True)]}


def main(seeds: list[int], prior: str = "oracle", sets: list[str] = ()) -> None:
    body, cfg = load_body_model(), load_solver_config(None, list(sets))
    print("seed  method  others full cm  others dark cm  back under 15 cm (for 5 s) after s  last over 15 cm after s")
    rows: dict[str, list] = {}
    for seed in seeds:
        full, _ = simulate_session(generate_scene(4, 30.0, seed, body=body), load_noise("gipdb"), seed, body=body)
        dark = apply_faults(copy.deepcopy(full), [parse_fault(f"dark:{DARK}:{T0:g}:{T1:g}")])
        for name, kind, method, live in RUNS[prior]:
            others, result = [], None
            for session in (full, dark):
                result = solve_session(session, prior=kind, method=method, config=cfg, covariance=False, body=body,
                                       live=live)
                people = evaluate_result(result, session, body, with_pose=False)["people"]
                others.append(np.mean([people[i]["rel_rmse_cm"] for i in ("p2", "p4")]))
            back, last = back_after_s(result, dark)
            rows.setdefault(name, []).append((others[0], others[1], back, last))
            print(f"{seed}  {name:6}  {others[0]:14.2f}  {others[1]:14.2f}  {back:33.2f}  {last:23.2f}", flush=True)
    for method, r in rows.items():
        a = np.array(r)
        print(f"mean +- std over {len(a)} seeds, {method}: others {a[:, 0].mean():.2f} +- {a[:, 0].std():.2f} -> "
              f"{a[:, 1].mean():.2f} +- {a[:, 1].std():.2f} cm; back (under 15 cm for 5 s) within 5 s on "
              f"{int((a[:, 2] <= 5).sum())} seeds; last frame over 15 cm within 5 s on {int((a[:, 3] <= 5).sum())}, "
              f"after {a[:, 3].mean():.2f} +- {a[:, 3].std():.2f} s")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("seeds", type=int, nargs="+")
    ap.add_argument("--network", action="store_true", help="network prior: isam2 offline and --live")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a solver key (repeatable)")
    args = ap.parse_args()
    main(args.seeds, "network" if args.network else "oracle", args.set)
