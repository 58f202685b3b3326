"""Speech audio: WAV loading (any rate, channels, depth) and speech features aligned to motion frames.

Knows nothing of torch or motion: arrays in, float32 (time, features) arrays out.
"""

from moglow.audio.features import SpeechFeatureConfig, speech_features, wav_features
from moglow.audio.wav import load_wav

__all__ = ["SpeechFeatureConfig", "load_wav", "speech_features", "wav_features"]
