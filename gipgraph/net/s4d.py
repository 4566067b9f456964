"""Diagonal state-space layer (S4D, Gu et al. 2022) in plain PyTorch.

Per channel h (H of them) a diagonal complex SSM with N/2 conjugate-pair modes:
    x'(t) = A x(t) + B u(t),  y(t) = 2 Re(C x(t)) + D u(t),  B = 1,
A_n = -exp(log_A_real_n) + i A_imag_n with the S4D-Lin initialisation (-1/2 + i pi n), and
zero-order-hold discretisation with step dt = exp(log_dt):
    dA = exp(dt A),  dB = (exp(dt A) - 1) / A.
`forward` convolves the whole sequence with the kernel K_l = 2 Re(C dB dA^l) by FFT (training,
offline inference); `step_block` runs the same recurrence over a block of samples after a given
state, and `step` one sample at a time (streaming). They agree to float precision
(tests/net/test_s4d.py).
"""

from __future__ import annotations

import math

import torch
from torch import nn


class S4D(nn.Module):
    def __init__(self, h: int, n: int = 64, dt_min: float = 1e-3, dt_max: float = 1e-1) -> None:
        super().__init__()
        self.h, self.n = h, n // 2
        log_dt = torch.rand(h) * (math.log(dt_max) - math.log(dt_min)) + math.log(dt_min)  # (H,)
        self.log_dt = nn.Parameter(log_dt)
        self.C = nn.Parameter(torch.randn(h, self.n, 2) * 0.5**0.5)  # (H, N/2, 2): real view of complex
        self.log_A_real = nn.Parameter(torch.log(0.5 * torch.ones(h, self.n)))  # (H, N/2)
        self.A_imag = nn.Parameter(math.pi * torch.arange(self.n).float().repeat(h, 1))  # (H, N/2)
        self.D = nn.Parameter(torch.randn(h))  # (H,)
        self._kernels: dict[int, torch.Tensor] = {}  # eval-mode cache: length -> (H, L) kernel
        self._blocks: dict[int, tuple] = {}  # eval-mode cache: length -> `step_block`'s maps

    def _discrete(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(dt A, dA, dB, C), each (H, N/2) complex."""
        dt = torch.exp(self.log_dt)[:, None]  # (H, 1)
        a = -torch.exp(self.log_A_real) + 1j * self.A_imag  # (H, N/2)
        dta = dt * a  # (H, N/2)
        d_a = torch.exp(dta)  # (H, N/2)
        d_b = (d_a - 1.0) / a  # (H, N/2)
        c = torch.view_as_complex(self.C.contiguous())  # (H, N/2)
        return dta, d_a, d_b, c

    def kernel(self, length: int) -> torch.Tensor:
        """(H, L) convolution kernel K_l = 2 Re(C dB dA^l).

        dA^l = dA^(block m) dA^b for l = block m + b, block = ceil(sqrt(L)): two small tables of
        complex exponentials and one batched matrix product over the modes, instead of an
        exponential per (h, n, l). In eval mode the kernel of each length is kept until the
        module trains again (streaming inference asks for the same length every hop).
        """
        if not self.training and length in self._kernels:
            return self._kernels[length]
        dta, _, d_b, c = self._discrete()
        block = max(1, math.isqrt(length - 1) + 1)
        steps = torch.arange(block, device=dta.device)
        blocks = torch.arange((length + block - 1) // block, device=dta.device) * block
        inner = (c * d_b)[..., None] * torch.exp(dta[..., None] * steps)  # (H, N/2, B): C dB dA^b
        outer = torch.exp(dta[..., None] * blocks)  # (H, N/2, M): dA^(B m)
        k = torch.einsum("hnm,hnb->hmb", outer, inner).reshape(self.h, -1)[:, :length]  # (H, L)
        k = 2.0 * k.real
        if not self.training and not torch.is_grad_enabled():
            self._kernels[length] = k
        return k

    def clear_cache(self) -> None:
        """Forget the kernels and block maps kept in eval mode."""
        self._kernels.clear()
        self._blocks.clear()

    def train(self, mode: bool = True) -> "S4D":
        self.clear_cache()  # parameters may change from here on
        return super().train(mode)

    def _load_from_state_dict(self, *args, **kwargs) -> None:
        self.clear_cache()
        super()._load_from_state_dict(*args, **kwargs)

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        """u (B, H, L) -> y (B, H, L), causal."""
        length = u.shape[-1]
        k = self.kernel(length)  # (H, L)
        k_f = torch.fft.rfft(k, n=2 * length)  # (H, L+1)
        u_f = torch.fft.rfft(u, n=2 * length)  # (B, H, L+1)
        y = torch.fft.irfft(u_f * k_f, n=2 * length)[..., :length]  # (B, H, L)
        return y + u * self.D[:, None]

    def initial_state(self, batch: int) -> torch.Tensor:
        """A zero state for `batch` sequences: (H, N, batch) real, the batch last (the layout
        `step_channels` multiplies fastest), each channel's N/2 complex modes as their real
        parts, then their imaginary parts."""
        return torch.zeros(self.h, 2 * self.n, batch, device=self.D.device)

    def _block_maps(self, length: int) -> tuple[torch.Tensor, ...]:
        """What a block of `length` samples needs, in real arithmetic per channel (H of them):
        w_out (H, L, L + N) from [inputs, state] to the outputs (the kernel's causal Toeplitz
        matrix with D on its diagonal, then 2 Re(C dA^(l+1) x) as a column per mode's real part
        and one per its imaginary part), w_in (H, N, L) from the inputs to the state after the
        block (dA^(L-1-l) dB), and dA^L as the pair (H, N, 1) that turns [re; im] into
        keep * [re; im] + swap * [im; re]. In eval mode without gradients they are kept per
        length, like the kernels."""
        cache = not self.training and not torch.is_grad_enabled()
        if cache and length in self._blocks:
            return self._blocks[length]
        dta, _, d_b, c = self._discrete()
        k = self.kernel(length)  # (H, L)
        idx = torch.arange(length, device=dta.device)
        lag = idx[:, None] - idx[None, :]  # (L, L): l - m
        toeplitz = k[:, lag.clamp(min=0)] * (lag >= 0) + torch.diag_embed(self.D[:, None].expand(-1, length))
        to_out = (c[..., None] * torch.exp(dta[..., None] * (idx + 1))).transpose(1, 2)  # (H, L, N/2)
        to_state = d_b[..., None] * torch.exp(dta[..., None] * (length - 1 - idx))  # (H, N/2, L)
        decay = torch.exp(dta * length)[..., None]  # (H, N/2, 1)
        w_out = torch.cat([toeplitz, 2.0 * to_out.real, -2.0 * to_out.imag], dim=2).contiguous()
        w_in = torch.cat([to_state.real, to_state.imag], dim=1).contiguous()
        keep = torch.cat([decay.real, decay.real], dim=1)
        swap = torch.cat([-decay.imag, decay.imag], dim=1)
        maps = (w_out, w_in, keep, swap)
        if cache:
            self._blocks[length] = maps
        return maps

    def step_channels(self, u: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """`step_block` channel-major: u (H, L, B), state (H, N, B) -> y (H, L, B), the state
        after. Products with the batch as the last axis ran ~6x faster than with it in the
        middle (256 channels of 32 sequences: 0.18 against 1.1 ms, this machine's MKL)."""
        length, half = u.shape[1], self.n
        w_out, w_in, keep, swap = self._block_maps(length)
        both = torch.cat([u, state], dim=1)  # u copied to rows of the batch: `u` may be a transposed view
        swapped = torch.cat([state[:, half:], state[:, :half]], dim=1)
        return torch.bmm(w_out, both), torch.baddbmm(torch.addcmul(keep * state, swap, swapped), w_in, both[:, :length])

    def step_block(self, u: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """L samples after a state: u (B, H, L), state (`initial_state`'s layout) -> y (B, H, L),
        the state after them. The same recurrence as `forward` (a zero state gives its outputs),
        in two batched real products per block instead of a loop over samples."""
        y, state = self.step_channels(u.permute(1, 2, 0), state)
        return y.permute(2, 0, 1), state

    def step(self, u: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One sample: u (B, H), state -> y (B, H), new state."""
        y, state = self.step_block(u[..., None], state)
        return y[..., 0], state


class S4Block(nn.Module):
    """Residual block: LayerNorm -> S4D -> GELU -> dropout -> Linear, added to the input."""

    def __init__(self, h: int, n: int = 64, dropout: float = 0.2) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(h)
        self.ssm = S4D(h, n)
        self.out = nn.Linear(h, h)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, L, H) -> (B, L, H)."""
        z = self.ssm(self.norm(x).transpose(1, 2)).transpose(1, 2)  # (B, L, H)
        return x + self.out(self.drop(nn.functional.gelu(z)))

    def step_block(self, x: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, L, H): L samples after `state`."""
        z, state = self.ssm.step_channels(self.norm(x).permute(2, 1, 0), state)  # (H, L, B)
        return x + self.out(self.drop(nn.functional.gelu(z.permute(2, 1, 0)))), state


class S4Net(nn.Module):
    """Linear encoder -> residual S4 blocks -> linear decoder, as each SSM-* module of GIP."""

    def __init__(self, d_in: int, d_out: int, h: int = 256, layers: int = 2, n: int = 64, dropout: float = 0.2) -> None:
        super().__init__()
        self.enc = nn.Linear(d_in, h)
        self.blocks = nn.ModuleList(S4Block(h, n, dropout) for _ in range(layers))
        self.dec = nn.Linear(h, d_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, L, d_in) -> (B, L, d_out)."""
        z = self.enc(x)
        for b in self.blocks:
            z = b(z)
        return self.dec(z)

    def initial_state(self, batch: int) -> list[torch.Tensor]:
        return [b.ssm.initial_state(batch) for b in self.blocks]

    def step_block(self, x: torch.Tensor, states: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """x (B, L, d_in): L samples after `states` -> (B, L, d_out), the states after them."""
        z = self.enc(x)
        new = []
        for b, s in zip(self.blocks, states):
            z, s = b.step_block(z, s)
            new.append(s)
        return self.dec(z), new

    def step(self, x: torch.Tensor, states: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """x (B, d_in) one sample -> (B, d_out), new states."""
        y, states = self.step_block(x[:, None], states)
        return y[:, 0], states
