"""Test-time mirroring: the network run on a person and on their left/right mirror image.

The training data are mirror-augmented (net/data.augmented), so on motion like the training
data the network answers a mirrored input with the mirror of its answer; where it is out of
its depth the two answers disagree. `predict_mirrored` averages the two answers (a two-member
ensemble) and adds their disagreement to the predicted variances, so the sigmas rise where the
network is guessing.

The mirror is the reflection M = diag(-1, 1, 1) of both the world and the body's x axis (the
body's left): rotations R -> M R M, vectors v -> M v, left and right sensors and joints swapped.
In the pelvis-frame features (net/features.py) that is, per block:
- relative orientations (5 x 3x3): element (i, j) times m_i m_j, sensors swapped;
- gravity and accelerations: x negated, sensors swapped; distances: pair columns swapped.
Outputs: offsets and velocity x negated (sensors swapped); local rotations in 6D (first two
columns c0, c1 of R): M R M has columns (-M c0, M c1), joints swapped; contacts swapped.
"""

from __future__ import annotations

import numpy as np

from gipgraph.net.features import ACC, DIST, DIST_MASK, GRAVITY, PAIRS, REL_ORI
from gipgraph.net.output import NetOutput

SENSOR_SWAP = np.array([1, 0, 3, 2, 4, 5])  # lwrist <-> rwrist, lknee <-> rknee
_M = np.array([-1.0, 1.0, 1.0])
_PAIR_SWAP = np.array([PAIRS.index(tuple(sorted((SENSOR_SWAP[i], SENSOR_SWAP[j])))) for i, j in PAIRS])
# SMPL joints 1..23 and their mirror images, as indices into the 23 non-root joints
_JOINT_SWAP = np.array([2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22]) - 1


def mirror_inputs(x: np.ndarray) -> np.ndarray:
    """Features (..., 96) of the mirror image of the person."""
    lead = x.shape[:-1]
    out = np.empty_like(x)
    rel = x[..., REL_ORI].reshape(lead + (5, 3, 3))[..., SENSOR_SWAP[:5], :, :] * _M[:, None] * _M[None, :]
    out[..., REL_ORI] = rel.reshape(lead + (45,))
    out[..., GRAVITY] = x[..., GRAVITY] * _M
    out[..., ACC] = (x[..., ACC].reshape(lead + (6, 3))[..., SENSOR_SWAP, :] * _M).reshape(lead + (18,))
    out[..., DIST], out[..., DIST_MASK] = x[..., DIST][..., _PAIR_SWAP], x[..., DIST_MASK][..., _PAIR_SWAP]
    return out


def _sensors(v: np.ndarray, sign: np.ndarray) -> np.ndarray:
    lead = v.shape[:-1]
    return (v.reshape(lead + (6, 3))[..., SENSOR_SWAP, :] * sign).reshape(lead + (18,))


def _rotations(v: np.ndarray) -> np.ndarray:
    r = v.reshape(v.shape[:-1] + (23, 6))[..., _JOINT_SWAP, :]
    return (r * np.concatenate([-_M, _M])).reshape(v.shape)


def mirror_outputs(out: NetOutput) -> NetOutput:
    """Network outputs of a mirrored input -> outputs for the original person (an involution).
    The velocity's log-variance, a variance per axis, is unchanged by a sign."""
    offsets = lambda v: None if v is None else _sensors(v, _M)  # noqa: E731
    return NetOutput(off=offsets(out.off), off_logvar=_sensors(out.off_logvar, np.ones(3)), rot=_rotations(out.rot),
                     vel=out.vel * _M, vel_logvar=out.vel_logvar, contact=out.contact[..., ::-1],
                     off_j=offsets(out.off_j), off_g=offsets(out.off_g))


def predict_mirrored(model, x: np.ndarray, window: int | None = None) -> NetOutput:
    """`infer.predict` on x and on its mirror image in one batch: the mean of the two answers,
    log-variances of (mean variance + (half the difference)^2) for offsets and velocity."""
    from gipgraph.net.infer import predict

    both = predict(model, np.concatenate([x, mirror_inputs(x)], axis=0), window)
    return mirror_average(both, len(x))


def mirror_average(both: NetOutput, p: int) -> NetOutput:
    """Outputs of p inputs followed by their p mirror images (first axis) -> the average."""
    a, b = both.map(lambda v: v[:p]), mirror_outputs(both.map(lambda v: v[p:]))
    out = NetOutput.combine(lambda x, y: 0.5 * (x + y), a, b)
    spread = lambda mu_a, mu_b, lv_a, lv_b: np.log(0.5 * (np.exp(lv_a) + np.exp(lv_b)) + 0.25 * (mu_a - mu_b) ** 2)  # noqa: E731
    out.off_logvar = spread(a.off, b.off, a.off_logvar, b.off_logvar)
    out.vel_logvar = spread(a.vel, b.vel, a.vel_logvar, b.vel_logvar)
    return out
