"""What the network prior's error on motion it never saw is made of: the development network's
priors on pairs of its unseen clips, solved by the graph as they are and with parts swapped for
the truth (development scenes only: scripts/pose_fit_dev.py's pairs and placements, which refuse
the validation clips).

    python scripts/unseen_ceilings.py dev.pt kick+spin,crawl+kick,spin+crawl 30001,30002
    python scripts/unseen_ceilings.py dev.pt kick+spin,crawl+kick,spin+crawl 30001,30002 realistic

WEIGHTS (the development network: scripts/pose_fit_dev.py's docstring has its recipe), SCENES,
SEEDS, and optionally the noise preset (default gipdb). Variants, graph rel_rmse cm: `net` the
priors as the solver makes them (clock estimate and pose fit included); `true_motion` the root's
path true instead (the prior's trans and the pelvis IMU's), its sigmas kept; `true_off` every
sensor offset true (the sensors' model points on the true pose), its sigmas kept; `both` the
two together; `oracle` the oracle prior (truth through the prior-noise model, its own sigmas).
"""

import dataclasses
import sys

import numpy as np
from pose_fit_dev import motions

from gipgraph.body import load_body_model
from gipgraph.graph.config import load_solver_config
from gipgraph.pipeline import Method, synchronised_priors
from gipgraph.runtime import configure_torch
from gipgraph.studies import _rel_rmse_cm
from gipgraph.synth import load_noise_spec, simulate_session


def truth_at(session, priors, body) -> tuple[list, list]:
    """Per person, on the prior's frames: the true root path from its start (N, 3) and the true
    sensor offsets from the root (N, 6, 3)."""
    paths, offsets = [], []
    for who, p in zip(session.people, priors):
        tr = who.truth
        st = body.forward_np(tr.pose.astype(np.float64), tr.trans.astype(np.float64), tr.betas.astype(np.float64),
                             mesh=False)
        at = np.interp(p.t, tr.t, np.arange(len(tr.t))).round().astype(int)  # the truth's frame nearest each
        paths.append((tr.trans - tr.trans[0])[at].astype(np.float64))
        offsets.append((st.sensors - tr.trans[:, None])[at])
    return paths, offsets


def main(weights: str, scenes: list[tuple[str, ...]], seeds: list[int], preset: str = "gipdb") -> None:
    configure_torch()
    body, cfg, noise = load_body_model(), load_solver_config(), load_noise_spec(preset)
    acc: dict[str, list[float]] = {}
    for seed in seeds:
        for names in scenes:
            session, _ = simulate_session(motions(names, seed, body), noise, seed, body=body)
            synced, priors, _ = synchronised_priors(session, "network", 0, body, weights, cfg)
            paths, offsets = truth_at(synced, priors, body)
            variants = {
                "net": priors,
                "true_motion": [dataclasses.replace(p, trans=q, imu_trans=q) for p, q in zip(priors, paths)],
                "true_off": [dataclasses.replace(p, sensor_offsets=o) for p, o in zip(priors, offsets)],
                "both": [dataclasses.replace(p, trans=q, imu_trans=q, sensor_offsets=o)
                         for p, q, o in zip(priors, paths, offsets)],
            }
            row = {k: _rel_rmse_cm(synced, v, Method.GRAPH, cfg, body) for k, v in variants.items()}
            oracle_synced, oracle, _ = synchronised_priors(session, "oracle", seed, body, None, cfg)
            row["oracle"] = _rel_rmse_cm(oracle_synced, oracle, Method.GRAPH, cfg, body)
            for k, v in row.items():
                acc.setdefault(k, []).append(v)
            print(seed, "+".join(names), " ".join(f"{k} {v:.2f}" for k, v in row.items()), flush=True)
    for k, v in acc.items():
        print(f"{k:12s} {np.mean(v):.2f} +- {np.std(v):.2f}")


if __name__ == "__main__":
    main(sys.argv[1], [tuple(a.split("+")) for a in sys.argv[2].split(",")], [int(s) for s in sys.argv[3].split(",")],
         sys.argv[4] if len(sys.argv) > 4 else "gipdb")
