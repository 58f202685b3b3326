"""Streaming synthesis: audio in chunks of any size, pose frames out as soon as possible.

Frame t needs the speech features of frames up to t + r (the lookahead), and feature frame
t + r needs the audio up to the end of its analysis window. `push` computes the features that
became final (`StreamingSpeechFeatures`, equal to the offline ones) and samples every frame
whose lookahead they complete; `flush` pads the end as offline synthesis does and emits the
rest. Both return the new frames as (samples N, frames k, Dm), like `poses()`. With the same
seed the frames equal `Synthesizer.synthesize`'s (up to float rounding).

Latency: a frame comes out `latency_seconds` (r / fps plus half an FFT window, plus the
resampling filter's reach when the audio is not at the model's sample rate) after its time
in the audio, plus the compute time per frame.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
import torch

from moglow.audio import as_mono_float, warn_if_band_limited
from moglow.errors import AudioError, ConfigError
from moglow.motion.skeleton import Motion
from moglow.synthesis.request import Request
from moglow.synthesis.speech_stream import StreamingSpeechFeatures


class StreamingSynthesizer:
    """One streamed performance of a `Request`'s sequences (see `Synthesizer.stream`), its
    speech features relative to `speech_level` (relative-level checkpoints; None: estimated
    live) or moved by `level_shift` (`MoGlow.match_level`); keep=False keeps no past frames
    (a live stream of any length in constant memory; `poses()` and `motions()` then refuse)."""

    def __init__(
        self,
        synthesizer,
        request: Request,
        sample_rate: int | None = None,
        level_shift: float = 0.0,
        speech_level: float | None = None,
        keep: bool = True,
    ):
        self.synthesizer = synthesizer
        self.sample_rate = int(synthesizer.speech_config.sample_rate if sample_rate is None else sample_rate)
        if self.sample_rate < 1:
            raise ConfigError(
                f"streaming synthesis: sample_rate={sample_rate}; give the audio's rate in Hz (e.g. 16000)"
            )
        warn_if_band_limited(self.sample_rate, synthesizer.speech_config, "streamed audio")
        self.features = StreamingSpeechFeatures(synthesizer.speech_config, self.sample_rate, speech_level)
        if not isinstance(level_shift, numbers.Real) or not math.isfinite(level_shift):
            raise ConfigError(f"level_shift={level_shift!r}: give a finite number (0 leaves the speech's level)")
        self.level_shift = float(level_shift)
        self.root = synthesizer.root_path(request.root)
        self.rollout = synthesizer.rollout(request, synthesizer.style_plan(request.style), self.root)
        self._poses: list[torch.Tensor] = []
        self.keep = bool(keep)
        self._received = 0
        self.finished = False

    @property
    def latency_seconds(self) -> float:
        """Audio time from a frame's instant to its emission, without compute time."""
        return self.synthesizer.lookahead_seconds + self.features.latency_seconds

    def push(self, audio: np.ndarray) -> np.ndarray:
        """Add float samples (n,) or (n, channels) in [-1, 1] at `sample_rate` (channels are
        averaged, as `load_wav` does; a 2-D chunk needs at least as many samples as channels);
        returns the newly sampled pose frames (N, k, Dm), standardised features
        (`Synthesizer.pipeline.inverse` of [i] gives sample i's motion; `motions()` does it
        for all frames so far)."""
        if self.finished:
            raise AudioError("streaming synthesis: push after flush(); start a new stream with Synthesizer.stream()")
        audio = as_mono_float(audio, "streaming synthesis: the audio chunk")
        if not np.isfinite(audio).all():
            raise AudioError("streaming synthesis: the audio chunk holds NaN or infinite samples; pass finite samples")
        self._received += len(audio)
        return self._keep(self.rollout.push(self._tensor(self.features.push(audio))))

    def flush(self) -> np.ndarray:
        """End of audio: the remaining frames (N, k, Dm), the end padded as offline."""
        if self.finished:
            raise AudioError("streaming synthesis: flush() was called already; start a new stream")
        self.synthesizer.check_duration(self._received, self.sample_rate, "streamed audio")
        self.finished = True
        last = self.rollout.push(self._tensor(self.features.flush()))
        return self._keep(torch.cat([last, self.rollout.flush()]))

    def _tensor(self, features: np.ndarray) -> torch.Tensor:
        """Raw speech features (k, Da) as the rollout takes them: at the stream's level."""
        features = torch.from_numpy(features).to(self.synthesizer.device)
        return self.synthesizer.model.match_level(features, self.level_shift)[0]

    def _keep(self, poses: torch.Tensor) -> np.ndarray:
        """Record the rollout's new frames (k, N, Dm); return them as (N, k, Dm)."""
        if self.keep:
            self._poses.append(poses)
        return poses.transpose(0, 1).cpu().numpy()

    @property
    def frames_done(self) -> int:
        """Pose frames emitted so far."""
        return self.rollout.frames_done

    def poses(self) -> np.ndarray:
        """All pose frames emitted so far as (N, T, Dm) standardised features."""
        if not self.keep:
            raise ConfigError("streaming synthesis: this stream keeps no past frames (keep=False); use push's output")
        if not self._poses:
            return self.rollout.empty().transpose(0, 1).cpu().numpy()
        return torch.cat(self._poses).transpose(0, 1).cpu().numpy()

    def motions(self, fps: float | None = None) -> list[Motion]:
        """The motions of the frames emitted so far, on the full skeleton (at `fps` if given)."""
        poses = self.poses()
        if poses.shape[1] == 0:
            raise AudioError(
                f"streaming synthesis: no pose frames yet; push more audio (the first frame comes "
                f"{self.latency_seconds:.2f} s of audio after its time)"
            )
        trajectory = None if self.root is None else self.root.trajectory(poses.shape[1])
        pipeline = self.synthesizer.pipeline
        seconds = self._received / self.sample_rate if self.finished else poses.shape[1] / self.synthesizer.fps
        return [self.synthesizer.at_fps(pipeline.inverse(p, root_trajectory=trajectory), fps, seconds) for p in poses]
