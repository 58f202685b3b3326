"""`moglow inspect FILE.wav`: format, duration and level of a WAV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import soundfile as sf

from moglow.audio.wav import load_wav


def describe_wav(path: Path) -> str:
    """Sample rate, channels, sample format, duration, peak and RMS level (dBFS)."""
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
    )
