"""MoGlow's frame step on `moglow.flows.FrameFlow` (the fast frame flow), and its int8 variant.

The control c_t = [past poses | speech window | style] (`moglow.model.control`) enters every
flow step's first conditioner layer; FrameFlow projects it in two groups:
- past poses and style, which depend on the frame loop, once per frame;
- the external window (most of C: (tau+r+1)*(Da+g) channels of speech and, for FB-C, the given
  root), which does not depend on the sampled poses, for many frames in one product
  (`prepare`, per block of ready frames, with the speech drive of the linear dynamics).
A FrameStep call then equals `MoGlow.step` for the same noise, up to float rounding; `log_likelihood`
evaluates the same weights in the density direction, so an int8 model's likelihood of held-out
data can be compared with the float model's.
"""

from __future__ import annotations

import torch
from torch import nn

from moglow.flows import FrameFlow
from moglow.model.control import centre_windows
from moglow.model.dynamics import DRIVE_FRAMES, condition
from moglow.model.moglow import MoGlow


class FrameStep(nn.Module):
    """A MoGlow's frame step rearranged for frame-by-frame sampling (any of its conditioners);
    it draws no noise (the `Rollout` does). quantize: int8 dynamic quantisation of the
    conditioners' products (CPU only). The weights are a snapshot: build a new one after
    training more.

    Interface used by `Rollout`: `config`, `prior`, `begin`, `prepare(external_windows
    (n, tau+r+1, Da+g), level_shift) -> (projected (n, K, G), speech frames (n, 4, Da))` and the call
    `(past (B, tau, P), prepared_t (a row of each), style_t (B, S), z (B, P), state) -> (x_t
    (B, P), state)`, P = Dm - g sampled channels."""

    def __init__(self, model: MoGlow, quantize: bool = False):
        super().__init__()
        c = self.config = model.config
        self.prior = model.prior
        for name in ("speech_mean", "speech_std", "style_mean", "style_std"):
            self.register_buffer(name, getattr(model, name).detach().clone())
        self.dynamics = model.dynamics  # the linear prediction (None without), float even when quantized
        past, external = c.tau * c.pose_dim, c.speech_window * c.external_dim
        context = [*range(past), *range(past + external, c.control_dim)]  # past poses, style
        self.flow = FrameFlow(model.flow, [context, range(past, past + external)], quantize=quantize)

    def begin(self, batch_size: int, device="cpu") -> tuple:
        """The recurrent state before the first frame."""
        return self.flow.begin(batch_size, device)

    def _context(self, past, style_t, prepared_t):
        """(projected control (B, K, G), (linear prediction (B, P), log scale (B, 1)) or 0s) of
        the past poses (B, tau, P) and raw style (B, S), given the frame's `prepare` rows
        (projected (K, G) or (B, K, G), speech frames (4, Da) or (B, 4, Da))."""
        projected, frames = prepared_t
        style = (style_t - self.style_mean) / self.style_std if self.config.style_dim else None
        context = past.flatten(1) if style is None else torch.cat([past.flatten(1), style], dim=1)
        return self.flow.project(context, 0, projected), condition(self.dynamics, past, style, frames)

    @torch.inference_mode()
    def prepare(self, external_windows: torch.Tensor, level_shift: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """(projected control (n, K, G), standardised speech frames t-2 .. t+1 (n, 4, Da) for the
        dynamics, every channel shifted by `level_shift`, which shifts the drive's loudness and
        leaves its onsets: `LinearDynamics.level_shift`) of n frames' windows (n, tau+r+1, Da + g)
        of raw speech followed by the given standardised channels."""
        c = self.config
        da = c.speech_dim
        speech = (external_windows[..., :da] - self.speech_mean) / self.speech_std
        frames = speech[:, c.tau - 2 : c.tau - 2 + DRIVE_FRAMES] + level_shift
        if c.speech_window_centred:
            speech = centre_windows(speech, da)
        windows = torch.cat([speech, external_windows[..., da:]], dim=-1) if c.given_dim else speech
        return self.flow.project(windows.flatten(1), 1), frames

    @torch.inference_mode()
    def forward(self, past, prepared_t, style_t, z, state):
        """The pose x_t (B, P) for prior noise z (B, P), given the frame's `prepare` rows."""
        control, (mean, log_scale) = self._context(past, style_t, prepared_t)
        x, _, state = self.flow.reverse(z, control, state)
        return (x * log_scale.exp() if torch.is_tensor(log_scale) else x) + mean, state

    @torch.inference_mode()
    def log_likelihood(self, motion, speech, style) -> torch.Tensor:
        """log p(x_t | ...) in nats (B, N) of windows motion (B, W, Dm), raw speech (B, W, Da),
        raw style (B, W, S), frames tau .. W-r-1, state from zeros at frame tau: as
        `MoGlow.log_likelihood` (without data dropout), through these weights."""
        c = self.config
        batch, window = motion.shape[:2]
        frames = window - c.tau - c.lookahead
        state = self.begin(batch, motion.device)
        given, pose = motion[..., : c.given_dim], motion[..., c.given_dim :]
        external = torch.cat([speech, given], dim=-1)
        windows = external.unfold(1, c.speech_window, 1).transpose(-1, -2)[:, :frames]  # (B, N, W, Da + g)
        prepared = [p.unflatten(0, (batch, frames)) for p in self.prepare(windows.flatten(0, 1))]
        out = []
        for i in range(frames):
            t = c.tau + i
            row = [p[:, i] for p in prepared]
            control, (mean, log_scale) = self._context(
                pose[:, t - c.tau : t], style[:, t] if c.style_dim else None, row
            )
            if torch.is_tensor(log_scale):
                z, logdet, state = self.flow((pose[:, t] - mean) * (-log_scale).exp(), control, state)
                logdet = logdet - c.pose_dim * log_scale[:, 0]
            else:
                z, logdet, state = self.flow(pose[:, t] - mean, control, state)
            out.append(self.prior.log_prob(z) + logdet)
        return torch.stack(out, dim=1)
