"""How sharp the pelvis IMU's root is: its second differences between 5 Hz keyframes against the
truth's, beside the network prior's own (horizontal and vertical RMS, mm). Development scenes:
a procedural 2-person scene (seed 30001) and kick + spin from the training clips (seed 30002).

    python scripts/imu_check.py
"""

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.inertial import second_difference_weights
from gipgraph.motion import generate_scene, load_amass
from gipgraph.motion.augment import extend_to, place
from gipgraph.pipeline import make_priors
from gipgraph.synth import load_noise, simulate_session


def second_differences(x: np.ndarray, t: np.ndarray, frames: np.ndarray) -> np.ndarray:
    w = np.stack([second_difference_weights(*t[frames[k - 2:k + 1]]) for k in range(2, len(frames))])
    return np.einsum("kj,kjd->kd", w, np.stack([x[frames[:-2]], x[frames[1:-1]], x[frames[2:]]], axis=1))


def report(session, name: str, body) -> None:
    for person, prior in zip(session.people, make_priors(session, "network", 0, body)):
        idx = np.clip(np.searchsorted(person.truth.t, person.t), 0, len(person.truth.t) - 1)
        truth = person.truth.trans[idx].astype(np.float64)
        frames = np.arange(0, len(person.t), 12)  # 5 Hz keyframes at 60 Hz
        ref = second_differences(truth, person.t, frames)
        for label, x in (("imu", prior.imu_trans), ("network", prior.trans)):
            e = second_differences(x, person.t, frames) - ref
            print(f"{name} {person.id} {label:8} horizontal {1000 * np.sqrt(np.mean(np.sum(e[:, :2] ** 2, axis=1))):5.1f} mm"
                  f"  vertical {1000 * np.sqrt(np.mean(e[:, 2] ** 2)):5.1f} mm")


def main() -> None:
    body, noise = load_body_model(), load_noise("gipdb")
    session, _ = simulate_session(generate_scene(2, 20.0, 30001, body=body), noise, 30001, body=body)
    report(session, "procedural", body)
    clips = {n: extend_to(load_amass(f"../shared/motions/{n}.npz"), 720) for n in ("kick", "spin")}
    motions = [place(clips["kick"], 0, 0, 30, body.rest_joints(clips["kick"].betas)[0]),
               place(clips["spin"], 2, 0.5, -70, body.rest_joints(clips["spin"].betas)[0])]
    session, _ = simulate_session(motions, noise, 30002, body=body)
    report(session, "kick+spin", body)


if __name__ == "__main__":
    main()
