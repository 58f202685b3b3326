"""The one rollout: a batch of pose sequences carried through time, frame by frame.

Every sampler uses it: training's development samples, `Synthesizer.generate`, streaming and
the benchmarks. Frame t is sampled by the model's frame step (`MoGlow.step`, through a frame
flow: `MoGlow.frame_flow`) given the tau previous poses (the start pose before frame 0), the
speech features of frames t-tau .. t+r (the first frame repeated before the start, the last
one after the end) and the style of frame t. Sample i of a batch draws its noise from its own
torch.Generator, one (1, P) draw per frame (P sampled channels): so sample i does not depend
on the batch size nor on the other samples, and feeding the same features in any pieces gives
the same poses.

Full body with a given root (FB-C, a model with config.given_dim = g > 0): the given channels
of each frame travel with its speech features, through the same window and padding, and only
the pose is sampled; the output frames carry the given channels first, as the features do.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

BLOCK_FRAMES = 256  # frames whose speech inputs are prepared in one product (bounds memory)

Frames = Callable[[int, int], torch.Tensor]  # (start, stop) -> (stop - start, channels)


def start_pose(pipeline) -> np.ndarray:
    """The start pose of every rollout: the pipeline's mean pose as standardised features (Dm,)."""
    return pipeline.transform(pipeline.mean_pose())[0]


class Rollout:
    """Takes speech feature frames in pieces of any size and samples every pose frame whose
    lookahead has arrived: frame t once speech frame t + r is known, the rest at `flush()`.

    model: a MoGlow; frames: its frame flow (`MoGlow.frame_flow`); initial_pose: (Dm,)
    standardised features of the start pose; generators: one per sample (the batch size);
    style(start, stop) -> (stop - start, S) raw style of frames [start, stop) (or
    (stop - start, B, S), one per sample); given(start, stop) -> (stop - start, g) their given
    standardised channels (the FB-C root), or given is None (g = 0). Both raise a MoglowError for frames they do not cover.
    temperature: the prior's scale relative to the model's `sampling_scale`, one for all
    samples or one per sample."""

    def __init__(
        self,
        model,
        frames,
        initial_pose: torch.Tensor,
        generators: Sequence[torch.Generator],
        style: Frames,
        given: Frames | None = None,
        temperature: float | Sequence[float] = 1.0,
    ):
        config = self.config = model.config
        if (given is None) != (config.given_dim == 0):
            raise ValueError(
                f"the model takes {config.given_dim} given channels: pass `given` exactly when that is > 0"
            )
        self.model, self.frames = model, frames
        self.generators = list(generators)
        scale = model.sampling_scale
        per_sample = np.broadcast_to(np.asarray(temperature, dtype=np.float64), (len(self.generators),))
        self.temperatures = [scale * float(t) for t in per_sample]
        self.style = style
        self.given = given
        start = initial_pose[config.given_dim :]
        self.past = start.reshape(1, 1, -1).expand(len(self.generators), config.tau, -1).clone()
        self.state = frames.begin(len(self.generators), initial_pose.device)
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
            self._window = speech[:1].expand(self.config.tau, -1)
        self._window = torch.cat([self._window, speech])
        self._last = speech[-1:]
        return self._emit()

    def flush(self) -> torch.Tensor:
        """End of speech: pad with the last frame and sample the remaining poses, (n, B, Dm)."""
        if self._last is None:
            return self.empty()
        self._window = torch.cat([self._window, self._last.expand(self.config.lookahead, -1)])
        return self._emit()

    def _noise(self) -> torch.Tensor:
        """One frame's prior noise (B, P): a (1, P) draw from each sample's generator."""
        prior, past = self.model.prior, self.past
        draws = [
            prior.sample((1,), g, t, device=past.device, dtype=past.dtype)
            for g, t in zip(self.generators, self.temperatures)
        ]
        return draws[0] if len(draws) == 1 else torch.cat(draws)

    @torch.inference_mode()
    def _frame(self, external_t, style_t: torch.Tensor, given_t: torch.Tensor) -> torch.Tensor:
        """Frame t from its row of `MoGlow.prepare`, raw style (S,) or (B, S) and given channels (g,):
        x_t = [given_t, sampled pose], (B, Dm)."""
        batch = self.past.shape[0]
        style_t = style_t.expand(batch, -1)
        pose, _, self.state = self.model.step(self.past, external_t, style_t, self._noise(), self.state, self.frames)
        self.past = torch.cat([self.past[:, 1:], pose.unsqueeze(1)], dim=1)
        return torch.cat([given_t.expand(batch, -1), pose], dim=1) if self.given is not None else pose

    def _emit(self) -> torch.Tensor:
        c = self.config
        width = c.tau + c.lookahead + 1
        ready = len(self._window) - width + 1
        if ready <= 0:
            return self.empty()
        style = self.style(self.frames_done, self.frames_done + ready)
        windows = self._window.unfold(0, width, 1).transpose(1, 2)  # (ready, width, Da + g) views
        given_t = windows[:, c.tau, c.speech_dim :]  # each frame's own given channels, (ready, g)
        poses = []
        for block in range(0, ready, BLOCK_FRAMES):
            external = self.model.prepare(windows[block : block + BLOCK_FRAMES], self.frames)
            stop = min(block + BLOCK_FRAMES, ready)
            poses += [self._frame(external.row(i - block), style[i], given_t[i]) for i in range(block, stop)]
        self._window = self._window[ready:]
        self.frames_done += ready
        return torch.stack(poses)

    def empty(self) -> torch.Tensor:
        """No pose frames: a (0, B, Dm) tensor."""
        return self.past.new_zeros(0, self.past.shape[0], self.config.motion_dim)


def sample(
    model,
    speech: torch.Tensor,
    style: torch.Tensor,
    initial_pose: torch.Tensor,
    seeds: Sequence[int],
    given: torch.Tensor | None = None,
    temperature: float | Sequence[float] = 1.0,
    frames=None,
) -> torch.Tensor:
    """Motion features (B, T, Dm) for whole recordings, as offline synthesis samples them: raw
    speech (T, Da) (matched to the training speech's level: `MoGlow.match_level`), raw style
    (T, S) or one per sample (T, B, S), the given standardised channels (T, g) (FB-C) or None;
    sample i with noise from a CPU torch.Generator seeded with seeds[i]; temperature: as
    `Rollout`'s; frames: the frame flow (default the fast float32 one)."""
    generators = [torch.Generator().manual_seed(int(s)) for s in seeds]
    rollout = Rollout(
        model,
        model.frame_flow() if frames is None else frames,
        initial_pose,
        generators,
        lambda a, b: style[a:b],
        None if given is None else (lambda a, b: given[a:b]),
        temperature,
    )
    speech = model.match_level(speech)[0]
    return torch.cat([rollout.push(speech), rollout.flush()]).transpose(0, 1)
