"""What the IMU errors the gipdb preset leaves out do to the network prior and the graph:
magnetic-disturbance episodes, a tilt error leaking gravity, an accelerometer bias random walk
(`ImuNoise` keys, added one at a time to gipdb). 2 people x 30 s, network prior, batch graph.

    python scripts/imu_noise.py 20001 20002 ... 20010

Each cell is `gipgraph simulate --scene 2 --duration 30 --seed S --set imu.KEY=VALUE ...`, then
`gipgraph solve` and `gipgraph eval` (angle error, SIP error of the prior's pose; rel_rmse).
"""

import sys

from gipgraph.studies import noise_sweep, sweep_table

CONDITIONS = {
    "gipdb": [],
    "+ magnetic episodes (1/min, 10 deg, 5 s)": ["imu.mag_episodes_per_min=1", "imu.mag_episode_deg=10"],
    "+ tilt error 1 deg": ["imu.tilt_error_deg=1"],
    "+ acc bias walk 0.05 m/s^2/min": ["imu.acc_bias_walk=0.05"],
}

if __name__ == "__main__":
    runs = noise_sweep(CONDITIONS, {"network": ("network", "graph", None)}, [int(s) for s in sys.argv[1:]],
                       with_pose=True)
    for metric in ("angle_err_deg", "sip_err_deg", "rel_rmse_cm"):
        print(metric)
        print(sweep_table(runs, metric))
