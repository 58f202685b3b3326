"""MoGlow: p(x_t | x_{t-tau..t-1}, a_{t-tau..t+r}, s_t, h_t) as a recurrent Glow flow.

Poses x are standardised motion features (B, T, Dm). Speech a (B, T, Da) and style s (B, T, S)
come in their own units (log-mel, style units) and are standardised inside the model by the
buffers set with `set_normalisation` (the training split's mean and std, saved in the state
dict), so callers pass raw features. The recurrent state h is passed in and returned.

With config.given_dim = g > 0 (the paper's FB-C), the first g motion channels are not
modelled: they are given, enter the control next to the speech, and only the other
Dm - g channels (the pose) are sampled. Methods still take and return whole motion features.

With config.linear_dynamics, the flow models the residual x_t - m_t of a linear prediction
m_t = W [x_{t-tau..t-1}, s_t] + b from the (never dropped-out) past poses and the standardised
style (`moglow.model.dynamics`; fitted by `fit_dynamics` before training, then trained); with
config.dynamics_style_interaction it also takes the products of the style and the past
movements, so the style changes how the motion continues; with config.speech_dynamics the
speech's loudness and onsets enter the prediction and scale its residual (the flow models
(x_t - m_t) exp(-g . d_t), with config.dynamics_style_scale exp(-g . [d_t, s_t]); `moglow.model.dynamics`).

With config.speech_window_centred, each frame's standardised speech window enters the control
minus its own mean per channel (`moglow.model.control.centre_windows`).
"""

from __future__ import annotations

from contextlib import contextmanager

import torch
from torch import nn

from moglow.flows import FlowStack, GaussianPrior, StudentTPrior, cached_weights, data_init
from moglow.model.config import MoGlowConfig
from moglow.model.control import Generators, assemble, centre_windows, drop_frames, window_blocks
from moglow.model.dynamics import (
    DRIVE_FRAMES,
    LinearDynamics,
    condition,
    fit_gate,
    fit_least_squares,
    loudness_levels,
    sequence_drive,
)


