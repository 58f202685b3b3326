"""The control of MoGlow: what frame t is conditioned on, built one way for training windows
and for single frames alike.

Layout of the flow's control c_t (C = tau*P + (tau+r+1)*A + S channels), oldest frame first
within each block:
    [x_{t-tau}, ..., x_{t-1} | a_{t-tau}, ..., a_{t+r} | s_t]
x are the P sampled pose channels and a the A external channels of a frame: its standardised
speech features (or, with flow_speech = "timing", its loudness and onset strength:
`timing_windows`), followed, for a model with g given channels (FB-C's root motion), by those
(a_k = [speech_k, given_k], A = Da + g, or 2 + g). The external window does not depend on the samples,
so a sampler builds it for many frames ahead (`External`), and the past poses and style at
each frame (`Control`). The linear dynamics' context comes with them (`Control.dynamics`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from moglow.audio.features import onset_strength

Generators = torch.Generator | Sequence[torch.Generator] | None


@dataclass
class External:
    """The sample-independent part of n frames' controls: `flow` (..., (tau+r+1)*A) the
    flattened external windows as the flow reads them (or a frame flow's projection of them:
    `moglow.flows.frames`), `speech` (..., 4, Da) standardised speech frames t-2 .. t+1 for the
    dynamics' drive (None without it). `row(i)` is frame i's."""

    flow: torch.Tensor
    speech: torch.Tensor | None = None

    def row(self, i: int) -> External:
        return External(self.flow[i], None if self.speech is None else self.speech[i])


@dataclass
class Control:
    """The control of frames (...): `past` (..., tau*P) flattened past poses, `external`
    (`External.flow`), `style` (..., S) standardised (None when S = 0), and `dynamics` the
    linear dynamics' context (None without them)."""

    past: torch.Tensor
    external: torch.Tensor
    style: torch.Tensor | None
    dynamics: torch.Tensor | None

    def context(self) -> torch.Tensor:
        """[past poses | style] (..., tau*P + S): the channels known only at the frame."""
        return self.past if self.style is None else torch.cat([self.past, self.style.to(self.past)], dim=-1)

    def joined(self) -> torch.Tensor:
        """c_t (..., C) in the layout of the module doc (external not projected)."""
        blocks = [self.past, self.external] + ([] if self.style is None else [self.style.to(self.past)])
        return torch.cat(blocks, dim=-1)


def groups(tau: int, pose_dim: int, external_dim: int, window: int, style_dim: int) -> list[list[int]]:
    """The control's channel groups for a frame flow: [past poses and style, external window]."""
    past, external = tau * pose_dim, window * external_dim
    return [[*range(past), *range(past + external, past + external + style_dim)], list(range(past, past + external))]


def uniform(shape: tuple[int, ...], generator: Generators, device: torch.device) -> torch.Tensor:
    """U(0, 1) float32 samples of `shape` (B, ...): from one generator, or with a sequence of B
    generators item b's from generator b (so an item's draws do not depend on which batch,
    micro-batch or process it is in); on the generators' device (None: `device`)."""
    if generator is None or isinstance(generator, torch.Generator):
        device = generator.device if generator is not None else device
        return torch.rand(shape, generator=generator, device=device)
    if len(generator) != shape[0]:
        raise ValueError(f"{len(generator)} generators for a batch of {shape[0]}")
    return torch.stack([torch.rand(shape[1:], generator=g, device=g.device) for g in generator])


def drop_frames(frames: torch.Tensor, p: float, generator: Generators = None) -> torch.Tensor:
    """Data dropout: zero each frame of a control block with probability p.

    frames: (B, N, L, D), L lags of D channels (past poses, or a speech window). One Bernoulli
    draw per (batch, frame, lag) from `generator` (see `uniform`); no rescaling (inputs are
    standardised, so zero is the mean).
    """
    if p <= 0.0:
        return frames
    keep = uniform(frames.shape[:-1] + (1,), generator, frames.device) >= p
    return frames * keep.to(device=frames.device, dtype=frames.dtype)


def centre_windows(windows: torch.Tensor, channels: int) -> torch.Tensor:
    """Speech windows (..., L, A) with each of their first `channels` channels (the speech, not
    the given ones) minus its mean over the window's L frames: a constant offset of a channel
    (in log-mel: another microphone, room or loudness) leaves the result unchanged."""
    speech = windows[..., :channels]
    centred = speech - speech.mean(dim=-2, keepdim=True)
    return torch.cat([centred, windows[..., channels:]], dim=-1) if channels < windows.shape[-1] else centred


def timing_windows(windows: torch.Tensor, channels: int) -> torch.Tensor:
    """Speech windows (..., L, A) with their first `channels` channels (standardised speech)
    replaced by two timing channels per frame: the loudness (their mean) and the onset
    strength (their mean rise over the window's frame before; 0 at its first frame), so
    (..., L, 2 + A - channels): when and how strongly someone speaks, not how the voice sounds."""
    speech = windows[..., :channels]
    loudness = speech.mean(dim=-1, keepdim=True)
    rise = onset_strength(speech[..., :-1, :], speech[..., 1:, :])[..., None] / channels
    onset = torch.cat([torch.zeros_like(rise[..., :1, :]), rise], dim=-2)
    return torch.cat([loudness, onset, windows[..., channels:]], dim=-1)


def window_blocks(
    motion: torch.Tensor, speech: torch.Tensor, style: torch.Tensor | None, tau: int, lookahead: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Per-frame control blocks of windows, as strided views (no copies).

    motion (B, W, P), speech (B, W, A), style (B, W, S) or None, for target frames
    t = tau .. W-r-1 (N = W - tau - r of them) -> past (B, N, tau, P), speech windows
    (B, N, tau+r+1, A), style at t (B, N, S) or None.
    """
    window = motion.shape[1]
    n = window - tau - lookahead
    if n < 1:
        raise ValueError(f"windows of {window} frames are too short for tau={tau} and lookahead={lookahead}")
    if speech.shape[1] != window or (style is not None and style.shape[1] != window):
        raise ValueError(f"motion, speech and style windows differ in length: {motion.shape}, {speech.shape}")
    # unfold gives (B, N, D, size); transposing the last two gives frame-major blocks.
    past = motion[:, : tau + n - 1].unfold(1, tau, 1).transpose(-1, -2)
    speech_windows = speech.unfold(1, tau + lookahead + 1, 1).transpose(-1, -2)
    style_t = None if style is None else style[:, tau : tau + n]
    return past, speech_windows, style_t
