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

With `speech`, the speech drives the dynamics too (docs/motion-quality.md, section 8): the
speech drive d_t (`speech_drive`: the loudness and onset strength of frames t-1, t, t+1,
standardised on the training split) enters the prediction with its products with the last
movement, d_t (x) (x_{t-1} - x_{t-2}) (D * P more columns), and sets the scale of the residual:
the flow models u_t = (x_t - m_t) exp(-g . d_t), log-determinant -P g . d_t, with g fitted by
least squares on the log residual energy, so the motion's innovations grow with loud speech.
With `style_scale` the scale reads the style too, exp(g . [d_t, s_t]): a style of more movement
(speed) scales the innovations, which an offset in the prediction cannot.
The drive's loudness is absolute, so a recording louder or quieter than the training speech
would move the hands faster or slower; `levels` holds the training split's pause and speaking
levels, and synthesis shifts the drive's loudness by `level_shift` of its own speech (section 8).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

DRIVE_FRAMES = 4  # speech frames t-2 .. t+1 that `speech_drive` reads
DRIVE_DIM = 6  # loudness and onset strength of frames t-1, t, t+1
LEVEL_QUANTILES = (0.1, 0.9)  # a recording's pause and speaking levels: quantiles of its frames' loudness


def speech_drive(frames: torch.Tensor) -> torch.Tensor:
    """The speech drive (..., 6) of frame t from standardised speech frames t-2 .. t+1
    (..., 4, Da): [loudness of t-1, t, t+1 (the mean over channels), onset strength of t-1, t,
    t+1 (the sum over channels of each rise since the previous frame)]."""
    loudness = frames[..., 1:, :].mean(-1)
    onset = torch.relu(frames[..., 1:, :] - frames[..., :-1, :]).sum(-1)
    return torch.cat([loudness, onset], dim=-1)


def loudness_levels(speech: torch.Tensor) -> torch.Tensor:
    """(pause level, speaking level) (2,) of standardised speech (T, Da): the 10th and 90th
    percentiles over frames of the loudness `speech_drive` reads (the mean over channels)."""
    loudness = speech.mean(-1).float()
    return torch.quantile(loudness, torch.tensor(LEVEL_QUANTILES, device=loudness.device))


class LinearDynamics(nn.Linear):
    """The prediction's weights (P, tau*P + S [+ S*(tau-1)*P] [+ D + D*P]) and bias (P,), zero
    until fitted; `interaction`: whether the inputs hold the style-past products; `speech`:
    whether the speech drive enters them and scales the residual (`gate` (D,), or (D + S,) over
    [drive, style] with `style_scale`, the drive's standardisation `drive_mean`, `drive_std`
    (D,), and the training speech's `levels` (2,) from `loudness_levels`)."""

    def __init__(
        self,
        tau: int,
        pose_dim: int,
        style_dim: int,
        interaction: bool = False,
        speech: bool = False,
        style_scale: bool = False,
    ):
        past = tau * pose_dim
        moves = (tau - 1) * pose_dim
        drive = DRIVE_DIM * (1 + pose_dim) if speech else 0
        super().__init__(past + style_dim + (style_dim * moves if interaction else 0) + drive, pose_dim)
        self.interaction, self.speech, self.style_scale = interaction, speech, style_scale
        nn.init.zeros_(self.weight)
        nn.init.zeros_(self.bias)
        if speech:
            self.gate = nn.Parameter(torch.zeros(DRIVE_DIM + (style_dim if style_scale else 0)))
            self.register_buffer("drive_mean", torch.zeros(DRIVE_DIM))
            self.register_buffer("drive_std", torch.ones(DRIVE_DIM))
            self.register_buffer("levels", torch.zeros(2))

    def level_shift(self, speech: torch.Tensor) -> float:
        """The loudness shift (standardised units) that brings standardised speech (T, Da) to the
        training speech's speaking level: the difference of their 90th percentiles, at most the
        training speech's range from pauses to speaking either way; upwards also at most the
        recording's own range (90th - 10th percentile) or as far as brings its pauses to the
        training pauses, whichever is more: silence, or a recording mostly silent, is raised to
        the training pauses at most, never to speech. 0 without speech."""
        if not self.speech:
            return 0.0
        pause, speaking = self.levels.tolist()
        own_pause, own_speaking = loudness_levels(speech).tolist()
        shift = max(pause - speaking, speaking - own_speaking)
        if shift <= 0:
            return shift
        return min(shift, speaking - pause, max(own_speaking - own_pause, pause - own_pause))

    def drive(self, frames: torch.Tensor) -> torch.Tensor:
        """The standardised speech drive (..., D) of standardised speech frames (..., 4, Da)."""
        return (speech_drive(frames.to(self.drive_mean.dtype)) - self.drive_mean) / self.drive_std


