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


# Sensor-to-bone placement drawn per person and scene (synth.mount): rotation std in degrees,
# shift std in metres per axis. Targets follow the mounted sensors: offsets and velocity are in
# the mounted pelvis sensor's frame, as inference reads them (net/infer.to_prior).
MOUNT_ROT_DEG, MOUNT_OFFSET_M = 5.0, 0.015


def sequences_from_motions(motions, seed: int, body, mount: bool = False, *,
                           noises: tuple[str, ...]) -> list[Sequence]:
    """One sequence per person of the motions, their sensors simulated under one of the noise
    presets `noises` (configs/noise/), drawn by the seed."""
    from gipgraph.synth import load_noise, simulate_session
    from gipgraph.synth.mount import SensorMount, mounted

    rng = np.random.default_rng(seed)
    noise = load_noise(noises[rng.integers(len(noises))])
    mounts = [SensorMount.draw(rng, MOUNT_ROT_DEG, MOUNT_OFFSET_M) for _ in motions] if mount else None
    session, _ = simulate_session(motions, noise, seed, body=body, mounts=mounts)
    out = []
    for k, (m, person, own) in enumerate(zip(motions, session.people, session.own_ranges())):
        x, ori = person_features(person, own)
        n = len(person.t)
        st = body.forward_np(m.pose[:n], m.trans[:n], m.betas, mesh=False)
        rots, pts = (st.sensor_rots, st.sensors) if mounts is None else mounted(mounts[k], st.sensor_rots, st.sensors)
        local = aa_to_matrix(m.pose[:n])
        out.append(Sequence(x, targets(rots[:, 5], st.joints, pts, local, m.fps), local))
    return out


def procedural_sequences(n_scenes: int, seed: int, duration: float, body, repertoire: str = "locomotion",
                         mount: bool = False, *, noises: tuple[str, ...]) -> list[Sequence]:
    from gipgraph.motion import generate_scene

    out = []
    for s in range(n_scenes):
        scene_seed = seed * 100_003 + s
        motions = generate_scene(2, duration, scene_seed, body=body, repertoire=repertoire)
        out += sequences_from_motions(motions, scene_seed, body, mount, noises=noises)
    return out


def augmented(motion, rng: np.random.Generator, body, min_s: float = 12.0):
    """One random variant of a motion: mirrored or not, played 0.6 - 1.6x as fast, turned to a
    random heading at a random place, a random body shape, at least min_s long (short clips are
    played forwards and backwards)."""
    from gipgraph.motion.augment import extend_to, mirror, place, time_warp
    from gipgraph.motion.procedural import PersonStyle
    from gipgraph.motion.types import Motion

    m = time_warp(motion, float(rng.uniform(0.6, 1.6)))
    if rng.uniform() < 0.5:
        m = mirror(m, body.rest_joints(m.betas)[0])
    m = extend_to(m, int(min_s * m.fps))
    betas = PersonStyle.draw(rng).betas
    # Another shape puts the body's lowest point elsewhere: one vertical shift (the median over
    # frames, so jumps stay jumps) keeps it where the recorded shape had it.
    low = lambda b: body.forward_np(m.pose, m.trans, b, mesh=False).joints[:, :, 2].min(axis=1)  # noqa: E731
    shift = float(np.median(low(m.betas) - low(betas)))
    m = Motion(m.pose, m.trans + np.array([0.0, 0.0, shift]), betas, m.fps, m.name)
    x, y = rng.uniform(-3, 3, size=2)
    return place(m, float(x), float(y), float(rng.uniform(-180, 180)), body.rest_joints(betas)[0])


def clip_sequences(files: list, n_variants: int, seed: int, body, mount: bool = False, *,
                   noises: tuple[str, ...]) -> list[Sequence]:
    """n_variants augmented copies (see `augmented`) of every motion file, one person each."""
    from gipgraph.motion import load_amass

    rng = np.random.default_rng(seed)
    out = []
    for f in files:
        motion = load_amass(f)
        for _ in range(n_variants):
            out += sequences_from_motions([augmented(motion, rng, body)], int(rng.integers(2**31)), body, mount,
                                          noises=noises)
    return out


def amass_sequences(folder: str, seed: int, body, *, noises: tuple[str, ...]) -> list[Sequence]:
    from gipgraph.motion import load_amass

    files = sorted(Path(folder).rglob("*.npz"))
    if not files:
        raise FileNotFoundError(f"{folder}: no .npz motion files")
    out = []
    for i, f in enumerate(files):
        out += sequences_from_motions([load_amass(f)], seed + i, body, noises=noises)
    return out
