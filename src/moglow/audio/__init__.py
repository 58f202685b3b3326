"""Speech audio: WAV loading (any rate, channels, depth) and speech features aligned to motion frames.

Knows nothing of torch or motion: arrays in, float32 (time, features) arrays out.
"""

from moglow.audio.features import (
    SpeechFeatureConfig,
    frame_loudness,
    onset_strength,
    recording_level,
    speaking_level,
    speech_features,
    warn_if_band_limited,
    wav_features,
)
from moglow.audio.wav import as_mono_float, load_wav

__all__ = [
    "SpeechFeatureConfig",
    "as_mono_float",
    "load_wav",
    "frame_loudness",
    "onset_strength",
    "recording_level",
    "speaking_level",
    "speech_features",
    "warn_if_band_limited",
    "wav_features",
]
