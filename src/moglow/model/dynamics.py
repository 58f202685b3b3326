"""Linear dynamics: a least-squares prediction of the next pose from the tau past poses and
the style, the mean around which a MoGlow with `linear_dynamics` models its residual.

A flow trained on a few minutes of motion memorises the speech windows of its training takes
before it learns how a pose continues the previous ones (docs/motion-quality.md): samples jitter.
Shifting x_t by a linear prediction m_t = W [x_{t-tau..t-1}, s_t] + b is invertible with a unit
Jacobian (m_t depends only on the past and the control), so the likelihood stays exact; fitted
by least squares before training, it gives the flow the continuity of the data from step 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


def lagged_inputs(pose: torch.Tensor, style: torch.Tensor | None, tau: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Regression inputs (T - tau, tau*P + S) and targets (T - tau, P) of one sequence of poses
    (T, P) and standardised style (T, S) (or None): row i predicts frame tau + i."""
    past = pose.unfold(0, tau, 1)[:-1].transpose(-1, -2).flatten(1)  # frames i .. i+tau-1, oldest first
    inputs = past if style is None else torch.cat([past, style[tau:]], dim=1)
    return inputs, pose[tau:]


def predict(dynamics: torch.nn.Linear | None, past: torch.Tensor, style: torch.Tensor | None) -> torch.Tensor | float:
    """The prediction m_t (..., P) of `dynamics` from past poses (..., tau, P) and standardised
    style (..., S) (or None); 0 when there are no dynamics. Runs in the weights' precision with
    autocast off: the flow models the residual, so m_t must be as exact as the poses."""
    if dynamics is None:
        return 0.0
    inputs = past.flatten(-2)
    if style is not None and style.shape[-1]:
        inputs = torch.cat([inputs, style.to(inputs.dtype)], dim=-1)
    with torch.autocast(inputs.device.type, enabled=False):
        return dynamics(inputs.to(dynamics.weight.dtype))


def fit_least_squares(
    sequences: Sequence[tuple[torch.Tensor, torch.Tensor | None]], tau: int, ridge: float = 1e-6
) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights (P, tau*P + S) and bias (P,) minimising the squared error of the next pose over
    sequences of (pose (T, P), style (T, S) or None), with a ridge penalty `ridge` (per input,
    relative to the mean input energy; consecutive poses are nearly collinear, and a ridge of
    1e-3 already damps the fitted dynamics into slow, jittery motion), solved in float64."""
    xtx = xty = None
    for pose, style in sequences:
        if len(pose) <= tau:
            continue
        x, y = lagged_inputs(pose.double(), None if style is None else style.double(), tau)
        x = torch.cat([x, torch.ones(len(x), 1, dtype=x.dtype)], dim=1)
        xtx = x.T @ x if xtx is None else xtx + x.T @ x
        xty = x.T @ y if xty is None else xty + x.T @ y
    if xtx is None:
        raise ValueError(f"no sequence is longer than tau = {tau} frames: nothing to fit linear dynamics on")
    penalty = ridge * torch.diagonal(xtx)[:-1].mean()
    eye = torch.eye(len(xtx), dtype=xtx.dtype)
    eye[-1, -1] = 0.0  # the bias is not penalised
    solution = torch.linalg.solve(xtx + penalty * eye, xty)  # (tau*P + S + 1, P)
    return solution[:-1].T.float(), solution[-1].float()
