"""Linear dynamics: the transform at the base of a MoGlow's flow, for small corpora.

A flow trained on a few minutes of motion memorises the speech windows of its training takes
before it learns how a pose continues the previous ones: samples jitter. `LinearDynamics` is a
conditional affine transform (as nflows and zuko compose them) from the pose x_t to

    u_t = (x_t - m_t) exp(-log s_t),   log |det| = -P log s_t,

which the Glow steps above it model. m_t = W r_t + b is a linear prediction of the next pose and
log s_t = g . q_t a log scale, both from the transform's context [r_t, q_t] (`context`), built
from what precedes frame t: the tau past poses, the standardised style s_t and the speech.
Because m_t and s_t do not depend on x_t the transform is invertible and its log-determinant
exact. W, b and g are fitted by least squares before training (`fit_least_squares`,
`fit_gate`), which gives the flow the continuity of the data from step 0, then trained.

The context is composed of parts (`PREDICTION_PARTS`, `SCALE_PARTS`), chosen by the model's
config; r_t always starts with the tau past poses (oldest first):
- "style": s_t (S);
- "style_moves": the products s_t (x) (x_{t-k} - x_{t-1}), k = tau .. 2 (S (tau-1) P), so the
  style changes how the motion continues (the left hand mirroring the right), not only where
  it settles (products with the poses themselves would also scale the pull towards the rest
  pose, and their fit explodes at low style levels);
- "drive": the speech drive d_t (D = 6: the loudness and onset strength of speech frames t-1,
  t, t+1, `speech_drive`, standardised on the training split), and in r_t also its products
  with the last movement, d_t (x) (x_{t-1} - x_{t-2}) (D P);
- q_t reads "drive" and "style": a loud stretch of speech, or a style of more movement (speed),
  scales the motion's innovations, which an offset in the prediction cannot.
The drive's loudness is absolute: `levels` keeps the training speech's pause and speaking
levels, and `level_shift` says how far a recording's loudness is from them
(`moglow.model.moglow.MoGlow.match_level` applies it to the speech features).
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import nn

from moglow.audio.features import onset_strength

DRIVE_FRAMES = 4  # speech frames t-2 .. t+1 that `speech_drive` reads
DRIVE_DIM = 6  # loudness and onset strength of frames t-1, t, t+1
LEVEL_QUANTILES = (0.1, 0.9)  # a recording's pause and speaking levels: quantiles of its frames' loudness
PREDICTION_PARTS = ("style", "style_moves", "drive")  # what r_t may hold beyond the past poses
SCALE_PARTS = ("drive", "style")  # what q_t may hold


def speech_drive(frames: torch.Tensor) -> torch.Tensor:
    """The speech drive (..., 6) of frame t from standardised speech frames t-2 .. t+1
    (..., 4, Da): [loudness of t-1, t, t+1 (the mean over channels), their onset strength
    (`moglow.audio.features.onset_strength` of each frame against the one before)]."""
    loudness = frames[..., 1:, :].mean(-1)
    return torch.cat([loudness, onset_strength(frames[..., :-1, :], frames[..., 1:, :])], dim=-1)


def loudness_levels(speech: torch.Tensor) -> torch.Tensor:
    """(pause level, speaking level) (2,) of standardised speech (T, Da): the 10th and 90th
    percentiles over frames of the loudness `speech_drive` reads (the mean over channels)."""
    loudness = speech.mean(-1).float()
    return torch.quantile(loudness, torch.tensor(LEVEL_QUANTILES, device=loudness.device))


class LinearDynamics(nn.Linear):
    """The transform of the module doc for P pose channels, tau past poses and S style
    channels; `prediction` and `scale`: the parts of its context (subsets of PREDICTION_PARTS
    and SCALE_PARTS). weight (P, R) and bias (P,) of the prediction (zero until fitted); with a
    scale, `gate` (Q,); with "drive", the drive's standardisation `drive_mean`, `drive_std`
    (D,) and the training speech's `levels` (2,) (`loudness_levels`)."""

    def __init__(
        self,
        tau: int,
        pose_dim: int,
        style_dim: int,
        prediction: tuple[str, ...] = (),
        scale: tuple[str, ...] = (),
    ):
        unknown = sorted(set(prediction) - set(PREDICTION_PARTS)) + sorted(set(scale) - set(SCALE_PARTS))
        if unknown:
            raise ValueError(f"unknown linear dynamics part(s) {', '.join(unknown)}")
        self.tau, self.pose_dim, self.style_dim = tau, pose_dim, style_dim
        self.prediction = tuple(p for p in PREDICTION_PARTS if p in prediction)  # the layout's order
        self.scale = tuple(p for p in SCALE_PARTS if p in scale)
        self.speech = "drive" in self.prediction + self.scale
        widths = {
            "style": style_dim,
            "style_moves": style_dim * (tau - 1) * pose_dim,
            "drive": DRIVE_DIM * (1 + pose_dim),
        }
        super().__init__(tau * pose_dim + sum(widths[p] for p in self.prediction), pose_dim)
        self.scale_dim = sum({"drive": DRIVE_DIM, "style": style_dim}[p] for p in self.scale)
        nn.init.zeros_(self.weight)
        nn.init.zeros_(self.bias)
        if self.scale:
            self.gate = nn.Parameter(torch.zeros(self.scale_dim))
        if self.speech:
            self.register_buffer("drive_mean", torch.zeros(DRIVE_DIM))
            self.register_buffer("drive_std", torch.ones(DRIVE_DIM))
            self.register_buffer("levels", torch.zeros(2))

    def context(self, past: torch.Tensor, style: torch.Tensor | None, frames: torch.Tensor | None) -> torch.Tensor:
        """The context [r_t, q_t] (..., R + Q) of past poses (..., tau, P), standardised style
        (..., S) (None when S = 0) and standardised speech frames t-2 .. t+1 (..., 4, Da) (read
        with "drive"), in the inputs' precision; the parts ordered as in the module doc, the
        products style (drive) channel by channel."""
        poses, lead = past, past.shape[:-2]
        blocks = {"style": style}
        if "style_moves" in self.prediction:
            moves = (poses[..., :-1, :] - poses[..., -1:, :]).flatten(-2)
            blocks["style_moves"] = (style[..., :, None] * moves[..., None, :]).flatten(-2)
        if self.speech:
            drive = (speech_drive(frames) - self.drive_mean) / self.drive_std
            blocks["drive"] = drive
            move = poses[..., -1, :] - poses[..., -2, :]
            drive_move = (drive[..., :, None] * move[..., None, :]).flatten(-2)
        parts = [past.flatten(-2)]
        for name in self.prediction:
            parts += [blocks[name]] + ([drive_move] if name == "drive" else [])
        parts += [blocks[name] for name in self.scale]
        parts = [p.to(past.dtype).expand(*lead, -1) for p in parts]
        return torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]

    def _affine(self, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(m (..., P), log s (..., 1)) of a context, in the weights' precision with autocast
        off: the flow models the residual, so m must be as exact as the poses."""
        context = context.to(self.weight.dtype)
        # contiguous: products on slices of the context round differently from products on whole tensors
        regressors = context[..., : self.in_features].contiguous()
        scaled_by = context[..., self.in_features :].contiguous()
        mean = nn.functional.linear(regressors, self.weight, self.bias)
        log_scale = (scaled_by @ self.gate)[..., None] if self.scale else mean.new_zeros(*mean.shape[:-1], 1)
        return mean, log_scale

    def forward(self, x: torch.Tensor, context: torch.Tensor, state=None):
        """(u (..., P), logdet (...), state) of poses x (..., P) and their contexts (..., R + Q)."""
        with torch.autocast(x.device.type, enabled=False):
            mean, log_scale = self._affine(context)
            return (x.to(mean.dtype) - mean) * torch.exp(-log_scale), -self.pose_dim * log_scale[..., 0], state

    def reverse(self, u: torch.Tensor, context: torch.Tensor, state=None):
        """(x (..., P), logdet (...), state): the inverse of `forward`."""
        with torch.autocast(u.device.type, enabled=False):
            mean, log_scale = self._affine(context)
            return u.to(mean.dtype) * torch.exp(log_scale) + mean, self.pose_dim * log_scale[..., 0], state

    @torch.no_grad()
    def fit_drive(self, speech: torch.Tensor, frames: torch.Tensor) -> None:
        """Set the drive's standardisation from the frames (N, 4, Da) it will be fitted on and
        the speech levels from the training speech (T, Da), both standardised."""
        drives = speech_drive(frames)
        self.drive_mean.copy_(drives.mean(0))
        self.drive_std.copy_(drives.std(0).nan_to_num(1.0).clamp_min(1e-6))  # one frame: unit std
        self.levels.copy_(loudness_levels(speech))

    def level_shift(self, speech: torch.Tensor) -> float:
        """The loudness shift (standardised units) that brings standardised speech (T, Da) to the
        training speech's speaking level: the difference of their 90th percentiles, at most the
        training speech's range from pauses to speaking either way; upwards also at most the
        recording's own range (90th - 10th percentile) or as far as brings its pauses to the
        training pauses, whichever is more: silence, or a recording mostly silent, is raised to
        the training pauses at most, never to speech. 0 without the drive."""
        if not self.speech:
            return 0.0
        pause, speaking = self.levels.tolist()
        own_pause, own_speaking = loudness_levels(speech).tolist()
        shift = max(pause - speaking, speaking - own_speaking)
        if shift <= 0:
            return shift
        return min(shift, speaking - pause, max(own_speaking - own_pause, pause - own_pause))


Rows = Iterable[tuple[torch.Tensor, torch.Tensor]]  # (contexts (N, R + Q), next poses (N, P)) per sequence


def fit_least_squares(rows: Rows, regressors: int, ridge: float = 1e-6) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights (P, R) and bias (P,) minimising the squared error of the next pose from the first
    `regressors` (R) context columns over `rows`, with a ridge penalty `ridge` (per input,
    relative to the mean input energy; consecutive poses are nearly collinear, and a ridge of
    1e-3 already damps the fitted dynamics into slow, jittery motion), solved in float64."""
    xtx = xty = None
    for context, y in rows:
        x = _with_ones(context[:, :regressors])
        xtx = x.T @ x if xtx is None else xtx + x.T @ x
        xty = x.T @ y.double() if xty is None else xty + x.T @ y.double()
    if xtx is None:
        raise ValueError("no sequence is longer than tau frames: nothing to fit linear dynamics on")
    penalty = ridge * torch.diagonal(xtx)[:-1].mean()
    eye = torch.eye(len(xtx), dtype=xtx.dtype, device=xtx.device)
    eye[-1, -1] = 0.0  # the bias is not penalised
    solution = torch.linalg.solve(xtx + penalty * eye, xty)  # (R + 1, P)
    return solution[:-1].T.float(), solution[-1].float()


def fit_gate(rows: Rows, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """The scale's gate (Q,): half the least-squares slopes of the log of each frame's mean
    squared residual of the prediction (weight (P, R), bias) on the last Q context columns and
    a constant (which ActNorm absorbs), over `rows` (the log of a variance is twice the log
    scale)."""
    ata = aty = None
    regressors = weight.shape[1]
    for context, y in rows:
        context = context.double()
        residual = y.double() - context[:, :regressors] @ weight.double().T - bias.double()
        log_energy = torch.log((residual**2).mean(1, keepdim=True) + 1e-12)
        a = _with_ones(context[:, regressors:])
        ata = a.T @ a if ata is None else ata + a.T @ a
        aty = a.T @ log_energy if aty is None else aty + a.T @ log_energy
    if ata is None:
        raise ValueError("no sequence is longer than tau frames: nothing to fit the scale's gate on")
    return 0.5 * torch.linalg.solve(ata, aty)[:-1, 0].float()


def _with_ones(x: torch.Tensor) -> torch.Tensor:
    """x (N, F) in float64 with a column of ones appended (N, F + 1)."""
    x = x.double()
    return torch.cat([x, x.new_ones(len(x), 1)], dim=1)