def regressors(
    past: torch.Tensor,
    style: torch.Tensor | None,
    tau: int,
    interaction: bool = False,
    drive: torch.Tensor | None = None,
) -> torch.Tensor:
    """The prediction's inputs (..., tau*P + S [+ S*(tau-1)*P] [+ D + D*P]) from flattened past
    poses (..., tau*P, oldest first), standardised style (..., S) (None or S = 0: none) and
    standardised speech drive (..., D) (or None): [past, s, s (x) moves, d, d (x) move],
    moves = x_{t-k} - x_{t-1} for k = tau .. 2, move = x_{t-1} - x_{t-2}, the products ordered
    style (drive) channel by channel."""
    parts = [past]
    if style is not None and style.shape[-1]:
        style = style.to(past.dtype).expand(*past.shape[:-1], -1)
        parts.append(style)
        if interaction:
            poses = past.unflatten(-1, (tau, -1))
            moves = (poses[..., :-1, :] - poses[..., -1:, :]).flatten(-2)
            parts.append((style[..., :, None] * moves[..., None, :]).flatten(-2))
    if drive is not None:
        poses = past.unflatten(-1, (tau, -1))
        move = poses[..., -1, :] - poses[..., -2, :]
        drive = drive.to(past.dtype).expand(*past.shape[:-1], -1)
        parts += [drive, (drive[..., :, None] * move[..., None, :]).flatten(-2)]
    return torch.cat(parts, dim=-1) if len(parts) > 1 else past


