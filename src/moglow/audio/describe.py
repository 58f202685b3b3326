"""`moglow inspect FILE.wav`: format, duration and levels of a WAV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import soundfile as sf

from moglow.audio.features import DEFAULT_LEVEL_RANGE, SpeechFeatureConfig, frame_loudness, speaking_level
from moglow.audio.wav import load_wav


def describe_wav(path: Path) -> str:
    """Sample rate, channels, sample format, duration, peak and RMS level (dBFS), and the
    speaking level and floor-to-speech range of its log-mel frames at 20 fps (nats)."""
    samples, rate = load_wav(path)  # validates and raises AudioError on bad files
    info = sf.info(str(path))
    peak = float(np.max(np.abs(samples)))
    rms = float(np.sqrt(np.mean(samples.astype(np.float64) ** 2)))

    def dbfs(x: float) -> str:
        return f"{20 * np.log10(x):.1f} dBFS" if x > 0 else "-inf dBFS (silent)"

    return "\n".join(
        [
            f"{path}",
            f"  format:      {info.format} {info.subtype}",
            f"  sample rate: {rate} Hz",
            f"  channels:    {info.channels}" + (" (mixed down to mono for features)" if info.channels > 1 else ""),
            f"  duration:    {len(samples) / rate:.3f} s ({len(samples)} samples)",
            f"  peak:        {dbfs(peak)}",
            f"  RMS:         {dbfs(rms)}",
        ]
        + _levels(samples, rate)
    )


def _levels(samples: np.ndarray, rate: int) -> list[str]:
    """The speaking level (what a relative-level model's stream takes as `speech_level`) and
    how far the quietest tenth of the frames lies below it."""
    if len(samples) < rate // 20:
        return []
    loudness = frame_loudness(samples, rate, SpeechFeatureConfig())
    level, pauses = speaking_level(loudness), float(np.quantile(loudness, 0.1))
    return [
        f"  speaking:    {level:.2f} log-mel nats (90th percentile of the frames' loudness; stream(speech_level=...))",
        f"  pauses:      {level - pauses:.1f} nats below it (10th percentile; relative-level features floor "
        f"{DEFAULT_LEVEL_RANGE:g} below)",
    ]
