"""From motion to a session: body FK, IMU and UWB synthesis for every person on one clock."""

from __future__ import annotations

import numpy as np

from gipgraph.constants import SENSOR_NAMES
from gipgraph.io.session import PersonData, Session, Truth, UwbTable
from gipgraph.motion.types import Motion
from gipgraph.synth.draws import Draws
from gipgraph.synth.imu import synthesize_imu
from gipgraph.synth.mount import mounted
from gipgraph.synth.noise import NoiseModel, UwbNoise
from gipgraph.synth.uwb import RangeRows, synthesize_ranges


def common_length(motions: list[Motion]) -> int:
    """Frames that all motions share (they must have one frame rate)."""
    rates = {m.fps for m in motions}
    if len(rates) != 1:
        raise ValueError(f"motions have different frame rates {sorted(rates)}; resample them first")
    return min(m.n_frames for m in motions)


def simulate_session(motions: list[Motion], noise: NoiseModel, seed: int, body=None,
                     ids: list[str] | None = None, mounts: list | None = None) -> tuple[Session, RangeRows]:
    """Session of all motions (cut to their common length), plus the range rows with truth/NLOS flags.
    mounts: per person a `synth.mount.SensorMount` (how the sensors sit on the bones), or None:
    drawn from the noise model's imu.mount_rot_deg / mount_offset_m (ideal where both are 0).
    The noise model's `draws` says how the seed feeds the noise components (synth/draws.py)."""
    from gipgraph.body import load_body_model
    from gipgraph.runtime import progress

    if not motions:
        raise ValueError("simulate needs at least one motion")
    body = body or load_body_model()
    draw = Draws(seed, noise.draws)
    n = common_length(motions)
    fps = motions[0].fps
    ids = ids or [f"p{k + 1}" for k in range(len(motions))]
    t = np.arange(n) / fps
    if mounts is None and (noise.imu.mount_rot_deg > 0 or noise.imu.mount_offset_m > 0):
        from gipgraph.synth.mount import SensorMount

        mounts = [SensorMount.draw(draw("imu.mount"), noise.imu.mount_rot_deg, noise.imu.mount_offset_m) for _ in motions]
    people, points, joints = [], [], []
    for k, (pid, m) in progress(enumerate(zip(ids, motions)), total=len(ids), desc="simulate IMU", unit="person"):
        st = body.forward_np(m.pose[:n], m.trans[:n], m.betas, mesh=False)
        rots, pts = (st.sensor_rots, st.sensors) if mounts is None else mounted(mounts[k], st.sensor_rots, st.sensors)
        ori, acc = synthesize_imu(rots, pts, fps, noise.imu, draw)
        truth = Truth(t.copy(), m.pose[:n], m.trans[:n], m.betas)
        people.append(PersonData(pid, t.copy(), ori, acc, truth))
        points.append(pts)
        joints.append(st.joints)
    session, rows = with_ranges(people, points, joints, fps, noise.uwb, draw)
    if noise.imu.clock_offset_s > 0 or noise.imu.clock_drift_ppm > 0:  # no draws otherwise: sessions as they were
        for person in session.people:
            offset = draw("imu.clock").normal(0.0, noise.imu.clock_offset_s)
            drift = draw("imu.clock").normal(0.0, noise.imu.clock_drift_ppm) * 1e-6
            person.t = person.t + offset + drift * person.t
            person.truth.t = person.t.copy()  # the truth is on the person's clock (FORMATS.md)
    if noise.imu.timestamp_jitter_s > 0:
        for person in session.people:
            step = np.min(np.diff(person.t)) if len(person.t) > 1 else 1.0
            jitter = np.clip(draw("imu.stamp_jitter").normal(0.0, noise.imu.timestamp_jitter_s, size=len(person.t)), -0.4 * step, 0.4 * step)
            person.t = person.t + jitter
            person.truth.t = person.t.copy()  # each truth frame keeps the stamp of its IMU frame
    return session, rows


def with_ranges(people: list[PersonData], points: list[np.ndarray], joints: list[np.ndarray], fps: float,
                uwb: UwbNoise, rng: Draws | np.random.Generator) -> tuple[Session, RangeRows]:
    """The session of `people` with UWB ranges synthesised among everybody's sensor points
    (per person (N, 6, 3)), their joints (N, 24, 3) blocking the paths; columns person-major."""
    rows = synthesize_ranges(np.concatenate(points, axis=1), np.stack(joints, axis=1), fps, uwb, rng)
    sensors = [f"{p.id}/{s}" for p in people for s in SENSOR_NAMES]
    return Session(people, UwbTable(rows.t, rows.a, rows.b, rows.d, sensors)), rows
