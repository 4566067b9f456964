"""What a perfect NLOS detector could give: the graph's rel_rmse with the range rows that the
simulator made NLOS dropped, against all of them (procedural scenes, 2 people x 20 s, network
prior, graph; noise_presets.py's scenes and preset syntax).

    python scripts/nlos_ceiling.py 30001,30002,30003,30004,30005,30006,30007,30008 realistic,gipdb

Variants: `base` every row; `no_nlos_between` the NLOS rows between people dropped; `los_between`
those rows kept with a line-of-sight distance instead (the true one plus the preset's
between-person sigma: no blockage between people at all); `one_bias_between` those rows less one
constant, the median of their excess over the truth in the scene (what a perfect detector and
one bias the solver could learn would give); `no_nlos` every NLOS row dropped (within people
too). Development seeds only.
"""

import copy
import sys

import numpy as np


def main(seeds: list[int], presets: list[str], variants: list[str] | None = None) -> None:
    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.motion import generate_scene
    from gipgraph.pipeline import Method, synchronised_priors
    from gipgraph.runtime import configure_torch
    from gipgraph.studies import _rel_rmse_cm
    from gipgraph.synth import load_noise_spec, simulate_session

    configure_torch()
    body, cfg = load_body_model(), load_solver_config()
    for preset in presets:
        acc: dict[str, list[float]] = {}
        for seed in seeds:
            motions = generate_scene(2, 20.0, seed, body=body)
            noise = load_noise_spec(preset)
            session, rows = simulate_session(motions, noise, seed, body=body)
            u = session.uwb
            nlos = np.asarray(rows.nlos, dtype=bool)  # one flag per row of session.uwb
            between = u.a // 6 != u.b // 6  # columns are person-major, 6 a person (no anchors here)
            blocked = nlos & between
            rng = np.random.default_rng(seed)
            los = u.d.copy()
            los[blocked] = rows.d_true[blocked] + rng.normal(0.0, noise.uwb.between.sigma, blocked.sum())
            within = nlos & ~between
            los_within = u.d.copy()
            los_within[within] = rows.d_true[within] + rng.normal(0.0, noise.uwb.same.sigma, within.sum())
            los_all = los.copy()
            los_all[within] = los_within[within]
            one = u.d.copy()
            one[blocked] -= np.median(u.d[blocked] - rows.d_true[blocked])
            row = {}
            every = np.ones(len(nlos), dtype=bool)
            for name, keep, d in (("base", every, u.d), ("no_nlos_between", ~blocked, u.d), ("los_between", every, los),
                                  ("one_bias_between", every, one),
                                  ("no_nlos", ~nlos, u.d), ("los_within", every, los_within),
                                  ("los_all", every, los_all)):
                if variants and name not in variants:
                    continue
                cut = copy.copy(session)
                cut.uwb = type(u)(u.t[keep], u.a[keep], u.b[keep], d[keep], u.sensors)
                synced, priors, _ = synchronised_priors(cut, "network", 0, body, None, cfg)
                row[name] = _rel_rmse_cm(synced, priors, Method.GRAPH, cfg, body)
                acc.setdefault(name, []).append(row[name])
            print(f"{preset} {seed}: NLOS between {nlos[between].mean():.2f} of rows, "
                  + ", ".join(f"{k} {v:.2f}" for k, v in row.items()), flush=True)
        for k, v in acc.items():
            print(f"{preset} {k}: {np.mean(v):.2f} +- {np.std(v):.2f}")


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1].split(",")], sys.argv[2].split(","),
         sys.argv[3].split(",") if len(sys.argv) > 3 else None)
