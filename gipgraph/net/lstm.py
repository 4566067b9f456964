"""The paper's LSTM ablation of the S4 backbone (`NetConfig.backbone = "lstm"`): the same
interface as `net.s4d.S4Net` (x (B, L, d_in) -> (B, L, d_out)), offline only (no streaming)."""

from __future__ import annotations

import torch
from torch import nn


class LSTMNet(nn.Module):
    """The paper's ablation: the same encoder/decoder around a 2-layer LSTM."""

    def __init__(self, d_in: int, d_out: int, h: int = 256, layers: int = 2, dropout: float = 0.2, **_: object) -> None:
        super().__init__()
        self.enc = nn.Linear(d_in, h)
        self.lstm = nn.LSTM(h, h, num_layers=layers, batch_first=True, dropout=dropout if layers > 1 else 0.0)
        self.dec = nn.Linear(h, d_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dec(self.lstm(self.enc(x))[0])
