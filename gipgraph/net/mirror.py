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


def mirror_outputs(out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Network outputs of a mirrored input -> outputs for the original person (an involution)."""
    ones = np.ones(3)
    res = {}
    for key, v in out.items():
        if key in ("off", "off_j", "off_g"):
            res[key] = _sensors(v, _M)
        elif key == "off_logvar":
            res[key] = _sensors(v, ones)
        elif key == "vel":
            res[key] = v * _M
        elif key == "rot":
            r = v.reshape(v.shape[:-1] + (23, 6))[..., _JOINT_SWAP, :]
            res[key] = (r * np.concatenate([-_M, _M])).reshape(v.shape)
        elif key == "contact":
            res[key] = v[..., ::-1]
        else:  # vel_logvar: a variance per axis, unchanged by a sign
            res[key] = v
    return res


def predict_mirrored(model, x: np.ndarray, window: int | None = None) -> dict[str, np.ndarray]:
    """`infer.predict` on x and on its mirror image in one batch: the mean of the two answers,
    log-variances of (mean variance + (half the difference)^2) for offsets and velocity."""
    from gipgraph.net.infer import predict

    both = predict(model, np.concatenate([x, mirror_inputs(x)], axis=0), window)
    return mirror_average(both, len(x))


def mirror_average(both: dict[str, np.ndarray], p: int) -> dict[str, np.ndarray]:
    """Outputs of p inputs followed by their p mirror images (first axis) -> the average."""
    a = {k: v[:p] for k, v in both.items()}
    b = mirror_outputs({k: v[p:] for k, v in both.items()})
    out = {k: 0.5 * (a[k] + b[k]) for k in a}
    for key in ("off", "vel"):
        var = 0.5 * (np.exp(a[f"{key}_logvar"]) + np.exp(b[f"{key}_logvar"])) + 0.25 * (a[key] - b[key]) ** 2
        out[f"{key}_logvar"] = np.log(var)
    return out
