"""What the IMU errors the gipdb preset leaves out do to the network prior and the graph:
magnetic-disturbance episodes, a tilt error leaking gravity, an accelerometer bias random walk
(`ImuNoise` keys, added one at a time to gipdb). 2 people x 30 s, network prior, batch graph.

    python scripts/imu_noise.py 20001 20002 ... 20010

Each cell is `gipgraph simulate --scene 2 --duration 30 --seed S --set imu.KEY=VALUE ...`, then
`gipgraph solve` and `gipgraph eval` (angle error, SIP error of the prior's pose; rel_rmse).
"""

import sys

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_result
from gipgraph.motion import generate_scene
from gipgraph.pipeline import solve_session
from gipgraph.synth import load_noise, simulate_session

CONDITIONS = {
    "gipdb": [],
    "+ magnetic episodes (1/min, 10 deg, 5 s)": ["imu.mag_episodes_per_min=1", "imu.mag_episode_deg=10"],
    "+ tilt error 1 deg": ["imu.tilt_error_deg=1"],
    "+ acc bias walk 0.05 m/s^2/min": ["imu.acc_bias_walk=0.05"],
}
METRICS = ("angle_err_deg", "sip_err_deg", "rel_rmse_cm")


def main(seeds: list[int]) -> None:
    body = load_body_model()
    out = {name: {m: [] for m in METRICS} for name in CONDITIONS}
    for seed in seeds:
        motions = generate_scene(2, 30.0, seed, body=body)
        for name, sets in CONDITIONS.items():
            session, _ = simulate_session(motions, load_noise("gipdb", sets), seed, body=body)
            mean = evaluate_result(solve_session(session, covariance=False, body=body), session, body)["mean"]
            for m in METRICS:
                out[name][m].append(mean[m])
        print(seed, "  ".join(f"{np.mean(v[m][-1:]):.2f}" for v in out.values() for m in METRICS), flush=True)
    print(f"{'condition':42s}" + "".join(f"{m:>18s}" for m in METRICS))
    for name, v in out.items():
        print(f"{name:42s}" + "".join(f"{np.mean(v[m]):10.2f} +- {np.std(v[m]):4.2f}" for m in METRICS))


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]])
