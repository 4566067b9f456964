"""What unsynchronised device clocks do: each person's IMU stamps its frames with its own offset
(`imu.clock_offset_s`, std per person) against the UWB clock. 2 people x 30 s, gipdb, batch graph,
oracle and network prior, rel_rmse (cm) on the true clock of the truth.

    python scripts/clock_offsets.py 20001 20002 ... 20010

Each cell is `gipgraph simulate --scene 2 --duration 30 --seed S --set imu.clock_offset_s=X`, then
`gipgraph solve [--prior oracle]` and `gipgraph eval`.
"""

import sys

from gipgraph.studies import noise_sweep, sweep_table

CONDITIONS = {f"{x:g}": [f"imu.clock_offset_s={x}"] for x in (0.0, 0.02, 0.05, 0.1)}
SOLVERS = {prior: (prior, "graph", None) for prior in ("oracle", "network")}

if __name__ == "__main__":
    runs = noise_sweep(CONDITIONS, SOLVERS, [int(s) for s in sys.argv[1:]])
    print(sweep_table(runs, "rel_rmse_cm", "clock_offset_s"))
