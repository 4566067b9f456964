"""How hard the procedural scenes' pelvis lands, and what that costs the simulated pelvis IMU's
root path: per person the largest frame-to-frame acceleration of the pelvis sensor point, how
many frames exceed 30 m/s^2, and the rms error of the IMU's double integral against the sensor
point's true path, as second differences over 5 Hz keyframes (what the graph's IMU factor sees).

    python scripts/root_kinks.py 30001 30002 30003 30004 30005 30006 30007 30008

Development seeds, 2 people x 30 s, `locomotion`, gipdb noise.
"""

import sys

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.inertial import PELVIS, double_integral
from gipgraph.motion import generate_scene
from gipgraph.synth import load_noise, simulate_session


def keyframe_second_differences(x: np.ndarray, every: int) -> np.ndarray:
    y = x[::every]
    return y[2:] - 2 * y[1:-1] + y[:-2]


def main(seeds: list[int]) -> None:
    body = load_body_model()
    for seed in seeds:
        motions = generate_scene(2, 30.0, seed, body=body)
        session, _ = simulate_session(motions, load_noise("gipdb"), seed, body=body)
        for m, person in zip(motions, session.people):
            point = body.forward_np(m.pose, m.trans, m.betas, mesh=False).sensors[:, PELVIS]
            acc = np.linalg.norm(point[2:] - 2 * point[1:-1] + point[:-2], axis=1) * m.fps**2
            every = int(round(m.fps / 5.0))
            err = keyframe_second_differences(double_integral(person.t, person.acc[:, PELVIS].astype(np.float64))
                                              - point, every)
            print(f"{seed} {person.id}: largest |a| {acc.max():6.1f} m/s^2 at {np.argmax(acc) / m.fps:5.2f} s, "
                  f"{int((acc > 30).sum()):3d} frames over 30; IMU path error per keyframe second difference "
                  f"{1000 * np.sqrt(np.mean(np.sum(err**2, axis=1))):5.1f} mm rms", flush=True)


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]])
