"""MoGlow: p(x_t | x_{t-tau..t-1}, a_{t-tau..t+r}, s_t, h_t) as a recurrent Glow flow.

Poses x are standardised motion features (B, T, Dm). Speech a (B, T, Da) and style s (B, T, S)
come in their own units (log-mel, style units) and are standardised inside the model by the
buffers set with `set_normalisation` (the training split's mean and std, saved in the state
dict), so callers pass raw features. The recurrent state h is passed in and returned.

The density is a chain of transforms, each returning its log-determinant:

    x_t --dynamics--> u_t --Glow steps (FlowStack)--> z_t ~ prior

`dynamics` is `LinearDynamics` with config.linear_dynamics (a conditional affine transform
for small corpora, `moglow.model.dynamics`), else the identity. Both directions read one
control per frame (`moglow.model.control`): `log_likelihood` builds it for training windows,
`step` for one frame of a sampler, from the same two parts (`external`, `control`).
`step` runs the flow through a frame flow (`frame_flow`): the compiled `FrameFlow` (float32
or int8), or the reference `StackFrames` over the same weights.

With config.given_dim = g > 0 (the paper's FB-C), the first g motion channels are not
modelled: they are given, enter the control next to the speech, and only the other
Dm - g channels (the pose) are sampled.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch
from torch import nn

from moglow.flows import (
    FlowStack,
    FrameFlow,
    GaussianPrior,
    Identity,
    StackFrames,
    StudentTPrior,
    cached_weights,
    data_init,
    sequence_forward,
)
from moglow.model.config import MoGlowConfig
from moglow.model.control import (
    Control,
    External,
    Generators,
    centre_windows,
    drop_frames,
    groups,
    timing_windows,
    window_blocks,
)
from moglow.model.dynamics import DRIVE_FRAMES, LinearDynamics, fit_gate, fit_least_squares

FRAME_FLOWS = ("fast", "int8", "reference")  # `MoGlow.frame_flow` kinds


class MoGlow(nn.Module):
    """The MoGlow network of `config`; initial weights drawn with `generator` (seed or Generator)."""

    def __init__(self, config: MoGlowConfig, generator: int | torch.Generator | None = None):
        super().__init__()
        if not config.is_sized:
            raise ValueError("config has no motion_dim and speech_dim: give its feature sizes (MoGlowConfig.sized)")
        self.config = c = config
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
        self.dynamics = (
            LinearDynamics(c.tau, c.pose_dim, c.style_dim, *c.dynamics_parts) if c.linear_dynamics else Identity()
        )
        self.register_buffer("speech_mean", torch.zeros(c.speech_dim))
        self.register_buffer("speech_std", torch.ones(c.speech_dim))
        self.register_buffer("style_mean", torch.zeros(c.style_dim))
        self.register_buffer("style_std", torch.ones(c.style_dim))
        # the prior's scale at temperature 1 (`moglow.training.motion_check.MotionCheck.calibrate`); the density is unchanged
        self.sampling_scale = 1.0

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

    def split(self, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(given (..., g), pose (..., Dm - g)) channels of motion features (..., Dm)."""
        g = self.config.given_dim
        return motion[..., :g], motion[..., g:]

    @property
    def matches_level(self) -> bool:
        """Whether `match_level` moves a recording's features (the dynamics read its absolute
        loudness, which is not already relative to the recording's level)."""
        return self.config.speech_dynamics and self.config.speech_level_matched

    def standardised_speech(self, speech: torch.Tensor) -> torch.Tensor:
        """Raw speech features (..., Da) standardised by the training split's statistics."""
        return (speech - self.speech_mean) / self.speech_std

    def _style(self, style: torch.Tensor | None) -> torch.Tensor | None:
        """Raw style (..., S) standardised; None when S = 0."""
        return None if self.config.style_dim == 0 else (style - self.style_mean) / self.style_std

    def _drive_slice(self, windows: torch.Tensor) -> torch.Tensor | None:
        """The speech frames t-2 .. t+1 (..., 4, Da) that the dynamics' drive reads, of windows
        (..., tau+r+1, Da + g); None without the drive."""
        c = self.config
        return windows[..., c.tau - 2 : c.tau - 2 + DRIVE_FRAMES, : c.speech_dim] if c.speech_dynamics else None

    def _drive_frames(self, windows: torch.Tensor) -> torch.Tensor | None:
        """`_drive_slice` of raw windows, standardised."""
        frames = self._drive_slice(windows)
        return None if frames is None else self.standardised_speech(frames)

    # -- the control -------------------------------------------------------------------------
    def external(self, windows: torch.Tensor, dropout: float = 0.0, generator: Generators = None) -> External:
        """The `External` part of the controls of frames whose windows (..., tau+r+1, Da + g)
        hold raw speech followed by the given standardised channels of frames t-tau .. t+r;
        `dropout`: the probability that a frame of a window enters the flow as zeros
        (speech dropout; (B, N, ...) windows)."""
        c = self.config
        if windows.shape[-2:] != (c.speech_window, c.external_dim):
            raise ValueError(
                f"external windows of shape {tuple(windows.shape)}: this model reads (..., {c.speech_window}, "
                f"{c.external_dim}) (tau + r + 1 frames of {c.speech_dim} speech and {c.given_dim} given channels)"
            )
        speech = self.standardised_speech(windows[..., : c.speech_dim])
        return self._external(self._with_given(speech, windows[..., c.speech_dim :]), dropout, generator)

    def _with_given(self, speech: torch.Tensor, given: torch.Tensor) -> torch.Tensor:
        """Standardised speech (..., Da) followed by the given channels (..., g) when g > 0."""
        return torch.cat([speech, given.to(speech)], dim=-1) if self.config.given_dim else speech

    def _external(self, windows: torch.Tensor, dropout: float, generator: Generators) -> External:
        """`external` of windows whose speech is standardised already."""
        c = self.config
        if c.flow_speech == "bands":
            flow, levels = windows, c.speech_dim
        elif c.flow_speech == "timing":  # the loudness (the first channel) is the level to centre
            flow, levels = timing_windows(windows, c.speech_dim), 1
        else:  # no speech: the given channels alone
            flow, levels = windows[..., c.speech_dim :], 0
        if c.speech_window_centred and levels:
            flow = centre_windows(flow, levels)
        return External(drop_frames(flow, dropout, generator).flatten(-2), self._drive_slice(windows))

    def control(
        self,
        past: torch.Tensor,
        external: External,
        style: torch.Tensor | None,
        dropout: float = 0.0,
        generator: Generators = None,
    ) -> Control:
        """The `Control` of frames from their past poses (..., tau, P), external part and raw
        style (..., S) (None when S = 0); `dropout`: data dropout of the past poses in the
        flow's control ((B, N, ...) frames; the dynamics see them whole)."""
        style = self._style(style)
        dynamics = self.dynamics.context(past, style, external.speech) if self.config.linear_dynamics else None
        dropped = drop_frames(past, dropout, generator) if dropout else past
        return Control(dropped.flatten(-2), external.flow, style, dynamics)

    def _blocks(self, motion, speech, style, dropout: bool, generator: Generators):
        """(past poses (B, N, tau, P), `External`, raw style (B, N, S) or None, poses (B, N, P))
        of the target frames tau .. W-r-1 of windows motion (B, W, Dm), raw speech (B, W, Da),
        raw style (B, W, S) (None or S = 0 for none); `dropout`: with speech dropout."""
        c = self.config
        given, pose = self.split(motion)
        external = self._with_given(self.standardised_speech(speech), given)  # standardised, then windowed
        past, windows, style_t = window_blocks(pose, external, style if c.style_dim else None, c.tau, c.lookahead)
        ext = self._external(windows, c.speech_dropout if dropout else 0.0, generator)
        return past, ext, style_t, pose[:, c.tau : c.tau + past.shape[1]]

    def window_control(
        self, motion, speech, style, dropout: bool = False, generator: Generators = None
    ) -> tuple[Control, torch.Tensor]:
        """(controls, poses (B, N, P)) of the target frames of windows (as `_blocks`)."""
        past, external, style_t, x = self._blocks(motion, speech, style, dropout, generator)
        control = self.control(past, external, style_t, self.config.data_dropout if dropout else 0.0, generator)
        return control, x

    # -- density ---------------------------------------------------------------------------
    def log_likelihood(
        self, motion, speech, style, dropout: bool = False, generator: Generators = None, frames=None
    ) -> torch.Tensor:
        """log p(x_t | ...) in nats, (B, N), for frames t = tau .. W-r-1 of windows (teacher
        forcing; the recurrent state starts from zeros at frame tau of each window). dropout:
        data dropout (config.data_dropout per past pose frame, config.speech_dropout per
        speech window frame) drawn with `generator` (one, or one per window:
        `moglow.model.control.uniform`); frames: a `frame_flow` to run the flow through frame by
        frame (e.g. the int8 one; scoring only, no gradient), None: the FlowStack over the whole
        window."""
        control, x = self.window_control(motion, speech, style, dropout, generator)
        u, logdet_dynamics, _ = self.dynamics(x, control.dynamics)
        if frames is None:
            z, logdet, _ = self.flow(u, control.joined())
        else:
            z, logdet = sequence_forward(frames, u, [control.context(), control.external])
        return self.prior.log_prob(z.float()) + logdet.float() + logdet_dynamics.float()

    @torch.no_grad()
    def data_init(self, motion, speech, style) -> int:
        """Data-dependent ActNorm initialisation on a batch of windows (no data dropout);
        returns the number of ActNorms initialised (0 if all already were)."""
        control, x = self.window_control(motion, speech, style, False, None)
        return data_init(self.flow, self.dynamics(x, control.dynamics)[0], control.joined())

    @torch.no_grad()
    def fit_dynamics(self, sequences, ridge: float = 1e-6) -> None:
        """Least-squares fit of the linear dynamics (with the speech drive also its
        standardisation, the gate and the speech levels) on sequences of (motion (T, Dm), raw
        speech (T, Da), raw style (T, S) or None) features, e.g. the whole training split, in
        float64 (as `_fit_blocks` forms the rows), one sequence at a time; each sequence's end
        padded as the rollout pads it. No-op without linear_dynamics."""
        dynamics, c = self.dynamics, self.config
        if not c.linear_dynamics:
            return
        sequences = list(sequences)
        if dynamics.speech:  # over every frame, padded as the rollout pads (in the inputs' precision)
            speech = torch.cat([self.standardised_speech(s) for _, s, _ in sequences])
            dynamics.fit_drive(speech, torch.cat([self._rollout_drive_frames(s) for _, s, _ in sequences]))
        sequences = [seq for seq in sequences if len(seq[0]) > c.tau]

        def rows():
            for seq in sequences:
                past, frames, style, x = self._fit_blocks(seq)
                yield dynamics.context(past, self._style(style), frames), x

        weight, bias = fit_least_squares(rows(), dynamics.in_features, ridge)
        dynamics.weight.copy_(weight)
        dynamics.bias.copy_(bias)
        if dynamics.scale:
            dynamics.gate.copy_(fit_gate(rows(), weight, bias))

    def _rollout_drive_frames(self, speech: torch.Tensor) -> torch.Tensor:
        """The drive frames (T, 4, Da) of every frame of raw speech (T, Da), its first frame
        repeated before the start and its last after the end, as the rollout pads them."""
        c = self.config
        padded = torch.cat([speech[:1].expand(c.tau, -1), speech, speech[-1:].expand(c.lookahead, -1)])
        return self._drive_frames(padded.unfold(0, c.speech_window, 1).transpose(-1, -2))

    def _fit_blocks(self, sequence):
        """(past poses (N, tau, P) in float64, drive frames (N, 4, Da) or None, raw style (N, S)
        or None, poses (N, P) in float64) of frames tau .. T-1 of a sequence (motion, speech,
        style), the speech and style in their own precision (the poses are exact in float64;
        the context's products are formed in float64)."""
        c = self.config
        motion, speech, style = (None if x is None else _padded(x, c.lookahead)[None] for x in sequence)
        given, pose = self.split(motion.double())
        external = self._with_given(speech, given)
        past, windows, style_t = window_blocks(pose, external, style if c.style_dim else None, c.tau, c.lookahead)
        style_t = None if style_t is None else style_t[0]
        return past[0], self._drive_frames(windows[0]), style_t, pose[0, c.tau : c.tau + past.shape[1]]

    # -- sampling ----------------------------------------------------------------------------
    def frame_flow(self, kind: str = "fast") -> FrameFlow | StackFrames:
        """The flow for `step` and frame-by-frame scoring, grouped [past poses and style,
        external window]: "fast" the compiled `FrameFlow`, "int8" the same with int8 products
        (CPU only), "reference" `StackFrames` (the FlowStack itself). A FrameFlow is a snapshot
        of the weights: make a new one after training more."""
        c = self.config
        grouped = groups(c.tau, c.pose_dim, c.flow_external_dim, c.speech_window, c.style_dim)
        if kind == "reference":
            return StackFrames(self.flow, grouped)
        if kind not in FRAME_FLOWS:
            raise ValueError(f"unknown frame flow {kind!r}: use one of {', '.join(FRAME_FLOWS)}")
        return FrameFlow(self.flow, grouped, quantize=kind == "int8")

    @torch.inference_mode()
    def prepare(self, windows: torch.Tensor, frames) -> External:
        """The `External` part of n frames' controls for `step` through `frames`: windows
        (n, tau+r+1, Da + g) as `external` takes them, their flow part projected."""
        external = self.external(windows)
        return External(frames.project(external.flow, 1), external.speech)

    @torch.inference_mode()
    def step(self, past, external: External, style, z, state, frames) -> tuple[torch.Tensor, torch.Tensor, tuple]:
        """One frame: the pose x_t (B, P) of prior noise z (B, P), given past poses (B, tau, P),
        the frame's row of `prepare` (`External.row`), raw style (B, S) (None when S = 0) and
        the state (`frames.begin` or the previous step's); returns (x_t, log|det| (B,) of the
        map z -> x_t, new state)."""
        control = self.control(past, external, style)
        u, logdet, state = frames.reverse(z, frames.project(control.context(), 0, external.flow), state)
        x, logdet_dynamics, _ = self.dynamics.reverse(u, control.dynamics)
        return x, logdet + logdet_dynamics, state

    @contextmanager
    def sampling(self):
        """Within the block, the invertible linear maps compute their weights and inverses once
        (parameters must not change): around `step` loops through the reference frame flow."""
        with cached_weights(self.flow):
            yield self

    @torch.no_grad()
    def match_level(self, speech: torch.Tensor, shift: float | None = None) -> tuple[torch.Tensor, float]:
        """(speech features (T, Da) at the training speech's level, the shift): raw features of
        a whole recording moved by its loudness shift (`LinearDynamics.level_shift`, in
        standardised units; given `shift`, that one, e.g. for the chunks of a stream): the model
        hears every recording at its training speech's level. The drive reads the loudness;
        the flow's speech windows see the move too unless they are centred (then it cancels).
        Speech unchanged and 0 for a model whose dynamics do not read the speech."""
        if not self.matches_level:
            return speech, 0.0
        if shift is None:
            shift = self.dynamics.level_shift(self.standardised_speech(speech.to(self.speech_mean)))
        return speech + (float(shift) * self.speech_std).to(speech), float(shift)


def _padded(x: torch.Tensor | None, frames: int) -> torch.Tensor | None:
    """x (T, F) with its last frame repeated `frames` times (None stays None)."""
    return None if x is None else torch.cat([x, x[-1:].expand(frames, -1)])
