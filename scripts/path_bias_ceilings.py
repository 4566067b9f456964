"""Two ceilings of the network prior under a noise preset (procedural, 2 people x 20 s, graph
rel_rmse cm): what a perfect estimate of each person's path heading, or of each radio's range
bias, could at best give.

    python scripts/path_bias_ceilings.py 30001,30002,30003,30004,30005,30006,30007,30008 realistic

Development seeds only. Variants: `net` the priors as the solver makes them; `heading` each
person's prior path (its displacements) turned about the vertical by the one angle that best
takes it onto the true path, `heading_4s` the same per 4 s; `unbiased` every range with its two
radios' biases taken off (each radio's bias fitted to the simulator's line-of-sight rows, which
carry it and white noise only), `unbiased_within` / `unbiased_between` only the ranges within
people / between people. The unbiased variants run the whole pipeline again (the network and the
pose fit read the same-person ranges), the heading ones only the graph.
"""

import copy
import dataclasses
import sys

import numpy as np

KINDS = ("net", "heading", "heading_4s", "unbiased", "unbiased_within", "unbiased_between")


def turned_path(trans: np.ndarray, true: np.ndarray, frames: int | None) -> np.ndarray:
    """trans (N, 3) with its displacements turned about z, per run of `frames` (None: all), by
    the angle that best takes their horizontal sum path onto the true one's."""
    from gipgraph.rotations import best_yaw, rot_z

    d, d_true = np.diff(trans, axis=0), np.diff(true, axis=0)
    step = len(d) if frames is None else frames
    for i in range(0, len(d), step):
        angle = best_yaw(np.cumsum(d[i:i + step, :2], axis=0), np.cumsum(d_true[i:i + step, :2], axis=0))
        d[i:i + step] = d[i:i + step] @ rot_z(np.array(angle)).T
    return np.concatenate([trans[:1], trans[:1] + np.cumsum(d, axis=0)])


def radio_biases(rows, columns: int) -> np.ndarray:
    """(columns,) each radio's range bias, least squares over the line-of-sight rows without a
    gross error: d - d_true = b_a + b_b + white noise."""
    ok = ~rows.nlos & ~rows.outlier
    a = np.zeros((int(ok.sum()), columns))
    np.add.at(a, (np.arange(len(a)), rows.a[ok]), 1.0)
    np.add.at(a, (np.arange(len(a)), rows.b[ok]), 1.0)
    return np.linalg.lstsq(a, rows.d[ok] - rows.d_true[ok], rcond=None)[0]


def main(seeds: list[int], preset: str) -> None:
    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.motion import generate_scene
    from gipgraph.pipeline import Method, synchronised_priors
    from gipgraph.runtime import configure_torch
    from gipgraph.studies import _rel_rmse_cm
    from gipgraph.synth import load_noise_spec, simulate_session

    configure_torch()
    body, cfg, noise = load_body_model(), load_solver_config(None, []), load_noise_spec(preset)
    acc: dict[str, list[float]] = {}
    for seed in seeds:
        motions = generate_scene(2, 20.0, seed, body=body)
        session, rows = simulate_session(motions, noise, seed, body=body)
        synced, priors, _ = synchronised_priors(session, "network", 0, body, None, cfg)
        row = {"net": _rel_rmse_cm(synced, priors, Method.GRAPH, cfg, body)}
        for kind, frames in (("heading", None), ("heading_4s", 240)):
            turned = [dataclasses.replace(p, trans=turned_path(p.trans, who.truth.trans[:len(p.t)], frames))
                      for p, who in zip(priors, synced.people)]
            row[kind] = _rel_rmse_cm(synced, turned, Method.GRAPH, cfg, body)
        bias = radio_biases(rows, len(session.uwb.sensors))
        a, b = session.uwb.a, session.uwb.b
        same = np.array([s.split("/")[0] for s in session.uwb.sensors])
        within = same[a] == same[b]
        for kind, where in (("unbiased", np.ones_like(within)), ("unbiased_within", within),
                            ("unbiased_between", ~within)):
            fixed = copy.deepcopy(session)
            fixed.uwb.d = (session.uwb.d - np.where(where, bias[a] + bias[b], 0.0)).astype(np.float32)
            synced_f, priors_f, _ = synchronised_priors(fixed, "network", 0, body, None, cfg)
            row[kind] = _rel_rmse_cm(synced_f, priors_f, Method.GRAPH, cfg, body)
        for k, v in row.items():
            acc.setdefault(k, []).append(v)
        print(seed, f"radio biases rms {100 * np.sqrt(np.mean(bias**2)):.2f} cm;",
              " ".join(f"{k} {v:.2f}" for k, v in row.items()), flush=True)
    for k in KINDS:
        v = acc[k]
        print(f"{k:17s} {np.mean(v):.2f} +- {np.std(v):.2f}  (paired against net: "
              f"{np.mean(np.subtract(v, acc['net'])):+.2f}, better on {int(np.sum(np.less(v, acc['net'])))} of {len(v)})")


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1].split(",")], sys.argv[2])
