"""Names and indices fixed by the file contracts (shared/FORMATS.md)."""

from __future__ import annotations

import numpy as np

SENSOR_NAMES: tuple[str, ...] = ("lwrist", "rwrist", "lknee", "rknee", "head", "pelvis")
N_SENSORS = len(SENSOR_NAMES)
N_JOINTS = 24

# Vertex ids of the virtual sensors on the real SMPL mesh (6890 vertices); GIP uses 457 for the head.
SMPL_SENSOR_VERTICES: tuple[int, ...] = (1961, 5424, 1176, 4662, 411, 3021)
# Joint whose global rotation is the sensor's orientation (wrist sensors take the elbow's).
SENSOR_ORIENTATION_JOINTS: tuple[int, ...] = (18, 19, 4, 5, 15, 0)

SMPL_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
)
SMPL_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2", "l_ankle", "r_ankle",
    "spine3", "l_foot", "r_foot", "neck", "l_collar", "r_collar", "head", "l_shoulder",
    "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist", "l_hand", "r_hand",
)
FOOT_JOINTS: tuple[int, int] = (10, 11)  # l_foot, r_foot: the contact points

# Evaluation masks of PIP/UIP/GIP.
SIP_JOINTS: tuple[int, ...] = (1, 2, 16, 17)
IGNORED_JOINTS: tuple[int, ...] = (0, 7, 8, 10, 11, 20, 21, 22, 23)

# Owner of a UWB column (/uwb/sensors) that is not a tracked person's sensor.
ANCHOR = -1  # a fixed anchor
UNTRACKED = -2  # a person outside the tracked ids

# Seeds. Training scenes use seed * 100_003 + s (s < train_scenes; the shipped network: 0..59)
# and validation (seed + 10_000) * 100_003 + s; evaluation (studies, the demo, README tables)
# uses EVALUATION_SEEDS, disjoint from both for any training seed below 199_000.
EVALUATION_SEEDS: tuple[int, ...] = tuple(range(20_001, 20_011))
DEMO_SEED = 20_007

GRAVITY = np.array([0.0, 0.0, -9.81])
WORKING_FPS = 60.0
# A clock within this fraction of a rate runs at it (`geometry.runs_at`): the network takes a
# stream at WORKING_FPS as it is (offline, others are resampled; live, others are refused).
RATE_TOLERANCE = 0.02
# A quaternion whose norm is off 1 by more than this is refused (`geometry.off_unit`: the
# session reader, `LivePriors.push`).
UNIT_QUATERNION_TOL = 1e-3


def sensor_index(name: str) -> int:
    """Column of a sensor name; raises ValueError naming the unknown sensor."""
    try:
        return SENSOR_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown sensor name {name!r} (expected one of {', '.join(SENSOR_NAMES)})") from None
