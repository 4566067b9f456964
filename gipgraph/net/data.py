"""Training sequences: motion -> synthesised sensors -> network features and targets.

Motion comes from the procedural generator (two-person scenes, so people meet and talk) or
from AMASS-style files; sensors are synthesised with a noise preset drawn per scene, so the
network sees clean and noisy inputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gipgraph.net.features import dense_distances, inputs, targets
from gipgraph.rotations import aa_to_matrix, quat_to_matrix

NOISES = ("clean", "gipdb", "gipdb")  # drawn per scene


@dataclass
class Sequence:
    x: np.ndarray  # (N, 96) features
    y: dict[str, np.ndarray]  # targets, (N, .) each
    local: np.ndarray  # (N, 24, 3, 3) truth local rotations (for the mean pose)


def person_features(person, uwb_rows, n_sensors: int = 6):
    """Features of one person of a session: uwb_rows = (t, ja, jb, d) of their same-person ranges."""
    ori = quat_to_matrix(person.ori)
    dist, mask = dense_distances(person.t, *uwb_rows)
    return inputs(ori, person.acc.astype(np.float64), dist, mask), ori


def sequences_from_motions(motions, seed: int, body) -> list[Sequence]:
    from gipgraph.synth import load_noise, simulate_session

    rng = np.random.default_rng(seed)
    session, _ = simulate_session(motions, load_noise(NOISES[rng.integers(len(NOISES))]), seed, body=body)
    out = []
    for k, (m, person) in enumerate(zip(motions, session.people)):
        x, ori = person_features(person, session.own_ranges(k))
        n = len(person.t)
        st = body.forward_np(m.pose[:n], m.trans[:n], m.betas, mesh=False)
        local = aa_to_matrix(m.pose[:n])
        out.append(Sequence(x, targets(st.sensor_rots[:, 5], st.joints, st.sensors, local, m.fps), local))
    return out


def procedural_sequences(n_scenes: int, seed: int, duration: float, body) -> list[Sequence]:
    from gipgraph.motion import generate_scene

    out = []
    for s in range(n_scenes):
        scene_seed = seed * 100_003 + s
        out += sequences_from_motions(generate_scene(2, duration, scene_seed, body=body), scene_seed, body)
    return out


def amass_sequences(folder: str, seed: int, body) -> list[Sequence]:
    from gipgraph.motion import load_amass

    files = sorted(Path(folder).rglob("*.npz"))
    if not files:
        raise FileNotFoundError(f"{folder}: no .npz motion files")
    out = []
    for i, f in enumerate(files):
        out += sequences_from_motions([load_amass(f)], seed + i, body)
    return out
