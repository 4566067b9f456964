"""The motion of one person: SMPL pose and root translation on a uniform clock."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Motion:
    """pose (T, 24, 3) axis-angle (root in the z-up world), trans (T, 3) metres, betas (10,)."""

    pose: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    fps: float
    name: str = "motion"

    def __post_init__(self) -> None:
        t = len(self.pose)
        if self.pose.shape != (t, 24, 3) or self.trans.shape != (t, 3) or self.betas.shape != (10,):
            raise ValueError(f"{self.name}: pose {self.pose.shape}, trans {self.trans.shape}, "
                             f"betas {self.betas.shape} do not fit (T,24,3), (T,3), (10,)")

    @property
    def n_frames(self) -> int:
        return len(self.pose)

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps
