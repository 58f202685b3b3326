"""The frame loop shared by offline and streaming synthesis.

Frame t is sampled from the model given the tau previous poses (the mean pose before the
start), the speech features of frames t-tau .. t+r (the first frame repeated before the
start, the last one after the end, as `MoGlow.sample` pads) and the style of frame t. Sample i
of a batch draws its noise from its own torch.Generator, one (1, P) draw per frame (P sampled channels), as
`MoGlow.sample` does at batch 1: so sample i does not depend on the batch size nor on the
other samples, and feeding the same features in any pieces gives the same poses.

Full body with a given root (FB-C, a model with config.given_dim = g > 0): the given channels
of each frame travel with its speech features, through the same window and padding, and only
the pose is sampled; the output frames carry the given channels first, as the features do.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

BLOCK_FRAMES = 256  # frames whose speech inputs are prepared in one product (bounds memory)


class FrameSampler:
    """Samples a batch of pose sequences frame by frame, carrying the recurrent state.

    sampler: a `fast.FastSampler` of the model; initial_pose: (Dm,) standardised features of
    the start pose; generators: one per sample (the batch size)."""

    def __init__(self, sampler, initial_pose: torch.Tensor, generators: Sequence[torch.Generator],
                 temperature: float = 1.0):
        self.sampler = sampler
        self.config = sampler.config
        self.generators = list(generators)
        self.temperature = float(temperature)
        batch = len(self.generators)
        start = initial_pose[self.config.given_dim :]
        self.past = start.reshape(1, 1, -1).expand(batch, self.config.tau, -1).clone()
        self.state = sampler.begin(batch, initial_pose.device)

    def prepare(self, external_windows: torch.Tensor) -> torch.Tensor:
        """Per-frame inputs of n frames' windows (n, tau + r + 1, Da + g) of speech and given."""
        return self.sampler.prepare(external_windows)

    def noise(self) -> torch.Tensor:
        """One frame's prior noise (B, P), P = Dm - g: a (1, P) draw from each sample's generator."""
        prior, past = self.sampler.prior, self.past
        draws = [prior.sample((1,), g, self.temperature, device=past.device, dtype=past.dtype)
                 for g in self.generators]
        return draws[0] if len(draws) == 1 else torch.cat(draws)

    @torch.inference_mode()
    def step(self, prepared_t: torch.Tensor, style_t: torch.Tensor, given_t: torch.Tensor) -> torch.Tensor:
        """One frame t. prepared_t: its row of `prepare` (frames t-tau .. t+r); style_t: (S,)
        raw style; given_t: (g,) the given channels of frame t. Returns the motion features
        x_t = [given_t, sampled pose], (B, Dm)."""
        batch = self.past.shape[0]
        pose, self.state = self.sampler.step(
            self.past, prepared_t, style_t.unsqueeze(0).expand(batch, -1), self.noise(), self.state
        )
        self.past = torch.cat([self.past[:, 1:], pose.unsqueeze(1)], dim=1)
        return torch.cat([given_t.expand(batch, -1), pose], dim=1)


class Rollout:
    """Takes speech feature frames in pieces of any size and samples every pose frame whose
    lookahead has arrived: frame t once speech frame t + r is known, the rest at `flush()`.

    style(start, stop) -> (stop - start, S) tensor gives the model's style input of frames
    [start, stop); given(start, stop) -> (stop - start, g) tensor their given standardised
    channels (the FB-C root), or given is None (g = 0). Both raise a MoglowError for frames
    they do not cover."""

    def __init__(self, sampler: FrameSampler, style, given=None):
        config = sampler.config
        if (given is None) != (config.given_dim == 0):
            raise ValueError(f"the model takes {config.given_dim} given channels: pass `given` exactly when that is > 0")
        self.sampler = sampler
        self.style = style
        self.given = given
        self.tau, self.lookahead, self.speech_dim = config.tau, config.lookahead, config.speech_dim
        self.frames_done = 0
        self.frames_received = 0
        self._window = None  # padded external frames t - tau onwards, (n, Da + g)
        self._last = None

    def push(self, speech: torch.Tensor) -> torch.Tensor:
        """Add speech feature frames (k, Da); returns the poses sampled now, (n, B, Dm)."""
        if len(speech) == 0:
            return self.empty()
        start, stop = self.frames_received, self.frames_received + len(speech)
        if self.given is not None:  # may raise for frames it does not cover: before any change
            speech = torch.cat([speech, self.given(start, stop).to(speech)], dim=1)
        self.frames_received = stop
        if self._window is None:
            self._window = speech[:1].expand(self.tau, -1)
        self._window = torch.cat([self._window, speech])
        self._last = speech[-1:]
        return self._emit()

    def flush(self) -> torch.Tensor:
        """End of speech: pad with the last frame and sample the remaining poses, (n, B, Dm)."""
        if self._last is None:
            return self.empty()
        self._window = torch.cat([self._window, self._last.expand(self.lookahead, -1)])
        return self._emit()

    def _emit(self) -> torch.Tensor:
        width = self.tau + self.lookahead + 1
        ready = len(self._window) - width + 1
        if ready <= 0:
            return self.empty()
        start = self.frames_done
        style = self.style(start, start + ready)
        windows = self._window.unfold(0, width, 1).transpose(1, 2)  # (ready, width, Da + g) views
        given_t = windows[:, self.tau, self.speech_dim :]  # each frame's own given channels, (ready, g)
        poses = []
        for block in range(0, ready, BLOCK_FRAMES):
            prepared = self.sampler.prepare(windows[block : block + BLOCK_FRAMES])
            poses += [self.sampler.step(row, style[i], given_t[i]) for i, row in enumerate(prepared, start=block)]
        self._window = self._window[ready:]
        self.frames_done += ready
        return torch.stack(poses)

    def empty(self) -> torch.Tensor:
        """No pose frames: a (0, B, Dm) tensor."""
        past = self.sampler.past
        return past.new_zeros(0, past.shape[0], self.sampler.config.motion_dim)
