"""Per-person priors: what the individual estimator hands to the graph.

One interface, two sources: `oracle` (the session's ground truth passed through a prior-noise
model, for studying the graph alone) and `network` (the S4 estimator, added by the network work).
A prior lives in its own frame: translation starts at 0; orientations share the world frame.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gipgraph.constants import FOOT_JOINTS
from gipgraph.geometry import floor_height


@dataclass
class PersonPrior:
    """One person's prior over a whole sequence, in the person's own frame (trans starts at 0;
    orientations in the shared world frame): what the network, the oracle or the mean-pose
    baseline hands to the graph, with per-frame sigmas."""

    id: str
    t: np.ndarray  # (N,) seconds, the person's IMU clock
    pose: np.ndarray  # (N, 24, 3) axis-angle, world root orientation
    trans: np.ndarray  # (N, 3) integrated root translation, trans[0] = 0
    sensor_offsets: np.ndarray  # (N, 6, 3) sensor minus root, world frame
    offset_sigma: np.ndarray  # (N, 6) metres
    disp_sigma: np.ndarray  # (N,) metres, per-frame sigma of the root displacement into frame n
    contacts: np.ndarray  # (N, 2) bool, left/right foot on the ground
    foot_offsets: np.ndarray  # (N, 2, 3) foot minus root, world frame
    floor_height: np.ndarray  # (N,) root height above the floor the body rests on (geometry.floor_height)
    # (N, 3) the root from the IMUs (inertial.py): the pelvis's alone as made, the mean of every
    # IMU's once the pose fit has placed the sensors (`pose.inertial_sensors`). Valid up to a start
    # position and velocity; the graph uses its second differences. None (given) -> NaN: not available.
    imu_trans: np.ndarray | None = None
    # (N,) m, the sigma of imu_trans's second differences between keyframes as its source states
    # it (the mean of six IMUs is steadier than the pelvis's alone: `pose.inertial_sigma`); NaN:
    # the solver's imu_sigma. None (given) -> NaN.
    imu_sigma: np.ndarray | None = None
    # (N,) the source's own velocity scale error: the displacement sigma into frame n grows by
    # this fraction of the distance at least (the solver's drift_fraction is the floor). A learned
    # velocity errs in proportion to the motion on data unlike its training; None (given) -> 0.
    drift_fraction: np.ndarray | None = None
    # (N,) m/s per axis: the sigma of a velocity error that persists over a keyframe step (so it
    # adds up linearly over the step's frames, where disp_sigma's independent errors add in
    # quadrature): what a source that misreads the motion gets wrong for a while. The network's
    # grows with its disagreement with the IMUs (net.infer.NETWORK_VEL_BIAS); None (given) -> 0.
    vel_bias_sigma: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.imu_trans is None:
            self.imu_trans = np.full((len(self.t), 3), np.nan)
        if self.imu_sigma is None:
            self.imu_sigma = np.full(len(self.t), np.nan)
        if self.drift_fraction is None:
            self.drift_fraction = np.zeros(len(self.t))
        if self.vel_bias_sigma is None:
            self.vel_bias_sigma = np.zeros(len(self.t))

    @property
    def sensors(self) -> np.ndarray:
        """(N, 6, 3) prior sensor positions in the person's own frame."""
        return self.trans[:, None] + self.sensor_offsets

    def sensors_at(self, frames: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """`sensors[frames, columns]` (K, 3) without building the whole (N, 6, 3) array."""
        return self.trans[frames] + self.sensor_offsets[frames, columns]

    def cut(self, start: int = 0, stop: int | None = None) -> "PersonPrior":
        """Frames start .. stop-1 (views of these arrays, trans not re-zeroed)."""
        return PersonPrior(self.id, **{k: v[start:stop] for k, v in self.frame_arrays().items()})

    def frame_arrays(self) -> dict[str, np.ndarray]:
        """The per-frame arrays by field name (PRIOR_FIELDS), all (N, ...)."""
        return {k: getattr(self, k) for k in PRIOR_FIELDS}


@dataclass
class PriorFrame:
    """One person's prior at one IMU frame, in the person's own frame (trans starts anywhere)."""

    t: float
    pose: np.ndarray  # (24, 3) axis-angle
    trans: np.ndarray  # (3,)
    sensor_offsets: np.ndarray  # (6, 3) sensor minus root, world
    offset_sigma: np.ndarray  # (6,)
    disp_sigma: float  # sigma of the root displacement into this frame
    contacts: np.ndarray  # (2,) bool
    foot_offsets: np.ndarray  # (2, 3)
    floor_height: float  # root height above the floor
    imu_trans: np.ndarray  # (3,) the IMUs' root (NaN: not available)
    imu_sigma: float  # m, its second differences' sigma (NaN: the solver's imu_sigma)
    drift_fraction: float  # the source's velocity scale error
    vel_bias_sigma: float  # m/s, the source's persistent velocity error

    @classmethod
    def of(cls, prior: PersonPrior, i: int) -> "PriorFrame":
        """Frame i of a whole-sequence prior."""
        return cls(**{k: (float(v[i]) if np.ndim(v) == 1 else v[i]) for k, v in prior.frame_arrays().items()})


PRIOR_FIELDS = ("t", "pose", "trans", "sensor_offsets", "offset_sigma", "disp_sigma", "contacts", "foot_offsets",
                "floor_height", "imu_trans", "imu_sigma", "drift_fraction", "vel_bias_sigma")


def stack_frames(pid: str, frames: Sequence[PriorFrame]) -> PersonPrior:
    """PriorFrames of one person -> one PersonPrior (its trans shifted to start at 0)."""
    d = {k: np.stack([np.asarray(getattr(f, k)) for f in frames]) for k in PRIOR_FIELDS}
    d["trans"], d["contacts"] = d["trans"] - d["trans"][0], d["contacts"].astype(bool)
    return PersonPrior(pid, **d)


def still_across_gaps(prior: PersonPrior, gap_s: float) -> PersonPrior:
    """The prior with its trans standing still across each gap in its stream (a frame step over
    gap_s): whatever it integrated there (a velocity times the gap) is taken out, as the graph's
    blind steps take a gap's displacement to be zero (graph/problem.py), so that the offset
    search starts the person after the gap where they were before it. The prior itself where it
    has no gap."""
    gaps = np.flatnonzero(np.diff(prior.t) > gap_s) + 1
    if not len(gaps):
        return prior
    jump = np.zeros_like(prior.trans)
    jump[gaps] = prior.trans[gaps] - prior.trans[gaps - 1]
    return dataclasses.replace(prior, trans=prior.trans - np.cumsum(jump, axis=0))


@dataclass(frozen=True)
class PriorNoise:
    """How bad the oracle is made, to be as bad as a real inertial estimator."""

    offset_sigma: float = 0.03  # m, temporally correlated noise on sensor and foot offsets
    offset_tau_s: float = 1.0  # correlation time of that noise
    vel_white: float = 0.05  # m/s per axis, white noise on the root velocity
    scale_drift: float = 0.02  # per horizontal axis: constant velocity error as a fraction of speed
    drift_walk: float = 0.005  # per sqrt(s): random walk of that fraction
    contact_flip: float = 0.05  # fraction of frames whose contact label is flipped
    contact_speed: float = 0.1  # m/s: a foot slower than this is in contact (truth labels)


def _ar1(shape: tuple, sigma: float, tau_s: float, fps: float, rng: np.random.Generator) -> np.ndarray:
    """Stationary AR(1) noise along axis 0 with std sigma and correlation time tau_s."""
    a = np.exp(-1.0 / (tau_s * fps))
    e = rng.normal(0.0, sigma * np.sqrt(1 - a * a), size=shape)
    out = np.empty(shape)
    out[0] = rng.normal(0.0, sigma, size=shape[1:])
    for i in range(1, shape[0]):
        out[i] = a * out[i - 1] + e[i]
    return out


def oracle_prior(pid: str, t: np.ndarray, pose: np.ndarray, trans: np.ndarray, betas: np.ndarray,
                 noise: PriorNoise, rng: np.random.Generator, body) -> PersonPrior:
    """Truth -> prior: noisy offsets, drifting velocity, flipped contacts."""
    n = len(t)
    fps = 1.0 / float(np.median(np.diff(t)))
    st = body.forward_np(pose, trans, betas, mesh=False)
    root = st.joints[:, 0]
    offset_noise = _ar1((n, 6, 3), noise.offset_sigma, noise.offset_tau_s, fps, rng)
    offsets = st.sensors - root[:, None] + offset_noise
    feet = st.joints[:, list(FOOT_JOINTS)]
    foot_offsets = feet - root[:, None] + _ar1((n, 2, 3), noise.offset_sigma, noise.offset_tau_s, fps, rng)
    vel = np.gradient(root, t, axis=0)
    speed = np.linalg.norm(vel[:, :2], axis=1, keepdims=True)
    drift = noise.scale_drift * rng.normal(size=(1, 3)) + np.cumsum(
        rng.normal(0.0, noise.drift_walk / np.sqrt(fps), size=(n, 3)), axis=0)
    drift[:, 2] = 0.0  # height is held by the ground; the drift is horizontal
    vel_prior = vel + speed * drift + rng.normal(0.0, noise.vel_white, size=(n, 3))
    disp = np.zeros((n, 3))
    disp[1:] = 0.5 * (vel_prior[1:] + vel_prior[:-1]) * np.diff(t)[:, None]
    foot_speed = np.linalg.norm(np.gradient(feet, t, axis=0), axis=2)
    contacts = (foot_speed < noise.contact_speed) ^ (rng.uniform(size=(n, 2)) < noise.contact_flip)
    root_to_trans = trans - root  # constant for a given shape; keeps SMPL's trans convention
    prior_trans = np.cumsum(disp, axis=0)
    # the height above the floor errs with the pelvis sensor's height (no extra draw: the
    # oracle's other noise stays what it was before it had a floor height)
    height = floor_height(st.joints - trans[:, None]) + offset_noise[:, 5, 2]
    return PersonPrior(
        id=pid, t=t, pose=pose, trans=prior_trans,
        sensor_offsets=offsets - root_to_trans[:, None], offset_sigma=np.full((n, 6), noise.offset_sigma),
        disp_sigma=np.full(n, noise.vel_white / fps), contacts=contacts,
        foot_offsets=foot_offsets - root_to_trans[:, None], floor_height=height,
    )


def oracle_priors(session, noise: PriorNoise, seed: int, body) -> list[PersonPrior]:
    """Oracle priors of every person in the session (each must carry truth), with the root motion
    of their pelvis IMU (`imu_trans`)."""
    from gipgraph.errors import SessionError
    from gipgraph.inertial import with_imu

    rng = np.random.default_rng(seed)
    out = []
    for p in session.people:
        if p.truth is None:
            raise SessionError(f"/people/{p.id}/truth", "missing: the oracle prior needs ground truth")
        idx = np.clip(np.searchsorted(p.truth.t, p.t), 0, len(p.truth.t) - 1)
        out.append(oracle_prior(p.id, p.t, p.truth.pose[idx].astype(np.float64), p.truth.trans[idx].astype(np.float64),
                                p.truth.betas.astype(np.float64), noise, rng, body))
    return with_imu(out, session)
