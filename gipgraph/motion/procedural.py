"""Procedural multi-person motion: people who walk, jog, turn, talk, stretch and meet in a room.

Each person is an agent steered at the working rate by one behaviour at a time (a few seconds
each): locomotion on curved paths, in-place activities, and interactions with a partner
(approach, circle, walk side by side). The agents' paths give speed, heading and a gait phase;
poses follow from those by gait cycles (hip/knee/ankle flexion, pelvis bob and sway, arm swing)
blended with upper-body layers (gestures, stretching, waving), and the body is put on the floor
by forward kinematics. Everything random comes from one seeded generator.

Angles are SMPL local joint rotations (canonical frame: x to the body's left, y up, z forward):
+x rotation tips a bone's end backwards (knee flexion), -x forwards (hip flexion).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from gipgraph.constants import WORKING_FPS
from gipgraph.geometry import floor_height
from gipgraph.motion.types import Motion
from gipgraph.rotations import matrix_to_aa, rot_z


class Behaviour(IntEnum):
    WALK = 0
    JOG = 1
    TURN = 2
    STAND_TALK = 3
    STRETCH = 4
    JOG_IN_PLACE = 5
    WAVE = 6
    APPROACH = 7
    CIRCLE = 8
    SIDE_BY_SIDE = 9
    # The full repertoire adds these (whole-body activities, see `activities.py`).
    CROUCH = 10
    BEND = 11
    KICK = 12
    PUNCH = 13
    DANCE = 14
    SPIN = 15
    JUMP = 16
    FLOOR = 17
    SPRINT = 18


STATIONARY = {Behaviour.TURN, Behaviour.STAND_TALK, Behaviour.STRETCH, Behaviour.JOG_IN_PLACE, Behaviour.WAVE,
              Behaviour.CROUCH, Behaviour.BEND, Behaviour.KICK, Behaviour.PUNCH, Behaviour.DANCE, Behaviour.SPIN,
              Behaviour.JUMP}
INTERACTIVE = {Behaviour.APPROACH, Behaviour.CIRCLE, Behaviour.SIDE_BY_SIDE, Behaviour.STAND_TALK}
# Relative frequency of each behaviour when a new segment starts, per repertoire. `locomotion`
# is the original generator (walking, talking, meeting: the evaluation scenes); `full` adds
# whole-body activities for training. Zero weights at the end keep `locomotion` draw-for-draw
# identical to the generator before the full repertoire existed.
REPERTOIRES = {
    "locomotion": np.array([0.26, 0.10, 0.06, 0.12, 0.05, 0.05, 0.05, 0.12, 0.09, 0.10] + [0.0] * 9),
    "full": np.array([0.14, 0.05, 0.04, 0.05, 0.03, 0.03, 0.03, 0.05, 0.04, 0.04,
                      0.06, 0.06, 0.05, 0.05, 0.06, 0.04, 0.05, 0.06, 0.03]),
}
BEHAVIOUR_WEIGHTS = REPERTOIRES["locomotion"]


@dataclass(frozen=True)
class PersonStyle:
    """Per-person traits drawn once per seed."""

    walk_speed: float  # m/s
    jog_speed: float
    arm_swing: float  # scale of the arm swing
    gesture: float  # scale of talking gestures
    betas: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "PersonStyle":
        betas = np.clip(rng.normal(0.0, [1.0, 1.0, 0.8, 0.8, 0.6, 0.5, 0.5, 0.5, 0.5, 0.5]), -2.5, 2.5)
        return cls(walk_speed=rng.uniform(0.8, 1.6), jog_speed=rng.uniform(2.0, 3.2),
                   arm_swing=rng.uniform(0.6, 1.4), gesture=rng.uniform(0.5, 1.5), betas=betas)


@dataclass
class _Agent:
    pos: np.ndarray
    heading: float
    speed: float
    style: PersonStyle
    behaviour: Behaviour = Behaviour.WALK
    left_s: float = 0.0
    partner: int = -1
    turn_rate: float = 0.0
    circle_dir: float = 1.0
    side: float = 1.0
    facing: float = 0.0  # body heading minus path heading (sideways or backwards steps)
    weights: np.ndarray = None  # the repertoire's behaviour weights


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


class _Room:
    def __init__(self, size_m: float) -> None:
        self.half = size_m / 2

    def steer_inside(self, pos: np.ndarray, heading: float) -> float | None:
        """Heading toward the room centre when close to a wall, else None."""
        if np.max(np.abs(pos)) < self.half - 1.0:
            return None
        return float(np.arctan2(-pos[1], -pos[0]))


def _pick_behaviour(agent: _Agent, index: int, n_people: int, rng: np.random.Generator) -> None:
    w = agent.weights.copy()
    if n_people < 2:
        w[[Behaviour.APPROACH, Behaviour.CIRCLE, Behaviour.SIDE_BY_SIDE]] = 0.0
    agent.behaviour = Behaviour(rng.choice(len(w), p=w / w.sum()))
    agent.left_s = rng.uniform(3.0, 8.0)
    others = [k for k in range(n_people) if k != index]
    agent.partner = int(rng.choice(others)) if others else -1
    agent.turn_rate = rng.uniform(-0.5, 0.5)
    agent.circle_dir = rng.choice([-1.0, 1.0])
    agent.side = rng.choice([-1.0, 1.0])
    if agent.behaviour == Behaviour.TURN:
        agent.left_s = rng.uniform(1.5, 3.0)
        agent.turn_rate = rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 1.4)
    if agent.weights[Behaviour.CROUCH:].sum() > 0:  # the full repertoire only (keeps `locomotion` draws)
        agent.facing = 0.0
        if agent.behaviour == Behaviour.WALK and rng.uniform() < 0.35:
            agent.facing = float(rng.choice([np.pi / 2, -np.pi / 2, np.pi]))  # side or back steps
            agent.left_s = rng.uniform(1.5, 4.0)
        if agent.behaviour == Behaviour.SPIN:
            agent.left_s = rng.uniform(1.0, 3.0)
            agent.turn_rate = rng.choice([-1.0, 1.0]) * rng.uniform(3.0, 7.0)
        if agent.behaviour == Behaviour.FLOOR:
            agent.left_s = rng.uniform(4.0, 9.0)


def _desired(agent: _Agent, agents: list[_Agent], room: _Room, rng: np.random.Generator) -> tuple[float, float]:
    """(desired speed, desired heading) of one agent under its behaviour."""
    b, st = agent.behaviour, agent.style
    partner = agents[agent.partner] if agent.partner >= 0 else None
    to_partner = (partner.pos - agent.pos) if partner is not None else np.array([1.0, 0.0])
    dist = float(np.linalg.norm(to_partner))
    face_partner = float(np.arctan2(to_partner[1], to_partner[0]))
    if b in (Behaviour.WALK, Behaviour.JOG):
        agent.turn_rate = float(np.clip(agent.turn_rate + rng.normal(0, 0.02), -0.8, 0.8))
        speed = st.walk_speed if b == Behaviour.WALK else st.jog_speed
        heading = agent.heading + agent.turn_rate * 0.5
    elif b == Behaviour.TURN:
        speed, heading = 0.0, agent.heading + agent.turn_rate * 0.5
    elif b == Behaviour.STAND_TALK:
        speed, heading = 0.0, face_partner if partner is not None else agent.heading
    elif b in (Behaviour.STRETCH, Behaviour.JOG_IN_PLACE, Behaviour.WAVE, Behaviour.CROUCH, Behaviour.BEND,
               Behaviour.KICK, Behaviour.PUNCH, Behaviour.DANCE, Behaviour.JUMP):
        speed, heading = 0.0, agent.heading
    elif b == Behaviour.SPIN:
        speed, heading = 0.0, agent.heading + agent.turn_rate * 0.5
    elif b == Behaviour.FLOOR:  # lying still or crawling slowly
        agent.turn_rate = float(np.clip(agent.turn_rate + rng.normal(0, 0.02), -0.5, 0.5))
        speed, heading = (0.3 if agent.circle_dir > 0 else 0.0), agent.heading + agent.turn_rate * 0.5
    elif b == Behaviour.SPRINT:
        agent.turn_rate = float(np.clip(agent.turn_rate + rng.normal(0, 0.01), -0.3, 0.3))
        speed, heading = st.jog_speed * 1.7, agent.heading + agent.turn_rate * 0.5
    elif b == Behaviour.APPROACH:
        speed, heading = (st.walk_speed if dist > 1.3 else 0.0), face_partner
        if dist <= 1.3:
            agent.behaviour = Behaviour.STAND_TALK
    elif b == Behaviour.CIRCLE:
        radius = 2.0
        tangent = face_partner + agent.circle_dir * np.pi / 2
        heading = tangent - agent.circle_dir * np.clip(dist - radius, -1.0, 1.0) * 0.8
        speed = st.walk_speed
    else:  # SIDE_BY_SIDE: walk on the partner's side, at its heading
        lateral = np.array([-np.sin(partner.heading), np.cos(partner.heading)]) * agent.side * 0.9
        target = partner.pos + lateral + 0.6 * np.array([np.cos(partner.heading), np.sin(partner.heading)])
        err = target - agent.pos
        heading = float(np.arctan2(err[1], err[0])) if np.linalg.norm(err) > 0.2 else partner.heading
        speed = float(np.clip(partner.speed + 0.8 * np.linalg.norm(err), 0.0, st.jog_speed))
        if partner.speed < 0.2 and np.linalg.norm(err) < 0.4:
            speed, heading = 0.0, face_partner
    wall = room.steer_inside(agent.pos, agent.heading)
    if wall is not None and speed > 0:
        heading = wall
    return speed, heading


def _simulate_paths(n_people: int, n_frames: int, fps: float, room_m: float,
                    styles: list[PersonStyle], rng: np.random.Generator, weights: np.ndarray = BEHAVIOUR_WEIGHTS):
    """Per person: position (T, 2), heading (T,), speed (T,), behaviour (T,), facing offset (T,)."""
    room = _Room(room_m)
    agents = []
    for k in range(n_people):
        for _ in range(100):
            pos = rng.uniform(-room.half + 0.5, room.half - 0.5, size=2)
            if all(np.linalg.norm(pos - a.pos) > 0.8 for a in agents):
                break
        agents.append(_Agent(pos=pos, heading=rng.uniform(-np.pi, np.pi), speed=0.0, style=styles[k], weights=weights))
    out_pos = np.zeros((n_people, n_frames, 2))
    out_head = np.zeros((n_people, n_frames))
    out_speed = np.zeros((n_people, n_frames))
    out_beh = np.zeros((n_people, n_frames), dtype=np.int64)
    out_face = np.zeros((n_people, n_frames))
    dt = 1.0 / fps
    for t in range(n_frames):
        for k, a in enumerate(agents):
            if a.left_s <= 0:
                _pick_behaviour(a, k, n_people, rng)
            a.left_s -= dt
            speed, heading = _desired(a, agents, room, rng)
            max_turn = (8.0 if a.behaviour == Behaviour.SPIN else 2.5 if a.speed < 0.5 else 1.6) * dt
            a.heading = _wrap(a.heading + np.clip(_wrap(heading - a.heading), -max_turn, max_turn))
            a.speed += float(np.clip(speed - a.speed, -2.0 * dt, 1.5 * dt))
            vel = a.speed * np.array([np.cos(a.heading), np.sin(a.heading)])
            for j, other in enumerate(agents):  # keep people apart
                gap = a.pos - other.pos
                d = np.linalg.norm(gap)
                if j != k and d < 0.7:
                    vel += (0.7 - d) * 3.0 * gap / max(d, 1e-6)
            a.pos = a.pos + vel * dt
            out_pos[k, t], out_head[k, t], out_speed[k, t], out_beh[k, t] = a.pos, a.heading, a.speed, a.behaviour
            out_face[k, t] = a.facing
    return out_pos, out_head, out_speed, out_beh, out_face


def _smooth_weight(mask: np.ndarray, fps: float, ramp_s: float = 0.5) -> np.ndarray:
    """0/1 activity mask -> weight that ramps in and out over ramp_s (moving average)."""
    n = max(1, int(ramp_s * fps))
    kernel = np.ones(n) / n
    return np.clip(np.convolve(mask.astype(float), kernel, mode="same"), 0.0, 1.0)


def _noise(n: int, fps: float, rng: np.random.Generator, lo: float = 0.2, hi: float = 1.0) -> np.ndarray:
    """Smooth zero-mean signal in [-1, 1]: a sum of three random sinusoids."""
    t = np.arange(n) / fps
    out = sum(np.sin(2 * np.pi * rng.uniform(lo, hi) * t + rng.uniform(0, 2 * np.pi)) for _ in range(3))
    return out / 3.0


def _axis_rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """(T,) angles -> (T, 3, 3) rotations about body axis 0 (x), 1 (y) or 2 (z)."""
    if axis == 2:
        return rot_z(angle)
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i, j = (1, 2) if axis == 0 else (2, 0)
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, -s, s, c
    return out


def _euler(x: np.ndarray | float, y: np.ndarray | float, z: np.ndarray | float, n: int) -> np.ndarray:
    """Local rotation R_x(x) R_y(y) R_z(z) for (T,) angle signals -> (T, 3) axis-angle."""
    full = lambda a: np.broadcast_to(np.asarray(a, dtype=float), (n,))
    r = _axis_rot(0, full(x)) @ _axis_rot(1, full(y)) @ _axis_rot(2, full(z))
    return matrix_to_aa(r)


def _synthesise_pose(heading: np.ndarray, speed: np.ndarray, beh: np.ndarray, style: PersonStyle,
                     fps: float, rng: np.random.Generator) -> np.ndarray:
    """Gait and upper-body layers -> (T, 24, 3) local axis-angle, root in the z-up world."""
    n = len(speed)
    w = {b: _smooth_weight(beh == b, fps) for b in Behaviour}
    in_place = w[Behaviour.JOG_IN_PLACE]
    jog = np.clip((speed - 1.6) / 0.8, 0.0, 1.0)
    # Gait cycle frequency (Hz) grows with speed; stride = speed / frequency.
    freq = np.where(speed > 0.05, 0.55 + 0.3 * np.minimum(speed, 1.8) + 0.25 * jog, 0.9)
    freq = freq * (1 - in_place) + 1.5 * in_place
    phase = 2 * np.pi * np.cumsum(freq) / fps + rng.uniform(0, 2 * np.pi)
    moving = np.clip(speed / 0.5, 0.0, 1.0)
    stepping = np.maximum(moving, np.maximum(in_place, 0.35 * w[Behaviour.TURN]))
    half_stride = speed / (2 * freq)
    hip_amp = np.arctan2(half_stride / 2, 0.85) * 1.2 * moving + 0.1 * w[Behaviour.TURN]
    knee_amp = np.radians(45 + 45 * jog) * stepping + np.radians(50) * in_place
    pose = np.zeros((n, 24, 3))
    for side, (hip, knee, ankle, offset) in enumerate(((1, 4, 7, 0.0), (2, 5, 8, np.pi))):
        ph = phase + offset
        swing = np.maximum(np.cos(ph), 0.0) ** 1.5
        hip_x = -hip_amp * np.sin(ph) - np.radians(55) * in_place * swing - np.radians(8) * jog
        knee_x = np.radians(5) + knee_amp * swing
        pose[:, hip] = _euler(hip_x, 0.0, 0.0, n)
        pose[:, knee] = _euler(knee_x, 0.0, 0.0, n)
        pose[:, ankle] = _euler(np.radians(10) * np.sin(ph) * stepping, 0.0, 0.0, n)
    # Upper body: arm swing opposite to the legs, gestures, stretching, waving.
    talk = w[Behaviour.STAND_TALK]
    stretch = w[Behaviour.STRETCH] * (0.5 - 0.5 * np.cos(2 * np.pi * 0.25 * np.arange(n) / fps))
    wave = w[Behaviour.WAVE]
    swing_amp = np.radians(18 + 25 * jog) * style.arm_swing * moving
    for side, (collar, shoulder, elbow, sgn, offset) in enumerate(((13, 16, 18, 1.0, np.pi), (14, 17, 19, -1.0, 0.0))):
        gest = style.gesture * talk
        raise_up = stretch + (wave if side == 1 else 0.0)
        sh_x = swing_amp * np.sin(phase + offset) - np.radians(35) * gest * (0.5 + 0.5 * _noise(n, fps, rng))
        sh_z = sgn * (-np.radians(72) + np.radians(150) * raise_up + np.radians(8) * gest * _noise(n, fps, rng))
        flex = (np.radians(15 + 65 * jog) * moving + np.radians(70) * gest * (0.6 + 0.4 * _noise(n, fps, rng))
                + np.radians(60 + 30 * np.sin(2 * np.pi * 2.0 * np.arange(n) / fps)) * (wave if side == 1 else 0.0))
        pose[:, shoulder] = _euler(sh_x, 0.0, sh_z, n)
        pose[:, elbow] = _euler(0.0, -sgn * flex, 0.0, n)
        pose[:, collar] = _euler(0.0, 0.0, sgn * np.radians(5) * raise_up, n)
    lean = np.radians(3 + 8 * jog) * moving + np.radians(15) * stretch * _noise(n, fps, rng, 0.1, 0.3)
    for j in (3, 6, 9):
        pose[:, j] = _euler(lean / 3, np.radians(4) * moving * np.sin(phase) / 3, 0.0, n)
    nod = np.radians(8) * talk * _noise(n, fps, rng, 0.5, 1.5)
    pose[:, 12] = _euler(nod / 2, np.radians(15) * talk * _noise(n, fps, rng, 0.1, 0.4), 0.0, n)
    pose[:, 15] = _euler(nod / 2, 0.0, 0.0, n)
    # Root: facing `heading` in the z-up world, with pelvis sway about the body's up axis.
    sway = _axis_rot(1, np.radians(5) * stepping * np.sin(phase)) @ _axis_rot(2, np.radians(3) * stepping * np.sin(2 * phase))
    up = _axis_rot(0, np.full(n, np.pi / 2))
    pose[:, 0] = matrix_to_aa(rot_z(heading + np.pi / 2) @ up @ sway)
    return pose


def _grounded_trans(pose: np.ndarray, pos_xy: np.ndarray, betas: np.ndarray, body,
                    whole_body: bool = False) -> np.ndarray:
    """Root translation putting the pelvis at pos_xy and the lowest foot joint on the floor
    (whole_body: the lowest point of any joint, for kneeling, lying and crawling)."""
    rest_pelvis = body.rest_joints(betas)[0]
    joints = body.forward_np(pose, None, betas, mesh=False).joints
    trans = np.zeros((len(pose), 3))
    trans[:, :2] = pos_xy - rest_pelvis[:2]
    if whole_body:
        trans[:, 2] = floor_height(joints)
    else:
        trans[:, 2] = 0.05 - joints[:, [7, 8, 10, 11], 2].min(axis=1)
    return trans


def generate_scene(n_people: int, duration_s: float, seed: int, room_m: float = 10.0,
                   fps: float = WORKING_FPS, body=None, repertoire: str = "locomotion") -> list[Motion]:
    """Motions of n_people sharing one room, all on the same clock. `repertoire`: "locomotion"
    (walk, jog, turn, talk, meet: the evaluation scenes) or "full" (plus crouch, bend and twist,
    kicks, punches, dance, spins, jumps, lying and crawling, side/back steps, sprints)."""
    from gipgraph.body import load_body_model
    from gipgraph.motion.activities import add_activities

    if n_people < 1 or duration_s <= 0:
        raise ValueError(f"need n_people >= 1 and duration_s > 0, got {n_people}, {duration_s}")
    if repertoire not in REPERTOIRES:
        raise ValueError(f"repertoire {repertoire!r}: expected one of {', '.join(REPERTOIRES)}")
    body = body or load_body_model()
    rng = np.random.default_rng(seed)
    styles = [PersonStyle.draw(rng) for _ in range(n_people)]
    n = int(round(duration_s * fps))
    full = repertoire != "locomotion"
    pos, heading, speed, beh, facing = _simulate_paths(n_people, n, fps, room_m, styles, rng, REPERTOIRES[repertoire])
    motions = []
    for k in range(n_people):
        pose = _synthesise_pose(heading[k] + facing[k], speed[k], beh[k], styles[k], fps, rng)
        lift = np.zeros(n)
        if full:
            pose, lift = add_activities(pose, beh[k], speed[k], fps, rng)
        trans = _grounded_trans(pose, pos[k], styles[k].betas, body, whole_body=full)
        trans[:, 2] += lift
        motions.append(Motion(pose, trans, styles[k].betas, fps, name=f"p{k + 1}"))
    return motions
