"""The frame loop shared by offline and streaming synthesis.

Frame t is sampled from the model given the tau previous poses (the mean pose before the
start), the speech features of frames t-tau .. t+r (the first frame repeated before the
start, the last one after the end, as `MoGlow.sample` pads) and the style of frame t. Sample i
of a batch draws its noise from its own torch.Generator, one (1, Dm) draw per frame, as
`MoGlow.sample` does at batch 1: so sample i does not depend on the batch size nor on the
other samples, and feeding the same features in any pieces gives the same poses.

Full body with a given root (FB-C): after each step the root feature columns of the sampled
pose are overwritten with the given root features of that frame, so the following frames are
conditioned on the given root motion and the output carries it exactly; the body of frame t
itself is drawn jointly with a root that is then discarded.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

BLOCK_FRAMES = 256  # frames whose speech inputs are prepared in one product (bounds memory)


class FrameSampler:
    """Samples a batch of pose sequences frame by frame, carrying the recurrent state.

    sampler: a `fast.FastSampler` of the model; initial_pose: (Dm,) standardised features of
    the start pose; generators: one per sample (the batch size); root_columns: indices of the
    root features in the pose vector (FB-C), or None."""

    def __init__(self, sampler, initial_pose: torch.Tensor, generators: Sequence[torch.Generator],
                 temperature: float = 1.0, root_columns: list[int] | None = None):
        self.sampler = sampler
        self.config = sampler.config
        self.generators = list(generators)
        self.temperature = float(temperature)
        self.root_columns = root_columns
        batch = len(self.generators)
        self.past = initial_pose.reshape(1, 1, -1).expand(batch, self.config.tau, -1).clone()
        self.state = sampler.begin(batch, initial_pose.device)

    def prepare(self, speech_windows: torch.Tensor) -> torch.Tensor:
        """Per-frame speech inputs of n frames' speech windows (n, tau + r + 1, Da)."""
        return self.sampler.prepare(speech_windows)

    def noise(self) -> torch.Tensor:
        """One frame's prior noise (B, Dm): a (1, Dm) draw from each sample's generator."""
        prior, past = self.sampler.prior, self.past
        draws = [prior.sample((1,), g, self.temperature, device=past.device, dtype=past.dtype)
                 for g in self.generators]
        return draws[0] if len(draws) == 1 else torch.cat(draws)

    @torch.inference_mode()
    def step(self, prepared_t: torch.Tensor, style_t: torch.Tensor,
             root_t: torch.Tensor | None = None) -> torch.Tensor:
        """One frame t. prepared_t: its row of `prepare` (speech frames t-tau .. t+r);
        style_t: (S,) raw style; root_t: (3,) standardised root features of frame t (FB-C)
        or None. Returns the poses x_t, (B, Dm)."""
        batch = self.past.shape[0]
        x_t, self.state = self.sampler.step(
            self.past, prepared_t, style_t.unsqueeze(0).expand(batch, -1), self.noise(), self.state
        )
        if root_t is not None:
            x_t = x_t.clone()
            x_t[:, self.root_columns] = root_t
        self.past = torch.cat([self.past[:, 1:], x_t.unsqueeze(1)], dim=1)
        return x_t


class Rollout:
    """Takes speech feature frames in pieces of any size and samples every pose frame whose
    lookahead has arrived: frame t once speech frame t + r is known, the rest at `flush()`.

    style(start, stop) -> (stop - start, S) tensor gives the model's style input of frames
    [start, stop); root(start, stop) -> (stop - start, 3) tensor their given standardised root
    features (FB-C), or root is None. Both raise a MoglowError for frames they do not cover."""

    def __init__(self, sampler: FrameSampler, style, root=None):
        config = sampler.config
        self.sampler = sampler
        self.style = style
        self.root = root
        self.tau, self.lookahead = config.tau, config.lookahead
        self.frames_done = 0
        self._window = None  # padded speech frames t - tau onwards, (n, Da)
        self._last = None

    def push(self, speech: torch.Tensor) -> torch.Tensor:
        """Add speech feature frames (k, Da); returns the poses sampled now, (n, B, Dm)."""
        if len(speech) == 0:
            return self._empty()
        if self._window is None:
            self._window = speech[:1].expand(self.tau, -1)
        self._window = torch.cat([self._window, speech])
        self._last = speech[-1:]
        return self._emit()

    def flush(self) -> torch.Tensor:
        """End of speech: pad with the last frame and sample the remaining poses, (n, B, Dm)."""
        if self._last is None:
            return self._empty()
        self._window = torch.cat([self._window, self._last.expand(self.lookahead, -1)])
        return self._emit()

    def _emit(self) -> torch.Tensor:
        width = self.tau + self.lookahead + 1
        ready = len(self._window) - width + 1
        if ready <= 0:
            return self._empty()
        start = self.frames_done
        style = self.style(start, start + ready)
        root = None if self.root is None else self.root(start, start + ready)
        windows = self._window.unfold(0, width, 1).transpose(1, 2)  # (ready, width, Da) views
        poses = []
        for block in range(0, ready, BLOCK_FRAMES):
            prepared = self.sampler.prepare(windows[block : block + BLOCK_FRAMES])
            poses += [
                self.sampler.step(row, style[i], None if root is None else root[i])
                for i, row in enumerate(prepared, start=block)
            ]
        self._window = self._window[ready:]
        self.frames_done += ready
        return torch.stack(poses)

    def _empty(self) -> torch.Tensor:
        past = self.sampler.past
        return past.new_zeros((0,) + past.shape[::2])
