"""SMPL forward kinematics through smplx: joints, vertices, global rotations and sensor points.

`load_body_model(path)` is the one entry point. With a path (argument, `--smpl`, or the
GIPGRAPH_SMPL environment variable) it loads the user's real SMPL file through smplx's own
loader; without one it builds the generated stand-in (see `standin.py`) and passes it to smplx
as a `data_struct`. torch and smplx are imported here only, so the CLI starts fast.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from gipgraph.constants import SENSOR_ORIENTATION_JOINTS, SMPL_PARENTS, SMPL_SENSOR_VERTICES

SMPL_ENV = "GIPGRAPH_SMPL"


@dataclass
class BodyState:
    """Forward kinematics of N frames (numpy float64 or torch tensors, world frame)."""

    joints: "np.ndarray"  # (N, 24, 3)
    vertices: "np.ndarray"  # (N, V, 3)
    global_rots: "np.ndarray"  # (N, 24, 3, 3)
    sensors: "np.ndarray"  # (N, 6, 3) sensor points (vertices)
    sensor_rots: "np.ndarray"  # (N, 6, 3, 3) sensor orientations (their joints' global rotations)


class BodyModel:
    """An smplx SMPL model plus the vertex ids that carry the six sensors."""

    def __init__(self, smpl, sensor_vertices: np.ndarray, name: str) -> None:
        self.smpl = smpl
        self.sensor_vertices = np.asarray(sensor_vertices, dtype=np.int64)
        self.name = name
        self.faces = np.asarray(smpl.faces, dtype=np.int64)
        self._points, self._points_sensors = _point_model(smpl, self.sensor_vertices)

    @property
    def is_standin(self) -> bool:
        return self.name == "standin"

    def forward(self, pose, trans, betas=None, mesh: bool = True) -> BodyState:
        """Torch FK. pose (N, 24, 3) axis-angle, trans (N, 3), betas (10,) or (N, 10).

        With mesh=False only the joints and sensor points are computed (vertices is None), on a
        copy of the model cut down to the vertices those need: exact, and ~10x faster.
        """
        import torch
        from smplx.lbs import batch_rodrigues

        n = pose.shape[0]
        if betas is None:
            betas = torch.zeros(1, 10, dtype=pose.dtype)
        betas = betas.reshape(-1, 10).to(pose.dtype)
        model, sensor_ids = (self.smpl, self.sensor_vertices) if mesh else (self._points, self._points_sensors)
        out = model(betas=betas, global_orient=pose[:, 0], body_pose=pose[:, 1:].reshape(n, 69),
                    transl=trans, return_verts=True)
        local = batch_rodrigues(pose.reshape(-1, 3)).reshape(n, 24, 3, 3)
        glob = [local[:, 0]]
        for j in range(1, 24):
            glob.append(glob[SMPL_PARENTS[j]] @ local[:, j])
        glob = torch.stack(glob, dim=1)
        verts = out.vertices
        return BodyState(joints=out.joints[:, :24], vertices=verts if mesh else None, global_rots=glob,
                         sensors=verts[:, sensor_ids],
                         sensor_rots=glob[:, list(SENSOR_ORIENTATION_JOINTS)])

    def forward_np(self, pose: np.ndarray, trans: np.ndarray | None = None,
                   betas: np.ndarray | None = None, mesh: bool = True, chunk: int = 4096) -> BodyState:
        """Numpy FK in float64, in chunks of frames to bound memory."""
        import torch

        pose = np.asarray(pose, dtype=np.float64).reshape(-1, 24, 3)
        trans = np.zeros((len(pose), 3)) if trans is None else np.asarray(trans, dtype=np.float64)
        b = None if betas is None else torch.as_tensor(np.asarray(betas, dtype=np.float64))
        parts = []
        with torch.no_grad():
            for s in range(0, len(pose), chunk):
                parts.append(self.forward(torch.as_tensor(pose[s:s + chunk]),
                                          torch.as_tensor(trans[s:s + chunk]), b, mesh=mesh))

        def cat(name: str) -> np.ndarray | None:
            if getattr(parts[0], name) is None:
                return None
            return np.concatenate([getattr(p, name).numpy() for p in parts])

        return BodyState(*(cat(k) for k in ("joints", "vertices", "global_rots", "sensors", "sensor_rots")))

    def joints_np(self, pose: np.ndarray, trans: np.ndarray | None = None) -> np.ndarray:
        """(N, 24, 3) joints of the mean shape by forward kinematics of the rest joints alone:
        p_0 = J_0 + trans, p_j = p_parent + G_parent (J_j - J_parent), G_j = G_parent R_j.
        The same joints as `forward_np` (SMPL's joints depend on shape only, then move rigidly;
        tests/body check it), without skinning any vertex: what priors need for their feet."""
        from gipgraph.rotations import aa_to_matrix

        pose = np.asarray(pose, dtype=np.float64).reshape(-1, 24, 3)
        rest = self.rest_joints()
        local = aa_to_matrix(pose)  # (N, 24, 3, 3)
        glob = [local[:, 0]]
        out = np.empty((len(pose), 24, 3))
        out[:, 0] = rest[0] + (0.0 if trans is None else np.asarray(trans, dtype=np.float64))
        for j in range(1, 24):
            parent = SMPL_PARENTS[j]
            out[:, j] = out[:, parent] + glob[parent] @ (rest[j] - rest[parent])
            glob.append(glob[parent] @ local[:, j])
        return out

    def rest_joints(self, betas: np.ndarray | None = None) -> np.ndarray:
        """(24, 3) joints of the zero pose at zero translation (SMPL's y-up canonical frame)."""
        if betas is None:  # asked for on every prior: computed once
            if not hasattr(self, "_rest_mean"):
                self._rest_mean = self.forward_np(np.zeros((1, 24, 3)), mesh=False).joints[0]
            return self._rest_mean.copy()
        return self.forward_np(np.zeros((1, 24, 3)), betas=betas, mesh=False).joints[0]


def _point_model(smpl, sensor_vertices: np.ndarray):
    """A copy of `smpl` keeping only the vertices that the joint regressor and the sensors use.

    Joints regress from the shaped rest vertices only, so cutting the other vertices changes no
    joint or sensor position. Returns the model and the sensors' indices in it.
    """
    import copy

    import torch

    used = torch.nonzero(smpl.J_regressor.abs().sum(0) > 0).flatten()
    keep = torch.unique(torch.cat([used, torch.as_tensor(sensor_vertices)]))
    sub = copy.deepcopy(smpl)
    n_basis = sub.posedirs.shape[0]
    sub.v_template = sub.v_template[keep]
    sub.shapedirs = sub.shapedirs[keep]
    sub.posedirs = sub.posedirs.reshape(n_basis, -1, 3)[:, keep].reshape(n_basis, -1)
    sub.J_regressor = sub.J_regressor[:, keep]
    sub.lbs_weights = sub.lbs_weights[keep]
    sub.vertex_joint_selector.extra_joints_idxs = torch.zeros(0, dtype=torch.long)
    position = {int(v): i for i, v in enumerate(keep)}
    return sub, np.array([position[int(v)] for v in sensor_vertices])


def _smplx_model(data_struct=None, path: str = "", vertex_ids=None):
    import torch
    import smplx

    return smplx.SMPL(model_path=path, data_struct=data_struct, vertex_ids=vertex_ids,
                      create_transl=False, dtype=torch.float64, num_betas=10)


@lru_cache(maxsize=4)
def _load_cached(path: str | None) -> BodyModel:
    if path is None:
        from smplx.utils import Struct

        from gipgraph.body.standin import build_standin

        m = build_standin()
        # smplx warns about models with fewer than 300 shape directions; pad with zeros.
        shapedirs = np.concatenate([m.shapedirs, np.zeros(m.shapedirs.shape[:2] + (290,))], axis=2)
        struct = Struct(v_template=m.v_template, shapedirs=shapedirs, posedirs=m.posedirs,
                        J_regressor=m.J_regressor, weights=m.weights,
                        kintree_table=m.kintree_table, f=m.f)
        return BodyModel(_smplx_model(struct, vertex_ids=m.smplx_vertex_ids()), m.sensor_vertices, "standin")
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{path}: SMPL model file not found")
    if p.suffix == ".npz":
        from smplx.utils import Struct

        smpl = _smplx_model(Struct(**dict(np.load(p, allow_pickle=True))))
    else:
        smpl = _smplx_model(path=str(p))  # SMPL's .pkl (the original files need chumpy installed)
    n_verts = smpl.v_template.shape[0]
    if n_verts <= max(SMPL_SENSOR_VERTICES):
        raise ValueError(f"{path}: {n_verts} vertices; an SMPL model has 6890 (sensor vertex ids up to {max(SMPL_SENSOR_VERTICES)})")
    return BodyModel(smpl, np.array(SMPL_SENSOR_VERTICES), str(p))


def load_body_model(path: str | os.PathLike | None = None) -> BodyModel:
    """The user's SMPL file (path, else $GIPGRAPH_SMPL), or the stand-in when neither is set."""
    chosen = path if path is not None else os.environ.get(SMPL_ENV) or None
    return _load_cached(None if chosen is None else str(chosen))
