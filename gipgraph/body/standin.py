"""A generated stand-in for the SMPL model, in SMPL's own format.

The real SMPL files are licence-gated; this module builds a model with the same 24-joint tree,
approximate neutral mean-shape joint positions (SMPL's canonical frame: y up, facing +z, metres),
a small capsule mesh skinned to the joints, ten shape directions that change height, girth and
limb lengths, and no pose correctives (posedirs are zero). It is loaded through smplx exactly like
a real file, so every code path is the user's path; only the numbers differ. Joint, vertex and
sensor positions from it are plausible, not SMPL's: results on it are not comparable to numbers
computed with the real model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gipgraph.constants import SMPL_PARENTS

# Approximate SMPL neutral mean-shape joints in the rest (T) pose, y up, facing +z.
REST_JOINTS = np.array([
    [-0.002, -0.223, 0.028], [0.070, -0.313, 0.019], [-0.068, -0.315, 0.021],
    [-0.003, -0.109, -0.002], [0.104, -0.696, 0.027], [-0.106, -0.699, 0.024],
    [0.006, 0.031, 0.029], [0.088, -1.088, -0.015], [-0.092, -1.093, -0.012],
    [0.001, 0.089, 0.032], [0.120, -1.148, 0.104], [-0.127, -1.148, 0.106],
    [-0.013, 0.291, -0.017], [0.045, 0.195, -0.006], [-0.046, 0.194, -0.013],
    [0.011, 0.355, 0.039], [0.173, 0.225, -0.019], [-0.176, 0.225, -0.024],
    [0.432, 0.216, -0.038], [-0.435, 0.217, -0.040], [0.692, 0.228, -0.045],
    [-0.695, 0.228, -0.049], [0.781, 0.219, -0.051], [-0.785, 0.220, -0.056],
])

# Capsule radius of the bone that starts at each joint (metres).
BONE_RADIUS = np.array([
    0.12, 0.08, 0.08, 0.12, 0.055, 0.055, 0.13, 0.04, 0.04, 0.12, 0.03, 0.03,
    0.05, 0.05, 0.05, 0.09, 0.045, 0.045, 0.035, 0.035, 0.03, 0.03, 0.02, 0.02,
])

# Where the stand-in's sensor vertices sit: (bone start joint, bone end joint, fraction along the
# bone, outward direction in the rest pose, skinning joint). These follow where SMPL vertices
# 1961, 5424, 1176, 4662, 411, 3021 lie: back of each wrist, front of each knee, forehead,
# lower back.
SENSOR_SITES = (
    (18, 20, 0.9, (0.0, 1.0, 0.0), 18),
    (19, 21, 0.9, (0.0, 1.0, 0.0), 19),
    (4, 7, 0.08, (0.0, 0.0, 1.0), 4),
    (5, 8, 0.08, (0.0, 0.0, 1.0), 5),
    (15, 15, 0.0, (0.0, 0.6, 0.8), 15),
    (0, 0, 0.0, (0.0, 0.0, -1.0), 0),
)
# Leaf bones get a virtual end point, so that the hands, feet and head have a surface.
LEAF_ENDS = {10: (0.0, -0.03, 0.10), 11: (0.0, -0.03, 0.10), 15: (0.0, 0.20, 0.02),
             22: (0.08, 0.0, 0.0), 23: (-0.08, 0.0, 0.0)}
N_RINGS, N_AROUND = 5, 8


@dataclass
class StandinModel:
    """Arrays of an SMPL model file (names as in SMPL's pickle) plus its own sensor vertex ids."""

    v_template: np.ndarray  # (V, 3)
    shapedirs: np.ndarray  # (V, 3, 10)
    posedirs: np.ndarray  # (V, 3, 207)
    J_regressor: np.ndarray  # (24, V)
    weights: np.ndarray  # (V, 24)
    kintree_table: np.ndarray  # (2, 24)
    f: np.ndarray  # (F, 3)
    sensor_vertices: np.ndarray  # (6,)

    def smplx_vertex_ids(self) -> dict[str, int]:
        """Landmark ids that smplx's VertexJointSelector asks for, valid on this small mesh."""
        head, lhand, rhand = self.sensor_vertices[4], self._nearest(22), self._nearest(23)
        lfoot, rfoot = self._nearest(10), self._nearest(11)
        ids = {k: int(head) for k in ("nose", "reye", "leye", "rear", "lear")}
        for tip in ("thumb", "index", "middle", "ring", "pinky"):
            ids["l" + tip], ids["r" + tip] = int(lhand), int(rhand)
        for k in ("BigToe", "SmallToe", "Heel"):
            ids["L" + k], ids["R" + k] = int(lfoot), int(rfoot)
        return ids

    def _nearest(self, joint: int) -> int:
        return int(np.argmin(np.linalg.norm(self.v_template - REST_JOINTS[joint], axis=1)))


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to axis (and to each other)."""
    a = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


class _MeshBuilder:
    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.weights: list[np.ndarray] = []
        self.radial: list[np.ndarray] = []  # outward unit direction, for the girth shape direction
        self.faces: list[tuple[int, int, int]] = []

    def add(self, p: np.ndarray, w: dict[int, float], radial: np.ndarray) -> int:
        row = np.zeros(24)
        for j, v in w.items():
            row[j] += v
        self.verts.append(p)
        self.weights.append(row / row.sum())
        self.radial.append(radial)
        return len(self.verts) - 1

    def capsule(self, j: int, a: np.ndarray, b: np.ndarray, radius: float, end_joint: int | None) -> None:
        e1, e2 = _frame(b - a)
        parent = SMPL_PARENTS[j]
        rings = []
        for u in np.linspace(0.1, 0.9, N_RINGS):
            w = {j: 1.0}
            if u < 0.3 and parent >= 0:
                w[parent] = 0.5 * (0.3 - u) / 0.2
            if u > 0.7 and end_joint is not None:
                w[end_joint] = 0.5 * (u - 0.7) / 0.2
            ring = []
            for phi in np.linspace(0.0, 2 * np.pi, N_AROUND, endpoint=False):
                d = np.cos(phi) * e1 + np.sin(phi) * e2
                ring.append(self.add(a + u * (b - a) + radius * d, w, d))
            rings.append(ring)
        for r0, r1 in zip(rings[:-1], rings[1:]):
            for k in range(N_AROUND):
                k1 = (k + 1) % N_AROUND
                self.faces += [(r0[k], r0[k1], r1[k]), (r0[k1], r1[k1], r1[k])]

    def joint_ring(self, j: int, radius: float) -> list[int]:
        """Six vertices symmetric about the joint: their mean is the joint, for any girth."""
        ids = []
        for d in np.vstack([np.eye(3), -np.eye(3)]):
            ids.append(self.add(REST_JOINTS[j] + radius * d, {j: 1.0}, d))
        a, b, c, na, nb, nc = ids
        self.faces += [(a, b, c), (b, na, c), (na, nb, c), (nb, a, c),
                       (b, a, nc), (na, b, nc), (nb, na, nc), (a, nb, nc)]
        return ids


def _shape_directions(v: np.ndarray, radial: np.ndarray) -> np.ndarray:
    """(V, 3, 10): height, girth, leg, arm, torso, shoulder, hip, head, neck, foot."""
    sd = np.zeros(v.shape + (10,))
    pelvis_y, hip_y, shoulder_x = REST_JOINTS[0, 1], REST_JOINTS[1, 1], REST_JOINTS[16, 0]
    sd[:, :, 0] = 0.06 * (v - REST_JOINTS[0])
    sd[:, :, 1] = 0.015 * radial
    sd[:, 1, 2] = 0.08 * np.minimum(v[:, 1] - hip_y, 0.0)
    arm = np.abs(v[:, 0]) > shoulder_x
    sd[arm, 0, 3] = 0.08 * (v[arm, 0] - np.sign(v[arm, 0]) * shoulder_x)
    sd[:, 1, 4] = 0.06 * np.maximum(v[:, 1] - pelvis_y, 0.0)
    upper = v[:, 1] > REST_JOINTS[9, 1]
    sd[upper, 0, 5] = 0.03 * np.sign(v[upper, 0]) * np.minimum(np.abs(v[upper, 0]), shoulder_x)
    sd[:, 0, 6] = 0.03 * np.where(v[:, 1] < pelvis_y, np.sign(v[:, 0]), 0.0)
    head = v[:, 1] > REST_JOINTS[12, 1]
    sd[head, :, 7] = 0.05 * (v[head] - REST_JOINTS[15])
    sd[head, 1, 8] = 0.02
    foot = v[:, 1] < REST_JOINTS[7, 1]
    sd[foot, 2, 9] = 0.04 * (v[foot, 2] - REST_JOINTS[7, 2])
    return sd


def build_standin() -> StandinModel:
    """Build the stand-in model; deterministic, no randomness, about 1k vertices."""
    mb = _MeshBuilder()
    children = {j: [c for c, p in enumerate(SMPL_PARENTS) if p == j] for j in range(24)}
    for j in range(24):
        for c in children[j]:
            mb.capsule(j, REST_JOINTS[j], REST_JOINTS[c], BONE_RADIUS[j], c)
        if j in LEAF_ENDS:
            mb.capsule(j, REST_JOINTS[j], REST_JOINTS[j] + np.array(LEAF_ENDS[j]), BONE_RADIUS[j], None)
    regressor = np.zeros((24, 0))
    rings = [mb.joint_ring(j, 0.5 * BONE_RADIUS[j]) for j in range(24)]
    sensors = []
    for a, b, u, direction, joint in SENSOR_SITES:
        d = np.asarray(direction) / np.linalg.norm(direction)
        radius = BONE_RADIUS[a] if a != 15 else 0.1
        p = REST_JOINTS[a] + u * (REST_JOINTS[b] - REST_JOINTS[a]) + radius * d
        sensors.append(mb.add(p, {joint: 1.0}, d))
    v = np.array(mb.verts)
    regressor = np.zeros((24, len(v)))
    for j, ids in enumerate(rings):
        regressor[j, ids] = 1.0 / len(ids)
    kintree = np.array([[4294967295 if p < 0 else p for p in SMPL_PARENTS], list(range(24))], dtype=np.int64)
    return StandinModel(
        v_template=v, shapedirs=_shape_directions(v, np.array(mb.radial)),
        posedirs=np.zeros((len(v), 3, 207)), J_regressor=regressor, weights=np.array(mb.weights),
        kintree_table=kintree, f=np.array(mb.faces, dtype=np.int64), sensor_vertices=np.array(sensors),
    )
