"""Linear dynamics: a least-squares prediction of the next pose from the tau past poses and
the style, the mean around which a MoGlow with `linear_dynamics` models its residual.

A flow trained on a few minutes of motion memorises the speech windows of its training takes
before it learns how a pose continues the previous ones (docs/motion-quality.md): samples jitter.
Shifting x_t by a linear prediction m_t = W [x_{t-tau..t-1}, s_t] + b is invertible with a unit
Jacobian (m_t depends only on the past and the control), so the likelihood stays exact; fitted
by least squares before training, it gives the flow the continuity of the data from step 0.

With `interaction`, the inputs also hold the products of the style and the past movements,
s_t (x) (x_{t-k} - x_{t-1}) for k = 2 .. tau (S * (tau - 1) * P more columns), so the style changes
how the motion continues (e.g. the left hand mirroring the right), not only where it settles:
m_t = W [past, s_t, s_t (x) moves] + b. Products with the poses themselves (s_t (x) x_{t-k}) would
also scale the pull towards the rest pose, and their fit explodes at low style levels (measured:
hand jerk 170x at the 15 % radius request; docs/motion-quality.md, section 5).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


class LinearDynamics(nn.Linear):
    """The prediction's weights (P, tau*P + S [+ S*(tau-1)*P]) and bias (P,), zero until fitted;
    `interaction`: whether the inputs hold the style-past products."""

    def __init__(self, tau: int, pose_dim: int, style_dim: int, interaction: bool = False):
        past = tau * pose_dim
        moves = (tau - 1) * pose_dim
        super().__init__(past + style_dim + (style_dim * moves if interaction else 0), pose_dim)
        self.interaction = interaction
        nn.init.zeros_(self.weight)
        nn.init.zeros_(self.bias)


def regressors(past: torch.Tensor, style: torch.Tensor | None, tau: int, interaction: bool = False) -> torch.Tensor:
    """The prediction's inputs (..., tau*P + S [+ S*(tau-1)*P]) from flattened past poses
    (..., tau*P, oldest first) and standardised style (..., S) (None or S = 0: past poses only):
    [past, s, s (x) moves], moves = x_{t-k} - x_{t-1} for k = tau .. 2, the products ordered style
    channel by style channel."""
    if style is None or not style.shape[-1]:
        return past
    style = style.to(past.dtype).expand(*past.shape[:-1], -1)
    parts = [past, style]
    if interaction:
        poses = past.unflatten(-1, (tau, -1))
        moves = (poses[..., :-1, :] - poses[..., -1:, :]).flatten(-2)
        parts.append((style[..., :, None] * moves[..., None, :]).flatten(-2))
    return torch.cat(parts, dim=-1)


def lagged_inputs(
    pose: torch.Tensor, style: torch.Tensor | None, tau: int, interaction: bool = False
) -> tuple[torch.Tensor, torch.Tensor]:
    """Regression inputs (T - tau, `regressors`) and targets (T - tau, P) of one sequence of
    poses (T, P) and standardised style (T, S) (or None): row i predicts frame tau + i."""
    past = pose.unfold(0, tau, 1)[:-1].transpose(-1, -2).flatten(1)  # frames i .. i+tau-1, oldest first
    return regressors(past, None if style is None else style[tau:], tau, interaction), pose[tau:]


def predict(dynamics: LinearDynamics | None, past: torch.Tensor, style: torch.Tensor | None) -> torch.Tensor | float:
    """The prediction m_t (..., P) of `dynamics` from past poses (..., tau, P) and standardised
    style (..., S) (or None); 0 when there are no dynamics. Runs in the weights' precision with
    autocast off: the flow models the residual, so m_t must be as exact as the poses."""
    if dynamics is None:
        return 0.0
    inputs = regressors(past.flatten(-2), style, past.shape[-2], dynamics.interaction)
    with torch.autocast(inputs.device.type, enabled=False):
        return dynamics(inputs.to(dynamics.weight.dtype))


def fit_least_squares(
    sequences: Sequence[tuple[torch.Tensor, torch.Tensor | None]],
    tau: int,
    ridge: float = 1e-6,
    interaction: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights (P, `regressors` columns) and bias (P,) minimising the squared error of the next
    pose over sequences of (pose (T, P), style (T, S) or None), with a ridge penalty `ridge` (per
    input, relative to the mean input energy; consecutive poses are nearly collinear, and a ridge
    of 1e-3 already damps the fitted dynamics into slow, jittery motion), solved in float64."""
    xtx = xty = None
    for pose, style in sequences:
        if len(pose) <= tau:
            continue
        x, y = lagged_inputs(pose.double(), None if style is None else style.double(), tau, interaction)
        x = torch.cat([x, torch.ones(len(x), 1, dtype=x.dtype)], dim=1)
        xtx = x.T @ x if xtx is None else xtx + x.T @ x
        xty = x.T @ y if xty is None else xty + x.T @ y
    if xtx is None:
        raise ValueError(f"no sequence is longer than tau = {tau} frames: nothing to fit linear dynamics on")
    penalty = ridge * torch.diagonal(xtx)[:-1].mean()
    eye = torch.eye(len(xtx), dtype=xtx.dtype)
    eye[-1, -1] = 0.0  # the bias is not penalised
    solution = torch.linalg.solve(xtx + penalty * eye, xty)  # (columns + 1, P)
    return solution[:-1].T.float(), solution[-1].float()
