"""Range factors on sensor points: within-person, between-person and to fixed anchors.

Residual (1-D, metres): e = ||s_a - s_b|| - d, with s_a, s_b Point3 sensor positions (world)
and d the measured range. Jacobians: de/ds_a = u^T, de/ds_b = -u^T, u = (s_a - s_b)/||s_a - s_b||
(undefined at s_a = s_b, where GTSAM returns NaN: the problem builder never starts two points
at one place). Noise: a robust 1-D model (factors.noise.robust), one sigma and kernel per pair type.

To an anchor at a known position c: e = ||s_a - c|| - d, de/ds_a = u^T; built as the same
RangeFactor3 with the anchor as a Point3 variable pinned by a tight prior (see `anchor`).
"""

from __future__ import annotations

import gtsam
import numpy as np


def sensor_range(key_a: int, key_b: int, d: float, noise: gtsam.noiseModel.Base) -> gtsam.NonlinearFactor:
    """Range between two Point3 sensor variables."""
    return gtsam.RangeFactor3(key_a, key_b, float(d), noise)


def anchor_prior(key: int, position: np.ndarray, sigma: float = 1e-4) -> gtsam.NonlinearFactor:
    """Pins an anchor's Point3 variable at its surveyed position."""
    return gtsam.PriorFactorPoint3(key, np.asarray(position, dtype=float), gtsam.noiseModel.Isotropic.Sigma(3, sigma))


def range_residual(sa: np.ndarray, sb: np.ndarray, d: float) -> float:
    """The residual in numpy, for tests and diagnostics."""
    return float(np.linalg.norm(np.asarray(sa) - np.asarray(sb)) - d)
