"""Aligning a take's speech to its motion: both start at 0 s; the longer one is cut to the
shorter when they differ by at most `max_mismatch_seconds`."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from moglow.data.takes import Take
from moglow.errors import CorpusError
from moglow.motion.skeleton import Motion


@dataclass(frozen=True)
class Alignment:
    """Durations (seconds) of a take's motion and audio as read, and of the aligned take."""

    motion_seconds: float
    audio_seconds: float
    seconds: float


def align(
    take: Take, motion: Motion, samples: np.ndarray, sample_rate: int, max_mismatch_seconds: float
) -> tuple[Motion, np.ndarray, Alignment]:
    """(motion, samples) cut to a common length, and their durations. A mismatch of a motion
    frame or more is reported with a warning; above `max_mismatch_seconds`, or with no frame in
    common, it is a CorpusError."""
    motion_seconds = motion.duration
    audio_seconds = len(samples) / sample_rate
    mismatch = abs(motion_seconds - audio_seconds)
    if mismatch > max_mismatch_seconds:
        raise CorpusError(
            f"take {take.name}: motion {take.bvh} lasts {motion_seconds:.3f} s but audio {take.wav} "
            f"lasts {audio_seconds:.3f} s ({mismatch:.3f} s apart, more than the {max_mismatch_seconds:g} s "
            "allowed); check that they are the same recording, or raise `max_mismatch_seconds`"
        )
    frames = min(motion.num_frames, int(round(audio_seconds * motion.fps)))
    if frames == 0:
        raise CorpusError(
            f"take {take.name}: motion {take.bvh} ({motion.num_frames} frames) and audio {take.wav} "
            f"({audio_seconds:.3f} s) share less than one motion frame; give the take motion and speech "
            "of the same recording, or remove it"
        )
    if mismatch >= 1.0 / motion.fps:
        warnings.warn(
            f"take {take.name}: motion lasts {motion_seconds:.3f} s, audio {audio_seconds:.3f} s; "
            f"both are cut to {frames / motion.fps:.3f} s",
            stacklevel=3,
        )
    motion = motion.slice(0, frames)
    samples = samples[: int(round(frames / motion.fps * sample_rate))]
    return motion, samples, Alignment(motion_seconds, audio_seconds, motion.duration)
