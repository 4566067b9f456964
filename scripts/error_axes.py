"""Where the relative error between two people lies: along the line between them (what the
ranges measure), across it (their bearing) and vertical, rms cm of person 2 against person 1 over
the scene, network prior, graph (procedural scenes, 2 people x 20 s, noise_presets.py's scenes).
Also the one turn about the vertical that best takes the solved relative path onto the true one
over the scene ("turn", deg: no range sees it, only the priors' headings set it) and the rms
relative error left once it is taken out ("unturned", cm; the whole of it, rel_rmse's terms).

    python scripts/error_axes.py 30001,30002,30003,30004,30005,30006,30007,30008 realistic,gipdb

Development seeds only. A third argument sets solver keys (`KEY=VALUE;...`).
"""

import sys

import numpy as np


def best_turn(solved: np.ndarray, true: np.ndarray) -> tuple[float, float]:
    """(deg, m) the turn about the vertical that best takes the solved relative positions (N, 3)
    onto the true ones (least squares), and the rms of the 3-D error left after it."""
    from gipgraph.rotations import best_yaw, rot_z

    angle = best_yaw(solved, true)
    turned = solved @ rot_z(np.array(angle)).T
    return float(np.degrees(angle)), float(np.sqrt(np.mean(np.sum((turned - true) ** 2, axis=1))))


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
            turn, unturned = best_turn(true + err, true)
            rows.append([100 * np.sqrt(np.mean(x**2)) for x in (along, across, err[:, 2])] + [turn, 100 * unturned])
            print(f"{preset} {seed}: along {rows[-1][0]:.2f}, across {rows[-1][1]:.2f}, vertical {rows[-1][2]:.2f} cm, "
                  f"turn {turn:+.2f} deg, unturned {rows[-1][4]:.2f} cm", flush=True)
        m, s = np.mean(rows, axis=0), np.std(rows, axis=0)
        turn_rms = float(np.sqrt(np.mean(np.square(np.array(rows)[:, 3]))))
        print(f"{preset}: along {m[0]:.2f} +- {s[0]:.2f}, across {m[1]:.2f} +- {s[1]:.2f}, "
              f"vertical {m[2]:.2f} +- {s[2]:.2f} cm, turn rms {turn_rms:.2f} deg, unturned {m[4]:.2f} +- {s[4]:.2f} cm")


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1].split(",")], sys.argv[2].split(","),
         [x for x in sys.argv[3].split(";") if x] if len(sys.argv) > 3 else [])
