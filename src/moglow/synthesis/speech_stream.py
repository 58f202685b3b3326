"""Speech features computed incrementally on audio that arrives in chunks, equal to the
offline `moglow.audio.speech_features` of the whole recording.

Both stages work on a trailing slice of the audio received so far and keep only the output
that no later audio can change:
- resampling to the config's rate (polyphase FIR, as offline): a resampled sample is final
  once the input reaches past the filter's half-length; slices start on a multiple of the
  decimation factor so that their output grid is the global one;
- framing: frame t (centred on sample round(t * sample_rate / fps), window n_fft) is final
  once the audio reaches the end of its window; slices start a few frames before, on a frame
  whose centre is a whole sample, so that the frame centres are the global ones.
At the end, the remaining frames see the same zero padding as offline.

A relative-level config (`SpeechFeatureConfig.level_range`) needs the recording's speaking
level, which offline is the whole recording's: given (`level`, e.g. `recording_level` of the
file, or of a recording from the same microphone), the frames equal offline's; not given, it
is estimated as the audio arrives: the speaking level of the frames so far (at most the last
`RUNNING_LEVEL_SECONDS`), never below the level at which silence is floored, so that a stream
opening on silence reads it as silence. Each batch of frames uses the estimate that includes them.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from scipy.signal import firwin, resample_poly

from moglow.audio import SpeechFeatureConfig, frame_loudness, speaking_level, speech_features
from moglow.errors import ConfigError

RUNNING_LEVEL_SECONDS = 300.0  # the live level estimate forgets audio older than this


class _StreamingResampler:
    """Polyphase resampling (scipy's resample_poly with its default filter) of a stream."""

    def __init__(self, rate: int, target: int):
        ratio = Fraction(target, rate)
        self.up, self.down = ratio.numerator, ratio.denominator
        half_len = 10 * max(self.up, self.down)
        # resample_poly's default filter, designed once (it would redesign it on every call)
        self.filter = firwin(2 * half_len + 1, 1.0 / max(self.up, self.down), window=("kaiser", 5.0)).astype(np.float32)
        self.margin = math.ceil((2 * half_len + 2 * self.down) / self.up) + 1  # input samples
        self._buffer = np.zeros(0, np.float32)
        self._start = 0  # input index of _buffer[0], a multiple of `down`
        self._received = 0
        self._done = 0  # output samples returned

    def push(self, samples: np.ndarray, final: bool = False) -> np.ndarray:
        """New final output samples after adding input `samples` (all of them when `final`)."""
        self._buffer = np.concatenate([self._buffer, samples])
        self._received += len(samples)
        if final:
            stop = math.ceil(self._received * self.up / self.down)
        else:
            stop = max(0, (self._received - self.margin) * self.up // self.down)
        if stop <= self._done:
            return np.zeros(0, np.float32)
        out = resample_poly(self._buffer, self.up, self.down, window=self.filter).astype(np.float32)
        first = self._start * self.up // self.down
        result = out[self._done - first : stop - first]
        self._done = stop
        self._trim()
        return result

    def _trim(self) -> None:
        """Drop input no output sample from `_done` on depends on."""
        keep_from = max(0, self._done * self.down // self.up - self.margin)
        keep_from -= keep_from % self.down
        if keep_from > self._start:
            self._buffer = self._buffer[keep_from - self._start :]
            self._start = keep_from


class StreamingSpeechFeatures:
    """Feed audio chunks (mono float samples in [-1, 1] at `sample_rate` Hz) with `push`; it
    returns the feature frames (k, D) float32 that became final. `flush()` returns the rest,
    so that all frames together equal `speech_features` of the whole audio (for a relative
    config, given its `level`; else the level is estimated live, see the module doc)."""

    def __init__(self, config: SpeechFeatureConfig, sample_rate: int, level: float | None = None):
        if config.prosody:
            raise ConfigError(
                "streaming synthesis: this checkpoint's speech features include prosody, whose F0 is "
                "interpolated through unvoiced stretches using later audio; synthesise the whole WAV "
                "offline (Synthesizer.synthesize) instead"
            )
        self.config = config
        self.sample_rate = int(sample_rate)
        self.resampler = (
            None
            if self.sample_rate == config.sample_rate
            else _StreamingResampler(self.sample_rate, config.sample_rate)
        )
        rate, fps = config.sample_rate, config.fps
        n_fft = config.resolved_n_fft
        self._half, self._reach = n_fft // 2, n_fft - n_fft // 2  # window samples before/after a centre
        # Frames that are multiples of `_period` are centred on a whole sample (exactly).
        self._period = Fraction(rate / fps).limit_denominator(1000).denominator
        self._back = math.ceil(self._half * fps / rate) + 1  # frames a slice starts before
        self._audio = np.zeros(0, np.float32)  # resampled audio from sample _start
        self._start = 0
        self._received = 0  # input samples
        self._length = 0  # resampled samples
        self.frames_done = 0
        if level is not None and not (isinstance(level, (int, float)) and math.isfinite(level)):
            raise ConfigError(f"streaming speech features: level={level!r}; give the speaking level in log-mel nats")
        self.level = None if level is None else float(level)
        self._loudness = np.zeros(0, np.float32)  # recent frames' loudness, for the live level

    @property
    def latency_seconds(self) -> float:
        """Audio needed after a frame's centre before the frame is final (half a window, plus
        the resampling filter's reach when resampling)."""
        extra = 0.0 if self.resampler is None else self.resampler.margin / self.sample_rate
        return self._reach / self.config.sample_rate + extra

    def _centre(self, t: int) -> int:
        return math.floor(t * self.config.sample_rate / self.config.fps + 0.5)

    def push(self, samples: np.ndarray) -> np.ndarray:
        """Add audio; return the feature frames (k, D) that are now final."""
        samples = np.asarray(samples, dtype=np.float32).reshape(-1)
        self._received += len(samples)
        self._append(samples if self.resampler is None else self.resampler.push(samples))
        hop = self.config.sample_rate / self.config.fps
        stop = max(self.frames_done, math.floor((self._length - self._reach) / hop) - 1)
        while self._centre(stop) + self._reach <= self._length:  # at most a few steps
            stop += 1
        return self._frames(stop)

    def flush(self) -> np.ndarray:
        """End of audio: the remaining frames, as many as offline gives for the whole audio."""
        if self.resampler is not None:
            self._append(self.resampler.push(np.zeros(0, np.float32), final=True))
        total = math.floor(self._received * self.config.fps / self.sample_rate + 0.5)
        return self._frames(total)

    def _append(self, audio: np.ndarray) -> None:
        if len(audio):
            self._audio = np.concatenate([self._audio, audio])
            self._length += len(audio)

    def _frames(self, stop: int) -> np.ndarray:
        """Frames [frames_done, stop) from a slice starting on an aligned frame before them."""
        first = self.frames_done
        if stop <= first:
            return np.zeros((0, self.config.num_features), np.float32)
        anchor = self._anchor(first)
        audio = self._audio[self._centre(anchor) - self._start :]
        rate = self.config.sample_rate
        level = self._level(audio, stop - anchor, first - anchor) if self.config.relative else None
        features = speech_features(audio, rate, self.config, num_frames=stop - anchor, level=level)
        self.frames_done = stop
        keep = self._centre(self._anchor(stop)) - self._start
        self._audio, self._start = self._audio[keep:], self._start + keep
        return features[first - anchor :]

    def _level(self, audio: np.ndarray, frames: int, new_from: int) -> float:
        """The speaking level for the next frames: the given one, or the live estimate after
        adding the loudness of frames [new_from, frames) of `audio`'s slice."""
        if self.level is not None:
            return self.level
        new = frame_loudness(audio, self.config.sample_rate, self.config, num_frames=frames)[new_from:]
        keep = max(1, round(RUNNING_LEVEL_SECONDS * self.config.fps))
        self._loudness = np.concatenate([self._loudness, new])[-keep:]
        silence = math.log(self.config.log_floor) + self.config.level_range
        return max(speaking_level(self._loudness), silence)

    def _anchor(self, t: int) -> int:
        """The frame a slice for frames from t on starts on: 0, or the latest multiple of
        `_period` at least `_back` frames before t (the slice's zero padding before its first
        centre then ends before frame t's window begins)."""
        anchor = t - self._back
        if anchor <= 0:
            return 0
        return anchor - anchor % self._period
