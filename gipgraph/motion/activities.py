"""Whole-body activities of the full procedural repertoire, layered over the gait and gestures.

Each activity is a set of joint-angle signals (SMPL canonical frame: x to the body's left, y
up, z forward; +x tips a downward bone backwards and an upward bone forwards) weighted by the
activity's smoothed mask, so a person eases into and out of it. The parameters of every
segment (depth, speed, side, amplitude) are drawn from the scene's generator:

- CROUCH: squat or kneel on one knee; BEND: torso bend forward or sideways and twist;
- KICK / PUNCH: fast excursions of one leg / arm (0.3 - 0.7 s) from a guard stance;
- DANCE: rhythmic hips, knees and arms on a beat of 1.5 - 2.6 Hz;
- SPIN: fast turns come from the path (the root's heading); the arms open;
- JUMP: crouch, flight (the body lifted 0.1 - 0.45 m, knees tucked), land;
- FLOOR: lie face up or down, or crawl on hands and knees, then get up (1.5 s transitions);
- SPRINT: the gait at sprint speed with deeper knee flexion.

The body is put on the floor afterwards by its lowest joint (procedural._grounded_trans), so
kneeling and lying touch the floor; a jump's flight is returned as a lift above that.
"""

from __future__ import annotations

import numpy as np

from gipgraph.geometry import true_runs
from gipgraph.motion.procedural import Behaviour, _euler, _smooth_weight
from gipgraph.rotations import aa_to_matrix, matrix_to_aa

CROUCH, BEND, KICK, PUNCH, DANCE, SPIN, JUMP, FLOOR, SPRINT = (
    Behaviour.CROUCH, Behaviour.BEND, Behaviour.KICK, Behaviour.PUNCH, Behaviour.DANCE, Behaviour.SPIN,
    Behaviour.JUMP, Behaviour.FLOOR, Behaviour.SPRINT)


def _per_segment(mask: np.ndarray, draw) -> np.ndarray:
    """(T,) signal holding draw() constant over each segment of mask (0 elsewhere)."""
    out = np.zeros(len(mask))
    for a, b in true_runs(mask):
        out[a:b] = draw()
    return out


def _pulses(mask: np.ndarray, fps: float, rng: np.random.Generator, dur: tuple, gap: tuple) -> np.ndarray:
    """(T,) smooth bumps in [0, 1] (sin^2 over dur s), separated by gap s, inside mask."""
    out = np.zeros(len(mask))
    for a, b in true_runs(mask):
        t = a + int(rng.uniform(0.1, 0.5) * fps)
        while t < b:
            n = int(rng.uniform(*dur) * fps)
            x = np.sin(np.pi * np.arange(n) / max(n - 1, 1)) ** 2
            out[t:t + n] = x[: max(0, min(n, len(out) - t))]
            t += n + int(rng.uniform(*gap) * fps)
    return out * mask


def _blend(pose: np.ndarray, joint: int, target: np.ndarray, w: np.ndarray) -> None:
    """pose[:, joint] moved towards target (T, 3) axis-angle by weight w (T,)."""
    pose[:, joint] = (1 - w[:, None]) * pose[:, joint] + w[:, None] * target