def lagged_inputs(
    pose: torch.Tensor,
    style: torch.Tensor | None,
    tau: int,
    interaction: bool = False,
    drive: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Regression inputs (T - tau, `regressors`) and targets (T - tau, P) of one sequence of
    poses (T, P), standardised style (T, S) and speech drive (T, D) (or None): row i predicts
    frame tau + i."""
    past = pose.unfold(0, tau, 1)[:-1].transpose(-1, -2).flatten(1)  # frames i .. i+tau-1, oldest first
    later = [None if x is None else x[tau:] for x in (style, drive)]
    return regressors(past, later[0], tau, interaction, later[1]), pose[tau:]


def sequence_drive(speech: torch.Tensor) -> torch.Tensor:
    """The raw speech drive (T, D) of every frame of standardised speech (T, Da), the first
    frame repeated before the start and the last after the end (as the rollout pads)."""
    padded = torch.cat([speech[:1].expand(2, -1), speech, speech[-1:]])
    return speech_drive(padded.unfold(0, DRIVE_FRAMES, 1).transpose(-1, -2))


def condition(
    dynamics: LinearDynamics | None, past: torch.Tensor, style: torch.Tensor | None, frames: torch.Tensor | None
) -> tuple[torch.Tensor | float, torch.Tensor | float]:
    """(m_t (..., P), log scale (..., 1), broadcasting against m_t) of `dynamics` from past poses (..., tau, P),
    standardised style (..., S) (or None) and standardised speech frames t-2 .. t+1 (..., 4, Da)
    (used with speech); (0, 0) without dynamics, a log scale of 0 without speech. Runs in the
    weights' precision with autocast off: the flow models the residual, so m_t must be as exact
    as the poses."""
    if dynamics is None:
        return 0.0, 0.0
    with torch.autocast(past.device.type, enabled=False):
        dtype = dynamics.weight.dtype
        drive = dynamics.drive(frames) if dynamics.speech else None
        inputs = regressors(past.flatten(-2).to(dtype), style, past.shape[-2], dynamics.interaction, drive)
        if not dynamics.speech:
            return dynamics(inputs), 0.0
        return dynamics(inputs), (gated(drive, style if dynamics.style_scale else None) @ dynamics.gate)[..., None]


def gated(drive: torch.Tensor, style: torch.Tensor | None) -> torch.Tensor:
    """What the residual's log scale reads (..., D + S): the standardised speech drive (..., D)
    and the standardised style (..., S) (None or S = 0: the drive alone)."""
    if style is None or not style.shape[-1]:
        return drive
    lead = torch.broadcast_shapes(drive.shape[:-1], style.shape[:-1])
    return torch.cat([drive.expand(*lead, -1), style.to(drive.dtype).expand(*lead, -1)], dim=-1)


Sequence3 = tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]


def fit_least_squares(
    sequences: Sequence[Sequence3],
    tau: int,
    ridge: float = 1e-6,
    interaction: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights (P, `regressors` columns) and bias (P,) minimising the squared error of the next
    pose over sequences of (pose (T, P), style (T, S) or None, standardised speech drive (T, D)
    or None), with a ridge penalty `ridge` (per input, relative to the mean input energy;
    consecutive poses are nearly collinear, and a ridge of 1e-3 already damps the fitted dynamics
    into slow, jittery motion), solved in float64."""
    xtx = xty = None
    for x, y, *_ in _rows(sequences, tau, interaction):
        xtx = x.T @ x if xtx is None else xtx + x.T @ x
        xty = x.T @ y if xty is None else xty + x.T @ y
    if xtx is None:
        raise ValueError(f"no sequence is longer than tau = {tau} frames: nothing to fit linear dynamics on")
    penalty = ridge * torch.diagonal(xtx)[:-1].mean()
    eye = torch.eye(len(xtx), dtype=xtx.dtype)
    eye[-1, -1] = 0.0  # the bias is not penalised
    solution = torch.linalg.solve(xtx + penalty * eye, xty)  # (columns + 1, P)
    return solution[:-1].T.float(), solution[-1].float()


def fit_gate(
    sequences: Sequence[Sequence3],
    tau: int,
    weight: torch.Tensor,
    bias: torch.Tensor,
    interaction: bool = False,
    style_scale: bool = False,
) -> torch.Tensor:
    """The residual scale's gate (D,) (with style_scale (D + S,)): half the least-squares slopes
    of the log of each frame's mean squared residual of the prediction (weight, bias) on the
    standardised speech drive (and the standardised style: `gated`) and a constant (which ActNorm
    absorbs), over sequences as in `fit_least_squares`, each with its drive (the log of a variance
    is twice the log scale)."""
    ata = aty = None
    for x, y, drive, style in _rows(sequences, tau, interaction):
        log_energy = torch.log(((y - x[:, :-1] @ weight.double().T - bias.double()) ** 2).mean(1, keepdim=True) + 1e-12)
        a = torch.cat([gated(drive, style if style_scale else None), torch.ones(len(x), 1, dtype=x.dtype)], dim=1)
        ata = a.T @ a if ata is None else ata + a.T @ a
        aty = a.T @ log_energy if aty is None else aty + a.T @ log_energy
    if ata is None:
        raise ValueError(f"no sequence is longer than tau = {tau} frames: nothing to fit the speech gate on")
    return 0.5 * torch.linalg.solve(ata, aty)[:-1, 0].float()


def _rows(sequences: Sequence[Sequence3], tau: int, interaction: bool):
    """Per sequence longer than tau, in float64: (inputs and a column of ones (N, columns + 1),
    targets (N, P), the drive and the style of the predicted frames (N, D) and (N, S), each or None)."""
    for pose, style, drive in sequences:
        if len(pose) <= tau:
            continue
        style, drive = (None if v is None else v.double() for v in (style, drive))
        x, y = lagged_inputs(pose.double(), style, tau, interaction, drive)
        later = [None if v is None else v[tau:] for v in (drive, style)]
        yield torch.cat([x, torch.ones(len(x), 1, dtype=x.dtype)], dim=1), y, *later
