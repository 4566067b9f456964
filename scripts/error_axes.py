"""Where the relative error between two people lies: along the line between them (what the
ranges measure), across it (their bearing) and vertical, rms cm of person 2 against person 1 over
the scene, network prior, graph (procedural scenes, 2 people x 20 s, noise_presets.py's scenes).

    python scripts/error_axes.py 30001,30002,30003,30004,30005,30006,30007,30008 realistic,gipdb

Development seeds only. A third argument sets solver keys (`KEY=VALUE;...`).
"""

import sys

import numpy as np


def main(seeds: list[int], presets: list[str], sets: list[str]) -> None:
    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.motion import generate_scene
    from gipgraph.pipeline import solve_session
    from gipgraph.runtime import configure_torch
    from gipgraph.synth import load_noise_spec, simulate_session

    configure_torch()
    body, cfg = load_body_model(), load_solver_config(None, sets)
    for preset in presets:
        rows = []
        for seed in seeds:
            motions = generate_scene(2, 20.0, seed, body=body)
            session, _ = simulate_session(motions, load_noise_spec(preset), seed, body=body)
            res = solve_session(session, prior="network", method="graph", config=cfg, covariance=False, body=body)
            n = min(len(p.t) for p in res.people)
            true = session.people[1].truth.trans[:n] - session.people[0].truth.trans[:n]
            err = (res.people[1].trans[:n] - res.people[0].trans[:n]) - true
            u = true[:, :2] / np.linalg.norm(true[:, :2], axis=1, keepdims=True)
            along = np.einsum("ni,ni->n", err[:, :2], u)
            across = u[:, 0] * err[:, 1] - u[:, 1] * err[:, 0]
            rows.append([100 * np.sqrt(np.mean(x**2)) for x in (along, across, err[:, 2])])
            print(f"{preset} {seed}: along {rows[-1][0]:.2f}, across {rows[-1][1]:.2f}, vertical {rows[-1][2]:.2f} cm",
                  flush=True)
        m, s = np.mean(rows, axis=0), np.std(rows, axis=0)
        print(f"{preset}: along {m[0]:.2f} +- {s[0]:.2f}, across {m[1]:.2f} +- {s[1]:.2f}, "
              f"vertical {m[2]:.2f} +- {s[2]:.2f} cm")


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1].split(",")], sys.argv[2].split(","),
         [x for x in sys.argv[3].split(";") if x] if len(sys.argv) > 3 else [])