def add_activities(pose: np.ndarray, beh: np.ndarray, speed: np.ndarray, fps: float,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Layer the activities of `beh` (T,) over pose (T, 24, 3). Returns (pose, lift (T,) m)."""
    pose = pose.copy()
    n = len(pose)
    t = np.arange(n) / fps
    zero = np.zeros(n)
    w = {b: _smooth_weight(beh == b, fps, 1.5 if b == FLOOR else 0.5) for b in range(CROUCH, SPRINT + 1)}

    # CROUCH: squat (both legs) or kneel (one shin on the floor), depth per segment.
    depth = _per_segment(beh == CROUCH, lambda: rng.uniform(0.3, 1.0))
    kneel = _per_segment(beh == CROUCH, lambda: float(rng.uniform() < 0.4)) * w[CROUCH]
    squat = w[CROUCH] * (1 - kneel)
    for hip, knee in ((1, 4), (2, 5)):
        _blend(pose, hip, _euler(-np.radians(100) * depth, zero, zero, n), squat)
        _blend(pose, knee, _euler(np.radians(125) * depth, zero, zero, n), squat)
    _blend(pose, 1, _euler(np.full(n, -np.radians(90)), zero, zero, n), kneel)
    _blend(pose, 4, _euler(np.full(n, np.radians(90)), zero, zero, n), kneel)
    _blend(pose, 2, _euler(np.full(n, np.radians(5)), zero, zero, n), kneel)
    _blend(pose, 5, _euler(np.full(n, np.radians(115)), zero, zero, n), kneel)
    _blend(pose, 3, _euler(np.radians(30) * depth, zero, zero, n), w[CROUCH])

    # BEND: torso forward / sideways and twist, spread over the three spine joints.
    fwd = _per_segment(beh == BEND, lambda: rng.uniform(-0.3, 1.3))
    side = _per_segment(beh == BEND, lambda: rng.uniform(-0.6, 0.6))
    twist = _per_segment(beh == BEND, lambda: rng.uniform(-0.8, 0.8))
    slow = 0.5 + 0.5 * np.sin(2 * np.pi * rng.uniform(0.1, 0.4) * t)
    for j in (3, 6, 9):
        _blend(pose, j, _euler(fwd * slow / 3, twist * slow / 3, side * slow / 3, n), w[BEND])

    # KICK: one leg swings forward and the knee snaps straight; PUNCH: one arm extends forward.
    kick = _pulses(beh == KICK, fps, rng, (0.35, 0.7), (0.3, 1.2))
    kick_leg = _per_segment(beh == KICK, lambda: float(rng.integers(2)))
    height = _per_segment(beh == KICK, lambda: rng.uniform(0.5, 1.0))
    for leg, (hip, knee) in enumerate(((1, 4), (2, 5))):
        k = kick * (kick_leg == leg) * w[KICK]
        _blend(pose, hip, _euler(-np.radians(110) * height * np.ones(n), zero, zero, n), k)
        _blend(pose, knee, _euler(np.radians(70) * (1 - np.sin(np.pi * kick) ** 2) + 0.1, zero, zero, n), k)
    punch = _pulses(beh == PUNCH, fps, rng, (0.25, 0.5), (0.1, 0.8))
    punch_arm = _pulses(beh == PUNCH, fps, rng, (0.2, 0.3), (0.5, 1.5)) > 0.5
    for arm, (shoulder, elbow, sgn) in enumerate(((16, 18, 1.0), (17, 19, -1.0))):
        guard = w[PUNCH]
        _blend(pose, shoulder, _euler(zero, -sgn * np.radians(60) * np.ones(n), -sgn * np.radians(50) * np.ones(n), n), guard)
        _blend(pose, elbow, _euler(zero, -sgn * np.radians(120) * np.ones(n), zero, n), guard)
        p = punch * ((punch_arm if arm else ~punch_arm).astype(float)) * guard
        _blend(pose, shoulder, _euler(zero, -sgn * np.radians(90) * np.ones(n), zero, n), p)
        _blend(pose, elbow, np.zeros((n, 3)), p)

    # DANCE: rhythmic bounce, hip sway and arm patterns on one beat per segment.
    beat = _per_segment(beh == DANCE, lambda: rng.uniform(1.5, 2.6))
    phase = 2 * np.pi * np.cumsum(beat) / fps
    amp = _per_segment(beh == DANCE, lambda: rng.uniform(0.5, 1.2))
    for hip, knee, s in ((1, 4, 1.0), (2, 5, -1.0)):
        _blend(pose, hip, _euler(-np.radians(25) * amp * (0.5 + 0.5 * np.sin(phase)), zero,
                                 s * np.radians(10) * amp * np.sin(phase / 2), n), w[DANCE])
        _blend(pose, knee, _euler(np.radians(40) * amp * (0.5 + 0.5 * np.sin(phase)), zero, zero, n), w[DANCE])
    for shoulder, elbow, sgn, off in ((16, 18, 1.0, 0.0), (17, 19, -1.0, np.pi)):
        _blend(pose, shoulder, _euler(np.radians(40) * amp * np.sin(phase / 2 + off), zero,
                                      sgn * (-np.radians(30) + np.radians(70) * amp * np.sin(phase + off)), n), w[DANCE])
        _blend(pose, elbow, _euler(zero, -sgn * np.radians(50 + 40 * np.sin(phase)), zero, n), w[DANCE])
    _blend(pose, 3, _euler(zero, np.radians(15) * amp * np.sin(phase / 2), np.radians(10) * amp * np.sin(phase), n), w[DANCE])

    # SPIN: the path turns the root; arms open for balance.
    for shoulder, sgn in ((16, 1.0), (17, -1.0)):
        _blend(pose, shoulder, _euler(zero, zero, -sgn * np.radians(30) * np.ones(n), n), w[SPIN])

    # JUMP: crouch before and after each flight, knees tucked in flight.
    rate = _per_segment(beh == JUMP, lambda: rng.uniform(0.7, 1.4))
    high = _per_segment(beh == JUMP, lambda: rng.uniform(0.1, 0.45))
    jphase = (np.cumsum(rate) / fps) % 1.0
    flight = (jphase > 0.45) * np.sin(np.pi * np.clip((jphase - 0.45) / 0.55, 0, 1))
    bend = (jphase <= 0.45) * np.sin(np.pi * jphase / 0.45) + 0.5 * flight
    lift = high * flight * w[JUMP]
    for hip, knee in ((1, 4), (2, 5)):
        _blend(pose, hip, _euler(-np.radians(60) * bend, zero, zero, n), w[JUMP])
        _blend(pose, knee, _euler(np.radians(80) * bend, zero, zero, n), w[JUMP])
    for shoulder, sgn in ((16, 1.0), (17, -1.0)):
        _blend(pose, shoulder, _euler(-np.radians(80) * flight, zero, -sgn * np.radians(40) * (1 - flight), n), w[JUMP])

    # SPRINT: deeper knee flexion and arm drive (the path sets the speed).
    _blend(pose, 4, pose[:, 4] * 1.3, w[SPRINT])
    _blend(pose, 5, pose[:, 5] * 1.3, w[SPRINT])
    _blend(pose, 18, pose[:, 18] * 1.4, w[SPRINT])
    _blend(pose, 19, pose[:, 19] * 1.4, w[SPRINT])

    _floor(pose, beh == FLOOR, w[FLOOR], speed, fps, rng)
    return pose, lift


def _floor(pose: np.ndarray, mask: np.ndarray, w: np.ndarray, speed: np.ndarray, fps: float,
           rng: np.random.Generator) -> None:
    """Lying face up / down, or on hands and knees (crawling when the path moves): the root
    pitched about the body's left axis, limbs placed for the posture."""
    n = len(pose)
    zero = np.zeros(n)
    style = np.zeros(n)  # 0 face up, 1 face down, 2 hands and knees (always, where the path moves)
    for a, b in true_runs(mask):
        style[a:b] = 2.0 if speed[a:b].mean() > 0.05 else float(rng.integers(3))
    pitch = np.where(style == 0, -np.pi / 2, np.pi / 2) * w  # + tips the body's up axis forwards
    tilt = matrix_to_aa(aa_to_matrix(pose[:, 0]) @ aa_to_matrix(np.stack([pitch, zero, zero], 1)))
    pose[:, 0] = tilt
    crawl = (style == 2) * w
    flat = (style != 2) * w
    phase = 2 * np.pi * np.cumsum(0.4 + 1.5 * np.clip(speed, 0, 0.6)) / fps
    wiggle = np.radians(20) * np.clip(speed / 0.3, 0, 1)
    for hip, knee, shoulder, elbow, sgn, off in ((1, 4, 16, 18, 1.0, 0.0), (2, 5, 17, 19, -1.0, np.pi)):
        _blend(pose, hip, _euler(-np.radians(90) + wiggle * np.sin(phase + off), zero, zero, n), crawl)
        _blend(pose, knee, _euler(np.full(n, np.radians(90)), zero, zero, n), crawl)
        _blend(pose, shoulder, _euler(zero, -sgn * (np.radians(90) + wiggle * np.sin(phase + off + np.pi)), zero, n), crawl)
        _blend(pose, elbow, np.zeros((n, 3)), crawl)
        legs = np.radians(10) * np.sin(phase / 3 + off)
        _blend(pose, hip, _euler(legs, zero, sgn * np.radians(8) * np.ones(n), n), flat)
        _blend(pose, knee, _euler(np.radians(10) + np.abs(legs), zero, zero, n), flat)
        _blend(pose, shoulder, _euler(zero, zero, -sgn * np.radians(60) * (1 + 0.3 * np.sin(phase / 4 + off)), n), flat)
    for j in (3, 6, 9, 12, 15):
        _blend(pose, j, np.zeros((n, 3)), flat)
        _blend(pose, j, np.zeros((n, 3)), crawl)
    _blend(pose, 12, _euler(np.full(n, -np.radians(35)), zero, zero, n), crawl)  # look forward