class MoGlow(nn.Module):
    """The MoGlow network of `config`; initial weights drawn with `generator` (seed or Generator)."""

    def __init__(self, config: MoGlowConfig, generator: int | torch.Generator | None = None):
        super().__init__()
        if not config.is_sized:
            raise ValueError("config has no motion_dim and speech_dim: give its feature sizes (MoGlowConfig.sized)")
        self.config = config
        c = config
        self.flow = FlowStack(
            c.pose_dim,
            c.control_dim,
            c.num_steps,
            conditioner=c.conditioner,
            hidden=c.hidden,
            layers=c.conditioner_layers,
            linear=c.linear,
            generator=generator,
        )
        self.prior = GaussianPrior(c.pose_dim) if c.prior == "gaussian" else StudentTPrior(c.pose_dim, c.student_t_dof)
        self.dynamics = (  # zero: no prediction until fit_dynamics
            LinearDynamics(
                c.tau, c.pose_dim, c.style_dim, c.dynamics_style_interaction, c.speech_dynamics, c.dynamics_style_scale
            )
            if c.linear_dynamics
            else None
        )
        self.register_buffer("speech_mean", torch.zeros(c.speech_dim))
        self.register_buffer("speech_std", torch.ones(c.speech_dim))
        self.register_buffer("style_mean", torch.zeros(c.style_dim))
        self.register_buffer("style_std", torch.ones(c.style_dim))

    @torch.no_grad()
    def set_normalisation(self, speech_mean, speech_std, style_mean=(), style_std=()) -> None:
        """Per-channel mean and std of the raw speech (Da,) and style (S,) inputs."""
        for name, value in (
            ("speech_mean", speech_mean),
            ("speech_std", speech_std),
            ("style_mean", style_mean),
            ("style_std", style_std),
        ):
            buffer = getattr(self, name)
            value = torch.as_tensor(value, dtype=buffer.dtype).reshape(-1)
            if value.shape != buffer.shape:
                raise ValueError(f"{name} has {value.numel()} channels, the model {buffer.numel()}")
            buffer.copy_(value)

    def _speech(self, speech: torch.Tensor) -> torch.Tensor:
        return (speech - self.speech_mean) / self.speech_std

    def split(self, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(given (..., g), pose (..., Dm - g)) channels of motion features (..., Dm)."""
        g = self.config.given_dim
        return motion[..., :g], motion[..., g:]

    def _external(self, speech: torch.Tensor, given: torch.Tensor | None) -> torch.Tensor:
        """Standardised speech (..., Da) with the given standardised channels (..., g) appended."""
        g = self.config.given_dim
        speech = self._speech(speech)
        if given is None and g:
            raise ValueError(f"this model takes its first {g} motion channels as inputs: pass them as `given`")
        if given is not None and given.shape[-1] != g:
            raise ValueError(f"`given` has {given.shape[-1]} channels; this model takes {g} (config.given_dim)")
        return torch.cat([speech, given.to(speech).expand(*speech.shape[:-1], -1)], dim=-1) if g else speech

    def _style(self, style: torch.Tensor | None) -> torch.Tensor | None:
        if self.config.style_dim == 0:
            return None
        return (style - self.style_mean) / self.style_std

    def conditioning(self, motion, speech, style, dropout: bool = False, generator: Generators = None) -> torch.Tensor:
        """Controls (B, W - tau - r, C) of target frames tau .. W-r-1 of windows motion (B, W, Dm),
        speech (B, W, Da), style (B, W, S) (None or S = 0 for speech only); `dropout` applies
        data dropout (probability config.data_dropout per past pose frame, config.speech_dropout
        per speech window frame) drawn with `generator` (one, or one per window: see
        `moglow.model.control.uniform`)."""
        return self._control(motion, speech, style, dropout, generator)[0]

    def _control(self, motion, speech, style, dropout=False, generator=None):
        """(controls (B, N, C), the dynamics' (prediction (B, N, P), log scale (B, N, 1)) or 0s)
        of windows' target frames."""
        c = self.config
        given, pose = self.split(motion)
        style = self._style(style)
        past, windows, style_t = window_blocks(pose, self._external(speech, given), style, c.tau, c.lookahead)
        dynamics = self.dynamics_of(past, style_t, windows)
        windows = self._centred(windows)
        if dropout:
            windows = drop_frames(windows, c.speech_dropout, generator)
        cond = assemble(past, windows, style_t, dropout=c.data_dropout if dropout else 0.0, generator=generator)
        return cond, dynamics

    def _centred(self, windows: torch.Tensor) -> torch.Tensor:
        """Standardised external windows (..., tau+r+1, A), their speech centred per window when
        config.speech_window_centred."""
        return centre_windows(windows, self.config.speech_dim) if self.config.speech_window_centred else windows

    def dynamics_of(self, past, style, windows) -> tuple:
        """(linear prediction m_t (..., P), log scale of the residual (..., 1)) of the next pose
        from past poses (..., tau, P), standardised style (..., S) (or None) and standardised
        external windows (..., tau+r+1, A) (not centred; None without speech_dynamics); (0, 0)
        for a model without linear_dynamics, a log scale of 0 without speech_dynamics."""
        tau = self.config.tau
        frames = None if windows is None else windows[..., tau - 2 : tau - 2 + DRIVE_FRAMES, : self.config.speech_dim]
        return condition(self.dynamics, past, style, frames)

    @torch.no_grad()
    def level_shift(self, speech: torch.Tensor) -> float:
        """The speech drive's loudness shift for a whole recording's raw speech features (T, Da)
        (`LinearDynamics.level_shift`): 0 without speech_dynamics."""
        if self.dynamics is None or not self.dynamics.speech:
            return 0.0
        return self.dynamics.level_shift(self._speech(speech.to(self.speech_mean)))

    @torch.no_grad()
    def fit_dynamics(self, sequences, ridge: float = 1e-6) -> None:
        """Least-squares fit of the linear prediction (and with speech_dynamics the drive's
        standardisation, the gate and the speech levels) on sequences of (motion (T, Dm), raw speech (T, Da), raw
        style (T, S) or None) features, e.g. the whole training split; no-op without
        linear_dynamics."""
        if self.dynamics is None:
            return
        triples, speeches = [], []
        for motion, speech, style in sequences:
            speeches.append(self._speech(speech) if self.dynamics.speech else None)
            drive = None if speeches[-1] is None else sequence_drive(speeches[-1])
            triples.append((self.split(motion)[1], None if style is None else self._style(style), drive))
        if self.dynamics.speech:
            drives = torch.cat([d for _, _, d in triples])
            self.dynamics.drive_mean.copy_(drives.mean(0))
            self.dynamics.drive_std.copy_(drives.std(0).clamp_min(1e-6))
            self.dynamics.levels.copy_(loudness_levels(torch.cat(speeches)))
            triples = [(p, s, (d - self.dynamics.drive_mean) / self.dynamics.drive_std) for p, s, d in triples]
        tau, interaction = self.config.tau, self.dynamics.interaction
        weight, bias = fit_least_squares(triples, tau, ridge, interaction)
        self.dynamics.weight.copy_(weight)
        self.dynamics.bias.copy_(bias)
        if self.dynamics.speech:
            self.dynamics.gate.copy_(fit_gate(triples, tau, weight, bias, interaction, self.dynamics.style_scale))

    def log_likelihood(
        self, motion, speech, style, dropout: bool = False, generator: Generators = None
    ) -> torch.Tensor:
        """log p(x_t | ...) in nats, (B, N), for frames t = tau .. W-r-1 (teacher forcing; the
        recurrent state starts from zeros at frame tau of each window)."""
        c = self.config
        cond, (mean, log_scale) = self._control(motion, speech, style, dropout, generator)
        x = self.split(motion)[1][:, c.tau : c.tau + cond.shape[1]]
        z, logdet, _ = self.flow(_residual(x, mean, log_scale), cond)
        return self.prior.log_prob(z.float()) + logdet.float() - c.pose_dim * _squeezed(log_scale)

    @torch.no_grad()
    def data_init(self, motion, speech, style) -> int:
        """Data-dependent ActNorm initialisation on a batch of windows (no data dropout);
        returns the number of ActNorms initialised (0 if all already were)."""
        c = self.config
        cond, (mean, log_scale) = self._control(motion, speech, style)
        return data_init(
            self.flow, _residual(self.split(motion)[1][:, c.tau : c.tau + cond.shape[1]], mean, log_scale), cond
        )

    def begin(self, batch_size: int, device: torch.device | str = "cpu") -> tuple:
        """The recurrent state before the first frame: zeros, one entry per flow step."""
        c = self.config
        device = torch.device(device)

        def zeros():
            return torch.zeros(c.conditioner_layers, batch_size, c.hidden, device=device)

        if c.conditioner == "lstm":
            return tuple((zeros(), zeros()) for _ in range(c.num_steps))
        if c.conditioner == "gru":
            return tuple((zeros(),) for _ in range(c.num_steps))
        return (None,) * c.num_steps

    def frame_control(self, past, speech_window, style_t, given_window=None) -> torch.Tensor:
        """The control (B, 1, C) of one frame t: past (B, tau, Dm - g) poses t-tau .. t-1, raw
        speech_window (B, tau+r+1, Da) and the standardised given_window (B, tau+r+1, g) (None
        when g = 0) of frames t-tau .. t+r, raw style_t (B, S) (or None)."""
        style = self._style(None if style_t is None else style_t[:, None])
        return assemble(past[:, None], self._centred(self._external(speech_window, given_window))[:, None], style)

    def step(
        self,
        past,
        speech_window,
        style_t,
        state,
        generator: torch.Generator | None = None,
        temperature: float = 1.0,
        given_window=None,
    ) -> tuple[torch.Tensor, tuple]:
        """Sample pose x_t (B, Dm - g) given `frame_control`'s inputs and the state from `begin`
        or the previous step; returns (x_t, new state). Draws one (B, Dm - g) noise tensor from
        `generator`. For loops over frames, run inside `sampling()`."""
        cond = self.frame_control(past, speech_window, style_t, given_window)
        mean, log_scale = self.dynamics_of(past, self._style(style_t), self._speech(speech_window))
        z = self.prior.sample((cond.shape[0], 1), generator, temperature, device=cond.device, dtype=cond.dtype)
        x, _, state = self.flow.reverse(z, cond, state)
        return _unresidual(x[:, 0], mean, log_scale), state

    @contextmanager
    def sampling(self):
        """Within the block, the invertible linear maps compute their weights and inverses once
        (parameters must not change); use around frame-by-frame `step` calls."""
        with cached_weights(self.flow):
            yield self


def _residual(x, mean, log_scale):
    """What the flow models: (x - m) exp(-log scale) (x - 0 without dynamics)."""
    return (x - mean) * torch.exp(-log_scale) if torch.is_tensor(log_scale) else x - mean


def _unresidual(u, mean, log_scale):
    """The pose of residual u: m + u exp(log scale), the inverse of `_residual`."""
    return u * torch.exp(log_scale) + mean if torch.is_tensor(log_scale) else u + mean


def _squeezed(log_scale):
    """(..., 1) log scale as (...), or 0."""
    return log_scale[..., 0] if torch.is_tensor(log_scale) else 0.0
