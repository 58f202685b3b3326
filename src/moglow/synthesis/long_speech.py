"""Long speech: read and featurised block by block (memory bounded by a block, not the file), with
a progress bar that says how long synthesis will take, and limits on what a request may ask.

A WAV longer than LONG_SECONDS goes through `StreamingSpeechFeatures` 10 s at a time (its
features equal the offline ones up to float rounding; relative-level features take the file's
speaking level from a first pass); only the feature frames (T, Da) and the
sampled poses (N, T, Dm) grow with its length. Shorter speech and checkpoints with prosody
features (which look ahead through unvoiced stretches) are featurised in one piece.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import soundfile
from tqdm import tqdm

from moglow.audio import SpeechFeatureConfig, speaking_level, warn_if_band_limited
from moglow.audio.features import absolute_bands
from moglow.audio.wav import wav_blocks
from moglow.errors import ConfigError
from moglow.limits import memory_bytes
from moglow.synthesis.speech_stream import StreamingSpeechFeatures

LONG_SECONDS = 60.0  # speech longer than this is streamed from its file and shows a progress bar
BLOCK_SECONDS = 10.0
MAX_SAMPLES = 1000  # samples of one call: each is its own sequence in the batch and its own BVH


def streamable(path, config: SpeechFeatureConfig) -> bool:
    """Whether the speech file `path` is long enough to stream, and its features can be streamed."""
    if config.prosody or not isinstance(path, (str, Path)):
        return False
    try:
        return soundfile.info(str(path)).duration > LONG_SECONDS
    except (RuntimeError, soundfile.LibsndfileError):
        return False  # load_wav reports it


def speech_blocks(
    path: str | Path, config: SpeechFeatureConfig, level: float | None = None
) -> tuple[int, int, Iterator[np.ndarray]]:
    """(sample_rate, num_samples, feature blocks (k, Da) float32) of a speech file, read
    BLOCK_SECONDS at a time; all blocks together equal `wav_features` of the file (relative
    levels: against `level`, by default the file's, `file_level`)."""
    if config.relative and level is None:
        level = file_level(path, config)
    rate, num_samples, blocks = wav_blocks(path, BLOCK_SECONDS)
    warn_if_band_limited(rate, config, str(path))
    stream = StreamingSpeechFeatures(config, rate, level)

    def features() -> Iterator[np.ndarray]:
        for block in blocks:
            yield stream.push(block)
        yield stream.flush()

    return rate, num_samples, features()


def file_level(path: str | Path, config: SpeechFeatureConfig) -> float:
    """`recording_level` of a speech file, read BLOCK_SECONDS at a time."""
    rate, _, blocks = wav_blocks(path, BLOCK_SECONDS)
    stream = StreamingSpeechFeatures(absolute_bands(config), rate)
    loudness = [stream.push(block).mean(1) for block in blocks] + [stream.flush().mean(1)]
    return speaking_level(np.concatenate(loudness))


def frame_count(num_samples: int, sample_rate: int, fps: float) -> int:
    """Feature frames of `num_samples` of audio: round(duration * fps), as `speech_features`."""
    return math.floor(num_samples * fps / sample_rate + 0.5)


def check_request(samples: int, frames: int, bytes_per_frame: int) -> None:
    """ConfigError for more than MAX_SAMPLES samples, or for outputs (about bytes_per_frame
    per sample and frame, from the poses to the BVH text) larger than this machine's memory."""
    if samples > MAX_SAMPLES:
        raise ConfigError(
            f"`samples={samples}`: at most {MAX_SAMPLES} per call, since each sample is a sequence of the batch "
            "sampled frame by frame and written as its own BVH; for more, run several calls with other `seed` values "
            "(sample i of seed s equals sample 0 of seed s + i)"
        )
    memory, needed = memory_bytes(), samples * frames * bytes_per_frame
    if memory and needed > memory // 2:
        raise ConfigError(
            f"`samples={samples}`: {samples} samples of {frames} frames need about {needed / 2**30:.1f} GiB for their "
            f"motions, more than half of this machine's {memory / 2**30:.1f} GiB; ask for fewer samples per call "
            "(or shorter speech)"
        )


def progress_bar(frames: int, seconds: float, samples: int) -> tqdm:
    """A progress bar over the frames of speech longer than LONG_SECONDS (its time left is the
    estimate of how long synthesis takes); disabled for shorter speech."""
    minutes, rest = divmod(round(seconds), 60)
    return tqdm(
        total=frames,
        unit="frame",
        disable=seconds <= LONG_SECONDS,
        desc=f"synthesize {minutes}:{rest:02d} min x {samples} sample{'s' * (samples != 1)}",
    )
