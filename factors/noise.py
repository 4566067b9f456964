"""Noise models, robust ones included, by name.

An M-estimator wraps an isotropic Gaussian of sigma `s`; its parameter `k` is in units of the
whitened residual (r / s), so k = 1.345 means "Huber starts 1.345 sigma out".
"""

from __future__ import annotations

import gtsam

HUBER_K = 1.345  # Huber's threshold in sigmas: 95 % efficiency on Gaussian residuals

M_ESTIMATORS = {
    "huber": gtsam.noiseModel.mEstimator.Huber.Create,
    "cauchy": gtsam.noiseModel.mEstimator.Cauchy.Create,
    "geman_mcclure": gtsam.noiseModel.mEstimator.GemanMcClure.Create,
    "tukey": gtsam.noiseModel.mEstimator.Tukey.Create,
}


def isotropic(dim: int, sigma: float) -> gtsam.noiseModel.Base:
    return gtsam.noiseModel.Isotropic.Sigma(dim, float(sigma))


def robust(dim: int, sigma: float, kernel: str, k: float) -> gtsam.noiseModel.Base:
    """Isotropic Gaussian of `sigma` under M-estimator `kernel` (huber, cauchy, geman_mcclure, tukey, none)."""
    base = isotropic(dim, sigma)
    if kernel == "none":
        return base
    try:
        make = M_ESTIMATORS[kernel]
    except KeyError:
        raise ValueError(f"unknown robust kernel {kernel!r} (known: none, {', '.join(M_ESTIMATORS)})") from None
    return gtsam.noiseModel.Robust.Create(make(float(k)), base)
