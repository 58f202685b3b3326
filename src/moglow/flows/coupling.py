"""Affine coupling: one half of the channels, with the control, shifts and scales the other."""

from __future__ import annotations

import functools

import torch
from torch import nn


@functools.cache
def scale_constants(dtype: torch.dtype, device: torch.device, eps: float) -> tuple[torch.Tensor, ...]:
    """0-dim tensors 2, eps and sigmoid(2) + eps (by torch's own kernel) in `dtype` on
    `device`, made once (tensor operands are cheaper than Python numbers on tiny tensors), as
    ordinary tensors even when first asked for inside torch.inference_mode."""
    with torch.inference_mode(False):
        two, eps = torch.tensor(2.0, dtype=dtype, device=device), torch.tensor(eps, dtype=dtype, device=device)
        return two, eps, torch.sigmoid(two) + eps


def coupling_scale(raw: torch.Tensor, eps: float) -> torch.Tensor:
    """The coupling's scale (sigmoid(raw + 2) + eps) / (sigmoid(2) + eps), elementwise: exactly
    1 at raw = 0 (the divisor is the numerator there, by the same kernel in the same dtype), in
    (1.14 eps, 1.14) everywhere."""
    two, eps, at_zero = scale_constants(raw.dtype, raw.device, eps)
    return (torch.sigmoid(raw + two) + eps) / at_zero


class AffineCoupling(nn.Module):
    """x (B, T, D) = [xa, xb] with xa the first D // 2 channels; y = [xa, (xb + shift) * scale].

    `conditioner` maps ([xa, cond] (B, T, in_features), state) -> (h (B, T, out_features),
    state); use `AffineCoupling.conditioner_features(dim, cond_dim)` for its sizes. h splits
    into shift and raw (each D - D // 2 channels) and

        scale = coupling_scale(raw, eps) = (sigmoid(raw + 2) + eps) / (sigmoid(2) + eps),

    the authors' sigmoid(raw + 2) + eps divided by its value at raw = 0, so that a conditioner
    whose output layer starts at zero makes a new coupling exactly the identity. The scale lies
    in (1.14 eps, 1.14): eps bounds the log-determinant, sum(log scale) per frame. The
    conditioner's state is passed in and returned (None for a fresh start).
    """

    def __init__(self, dim: int, cond_dim: int, conditioner: nn.Module, eps: float = 1e-6):
        super().__init__()
        self.dim, self.cond_dim, self.eps = dim, cond_dim, eps
        self.split = dim // 2
        self.conditioner = conditioner

    @staticmethod
    def conditioner_features(dim: int, cond_dim: int) -> tuple[int, int]:
        """(in_features, out_features) of the conditioner of a coupling on `dim` channels."""
        return dim // 2 + cond_dim, 2 * (dim - dim // 2)

    def _shift_scale(self, xa, cond, state):
        inputs = xa if cond is None else torch.cat([xa, cond], dim=-1)
        h, state = self.conditioner(inputs, state)
        shift, raw = h.to(xa.dtype).chunk(2, dim=-1)
        return shift, coupling_scale(raw, self.eps), state

    def forward(self, x, cond=None, state=None):
        xa, xb = x[..., : self.split], x[..., self.split :]
        shift, scale, state = self._shift_scale(xa, cond, state)
        y = torch.cat([xa, (xb + shift) * scale], dim=-1)
        return y, torch.log(scale).sum(-1), state

    def reverse(self, y, cond=None, state=None):
        ya, yb = y[..., : self.split], y[..., self.split :]
        shift, scale, state = self._shift_scale(ya, cond, state)
        x = torch.cat([ya, yb / scale - shift], dim=-1)
        return x, -torch.log(scale).sum(-1), state
