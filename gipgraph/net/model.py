"""GIP's individual pose estimator: SSM-J and a GCN fused, then SSM-R, SSM-V and SSM-C.

Shapes: x (B, L, 96) features (gipgraph.net.features). Outputs, a `NetOutput` (net/output.py) of
(B, L, .): offsets (18) and their log-variance (18), rotations 6D (138), root velocity (3) and its
log-variance (3), contact logits (2).
The log-variances are trained by Gaussian negative log-likelihood; they become the graph's
per-frame prior sigmas.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from gipgraph.net.features import ACC, DIST, DIST_MASK, N_CONTACT, N_IN, N_OFF, N_ROT, N_VEL, PAIRS, REL_ORI
from gipgraph.net.lstm import LSTMNet
from gipgraph.net.output import NetOutput
from gipgraph.net.s4d import S4Net


@dataclass(frozen=True)
class NetConfig:
    backbone: str = "s4"  # s4 | lstm (the paper's ablation)
    hidden: int = 256
    hidden_contact: int = 32
    layers: int = 2
    state: int = 64  # S4D state size N
    dropout: float = 0.2
    gcn_hidden: int = 64


class SensorGCN(nn.Module):
    """Two graph-convolution layers over the 6 sensors; edge weights exp(-d) from same-person distances."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.l1, self.l2 = nn.Linear(12, hidden), nn.Linear(hidden, 6)  # per node: offset (3) + log-var (3)
        pairs = torch.tensor(PAIRS)
        self.register_buffer("pi", pairs[:, 0])
        self.register_buffer("pj", pairs[:, 1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, L, 96) -> (B, L, 36): per sensor offset (3) then log-var (3)."""
        b, l = x.shape[:2]
        rel = x[..., REL_ORI].reshape(b, l, 5, 9)
        eye = torch.eye(3, device=x.device).reshape(1, 1, 1, 9).expand(b, l, 1, 9)
        nodes = torch.cat([torch.cat([rel, eye], dim=2), x[..., ACC].reshape(b, l, 6, 3)], dim=3)  # (B, L, 6, 12)
        w = torch.exp(-x[..., DIST]) * x[..., DIST_MASK]  # (B, L, 15): edge weights, 0 where missing
        adj = torch.eye(6, device=x.device).expand(b, l, 6, 6).clone()
        adj[..., self.pi, self.pj] = w
        adj[..., self.pj, self.pi] = w
        adj = adj / adj.sum(-1, keepdim=True)  # row-normalised
        h = torch.relu(adj @ self.l1(nodes))  # (B, L, 6, hidden)
        out = adj @ self.l2(h)  # (B, L, 6, 6)
        return torch.cat([out[..., :3].reshape(b, l, 18), out[..., 3:].reshape(b, l, 18)], dim=-1)


class PoseEstimator(nn.Module):
    def __init__(self, cfg: NetConfig = NetConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        make = S4Net if cfg.backbone == "s4" else LSTMNet
        kw = dict(layers=cfg.layers, dropout=cfg.dropout) | ({"n": cfg.state} if cfg.backbone == "s4" else {})
        self.ssm_j = make(N_IN, 2 * N_OFF, h=cfg.hidden, **kw)
        self.gcn = SensorGCN(cfg.gcn_hidden)
        self.fuse = nn.Parameter(torch.zeros(2 * N_OFF))  # sigmoid weight of SSM-J against the GCN
        d = N_IN + N_OFF
        self.ssm_r = make(d, N_ROT, h=cfg.hidden, **kw)
        self.ssm_v = make(d, 2 * N_VEL, h=cfg.hidden, **kw)
        self.ssm_c = make(d, N_CONTACT, h=cfg.hidden_contact, **kw)

    def forward(self, x: torch.Tensor) -> NetOutput:
        j, g = self.ssm_j(x), self.gcn(x)  # (B, L, 36) each
        off, off_logvar, z = self._fused(x, j, g)
        return self._outputs(j, g, off, off_logvar, self.ssm_r(z), self.ssm_v(z), self.ssm_c(z))

    def _fused(self, x, j, g):
        """SSM-J and the GCN weighed together: offsets, their log-variance, the next modules' input."""
        a = torch.sigmoid(self.fuse)
        fused = a * j + (1 - a) * g
        off, off_logvar = fused[..., :N_OFF], fused[..., N_OFF:].clamp(-12, 4)
        return off, off_logvar, torch.cat([x, off], dim=-1)

    @staticmethod
    def _outputs(j, g, off, off_logvar, rot, v, contact) -> NetOutput:
        return NetOutput(off=off, off_logvar=off_logvar, rot=rot, vel=v[..., :N_VEL], vel_logvar=v[..., N_VEL:].clamp(-12, 4),
                         contact=contact, off_j=j[..., :N_OFF], off_g=g[..., :N_OFF])

    def clear_cache(self) -> None:
        """Forget the S4 kernels kept in eval mode (a timing that should include computing them)."""
        for module in self.modules():
            if module is not self and hasattr(module, "clear_cache"):
                module.clear_cache()

    def initial_state(self, batch: int) -> dict[str, list[torch.Tensor]]:
        """Zero states of the four S4 networks for `batch` sequences (the S4 backbone streams; an
        LSTM checkpoint runs offline only)."""
        if self.cfg.backbone != "s4":
            raise ValueError(f"streaming needs the S4 backbone, this checkpoint's is {self.cfg.backbone!r}")
        return {name: getattr(self, name).initial_state(batch) for name in SSM_MODULES}

    def step_block(self, x: torch.Tensor, states: dict) -> tuple[NetOutput, dict]:
        """L frames: x (B, L, 96) -> the outputs (B, L, .) that `forward` gives at those frames
        of a sequence whose earlier frames made `states`, and the states after them."""
        new = {}
        j, new["ssm_j"] = self.ssm_j.step_block(x, states["ssm_j"])
        g = self.gcn(x)
        off, off_logvar, z = self._fused(x, j, g)
        rot, new["ssm_r"] = self.ssm_r.step_block(z, states["ssm_r"])
        v, new["ssm_v"] = self.ssm_v.step_block(z, states["ssm_v"])
        contact, new["ssm_c"] = self.ssm_c.step_block(z, states["ssm_c"])
        return self._outputs(j, g, off, off_logvar, rot, v, contact), new


SSM_MODULES = ("ssm_j", "ssm_r", "ssm_v", "ssm_c")


def gaussian_nll(mu: torch.Tensor, logvar: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return 0.5 * (logvar + (target - mu) ** 2 * torch.exp(-logvar)).mean()


# Frames over which the predicted velocity is also scored as a displacement in the world frame
# (TransPose's accumulated-velocity loss, here rotated by the pelvis frame per frame): drift over
# a second is what the graph's displacement priors carry, and per-frame NLL lets hard frames go.
DISPLACEMENT_WINDOWS = (10, 30)


def displacement_loss(vel: torch.Tensor, target: torch.Tensor, root_rot: torch.Tensor, fps: float = 60.0) -> torch.Tensor:
    """MSE of world displacements over DISPLACEMENT_WINDOWS frames: vel, target (B, L, 3) in the
    pelvis frame, root_rot (B, L, 9) the pelvis frame (row-major 3x3, pelvis to world)."""
    r = root_rot.reshape(root_rot.shape[:2] + (3, 3))  # (B, L, 3, 3)
    err = torch.einsum("blij,blj->bli", r, vel - target) / fps  # (B, L, 3) world displacement error per frame
    cum = torch.cumsum(err, dim=1)  # (B, L, 3)
    total = vel.new_zeros(())
    for n in DISPLACEMENT_WINDOWS:
        if cum.shape[1] > n:
            total = total + ((cum[:, n:] - cum[:, :-n]) ** 2).sum(-1).mean()
    return total


def loss_terms(out: NetOutput, tgt: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The training losses; their sum is optimised. Targets (features.targets) without
    `root_rot` (older data) skip the displacement term."""
    mse = nn.functional.mse_loss
    terms = {
        "off_nll": gaussian_nll(out.off, out.off_logvar, tgt["off"]),
        "off_mse": mse(out.off_j, tgt["off"]) + mse(out.off_g, tgt["off"]),
        "rot": mse(out.rot, tgt["rot"]) * 10.0,
        "vel_nll": gaussian_nll(out.vel, out.vel_logvar, tgt["vel"]),
        "contact": nn.functional.binary_cross_entropy_with_logits(out.contact, tgt["contact"]),
    }
    if "root_rot" in tgt:
        terms["vel_mse"] = mse(out.vel, tgt["vel"])
        terms["disp"] = displacement_loss(out.vel, tgt["vel"], tgt["root_rot"]) * 10.0
    return terms


def six_d_to_matrix(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt on the two columns."""
    a, b = x[..., :3], x[..., 3:]
    c1 = nn.functional.normalize(a, dim=-1)
    c2 = nn.functional.normalize(b - (c1 * b).sum(-1, keepdim=True) * c1, dim=-1)
    return torch.stack([c1, c2, torch.cross(c1, c2, dim=-1)], dim=-1)
