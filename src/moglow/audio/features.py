"""Speech features aligned to motion frames: log-mel spectrogram, optional MFCC, prosody, onset.

Audio is first resampled to `config.sample_rate` (polyphase, exact rational ratio), so every
WAV format gives the same features. Frame t is centred on sample round(t * sample_rate / fps)
(halves round up): the motion frame's time t / fps, also when the hop is not an integer.
Windows reaching past either end of the audio see zeros (librosa's `center=True,
pad_mode="constant"`), so frames asked for beyond the end are silence.

- Spectrum: periodic Hann window of `n_fft` samples, power |FFT|^2.
- Mel filterbank: Slaney's mel scale (linear below 1 kHz, logarithmic above) with
  area-normalised triangles, i.e. librosa's default `htk=False, norm="slaney"`.
- Log-mel: natural log of max(mel power, log_floor), so silence gives log(log_floor).
- Relative level (`level_range`): the log-mel minus the recording's speaking level (the 90th
  percentile over its frames of their loudness, the mean over bands: `speaking_level`),
  floored `level_range` nats below it. Any microphone's gain then reads alike, and so do
  digital silence and a room's noise floor (whose frame-to-frame flicker would otherwise
  read as onsets). The level is the whole recording's; a stream takes it as given or
  estimates it as it goes (`moglow.synthesis.speech_stream`).
- MFCC: orthonormal DCT-II of the log-mel over the bands, coefficients 0 .. mfcc-1.
- Prosody: log energy (log of the window-weighted mean square; a full-scale sine gives
  log 0.5), log F0 in Hz by YIN between 50 and 500 Hz (`moglow.audio.pitch`), interpolated
  linearly through unvoiced frames, and voicing (1.0 voiced, 0.0 not).
- Onset strength: the spectral flux over `ONSET_LAG_SECONDS` (one frame at 20 fps), the sum
  over the log-mel bands of each band's rise from the window centred that long before the
  frame (zeros before the audio): a timing-only channel, the same at any frame rate (so the
  phase-offset sequences of a corpus, computed at a multiple of the rate, agree with it).
  Streaming synthesis reproduces it when the lag is at most one frame (fps <= 20), which
  `moglow prepare` requires.
- `log_mel=False` leaves the bands out of the features (they still make the MFCC and the
  onset strength), e.g. for timing-only speech: `log_mel=False, prosody=True, onset=True`.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from numbers import Integral, Real
from pathlib import Path

import numpy as np
import scipy.fft
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import get_window, resample_poly

from moglow.audio.pitch import log_f0_track, yin, yin_frame_length
from moglow.audio.wav import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE, load_wav
from moglow.errors import ConfigError
from moglow.formats.settings import config_from_dict, settings_dict
from moglow.limits import MAX_FPS, MIN_FPS

MAX_MELS = 512  # mel bands (the paper: 27; librosa's default: 128)
MAX_N_FFT = 2**16  # FFT size in samples: 1.4 s at 48 kHz

PROSODY_NAMES = ("log_energy", "log_f0", "voiced")
ONSET_LAG_SECONDS = 0.05
SPEAKING_QUANTILE = 0.9  # a recording's speaking level: this quantile of its frames' loudness
DEFAULT_LEVEL_RANGE = 8.0  # nats (35 dB of power) kept below the speaking level by `moglow prepare`
_BLOCK_FRAMES = 2048  # frames transformed at once: bounds memory on long recordings


@dataclass(frozen=True)
class SpeechFeatureConfig:
    """How speech becomes per-frame features; recorded in corpora and checkpoints.

    fps: motion frames per second; sample_rate: Hz the audio is resampled to first;
    num_mels: log-mel bands between fmin and fmax (Hz); n_fft: window and FFT length in
    samples, None = the smallest power of two spanning two hops (2048 samples = 128 ms at
    16 kHz and 20 fps), so consecutive Hann windows overlap by at least half and every sample
    counts; mfcc: MFCC channels added (0 = none); prosody: add log energy, log F0 and
    voicing; onset: add the onset strength; log_mel: keep the log-mel bands as features (False:
    only what is made from them and the prosody); log_floor: mel power floor before the log;
    level_range: None = absolute log-mel (the paper's), else nats of range kept below the
    recording's speaking level (see the module doc; `moglow prepare` uses DEFAULT_LEVEL_RANGE).
    """

    fps: float = 20.0
    sample_rate: int = 16000
    num_mels: int = 27
    fmin: float = 0.0
    fmax: float = 8000.0
    n_fft: int | None = None
    mfcc: int = 0
    prosody: bool = False
    onset: bool = False
    log_mel: bool = True
    log_floor: float = 1e-10
    level_range: float | None = None

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def hop_length(self) -> float:
        """Samples per motion frame at `sample_rate` (not necessarily an integer)."""
        return self.sample_rate / self.fps

    @property
    def resolved_n_fft(self) -> int:
        """`n_fft`, or the automatic choice when it is None."""
        if self.n_fft is not None:
            return self.n_fft
        return 1 << (math.ceil(2 * self.hop_length) - 1).bit_length()

    @property
    def relative(self) -> bool:
        """Whether the log-mel is taken relative to each recording's speaking level."""
        return self.level_range is not None

    @property
    def num_features(self) -> int:
        return len(self.feature_names)

    @property
    def feature_names(self) -> list[str]:
        """Channel names in feature order: mel_0.., mfcc_0.., the prosody channels, onset."""
        names = [f"mel_{i}" for i in range(self.num_mels)] if self.log_mel else []
        names += [f"mfcc_{i}" for i in range(self.mfcc)] + (list(PROSODY_NAMES) if self.prosody else [])
        return names + (["onset"] if self.onset else [])

    def to_dict(self) -> dict:
        """The fields as a JSON-ready dict (n_fft stays None when automatic)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SpeechFeatureConfig:
        """Inverse of `to_dict`; missing keys take their defaults, unknown keys are refused."""
        return config_from_dict(cls, d, "speech feature config")

    @classmethod
    def from_settings(cls, items: list[str], fps: float = 20.0) -> SpeechFeatureConfig:
        """The config at `fps` with `key=value` items (the command line's `--speech`) applied,
        each value read as JSON (true, 8, 4000.0, null), e.g. ['prosody=true', 'log_mel=false'];
        the level is relative (DEFAULT_LEVEL_RANGE) unless an item says `level_range=null`."""
        settings = settings_dict(items, "speech feature setting", "prosody=true", "true, false, a number or null")
        return cls.from_dict({"fps": fps, "level_range": DEFAULT_LEVEL_RANGE} | settings)


def _validate(c: SpeechFeatureConfig) -> None:
    """ConfigError naming the first invalid field, its value and what is allowed."""

    def number(name: str, integer: bool = False) -> float:
        value = getattr(c, name)
        kind = Integral if integer else Real
        if isinstance(value, bool) or not isinstance(value, kind) or not math.isfinite(value):
            expected = "an integer" if integer else "a number"
            raise ConfigError(f"speech feature config: {name}={value!r} must be {expected}")
        return value

    def require(ok: bool, name: str, allowed: str) -> None:
        if not ok:
            raise ConfigError(f"speech feature config: {name}={getattr(c, name)!r} is invalid; {allowed}")

    rate = number("sample_rate", integer=True)
    require(MIN_SAMPLE_RATE <= rate <= MAX_SAMPLE_RATE, "sample_rate", f"use {MIN_SAMPLE_RATE}-{MAX_SAMPLE_RATE} Hz")
    require(MIN_FPS <= number("fps") <= min(MAX_FPS, rate), "fps", f"use {MIN_FPS:g} to {MAX_FPS:g} frames per second")
    require(1 <= number("num_mels", integer=True) <= MAX_MELS, "num_mels", f"use 1 to {MAX_MELS} bands (the paper: 27)")
    require(number("fmin") >= 0, "fmin", "use a frequency >= 0 Hz")
    require(c.fmin < number("fmax") <= rate / 2, "fmax", f"use fmin < fmax <= sample_rate / 2 = {rate / 2:g} Hz")
    if c.n_fft is not None:
        require(16 <= number("n_fft", integer=True) <= MAX_N_FFT, "n_fft", f"use None (automatic) or 16 to {MAX_N_FFT}")
    require(0 <= number("mfcc", integer=True) <= c.num_mels, "mfcc", f"use 0 (none) to num_mels = {c.num_mels}")
    for name in ("prosody", "onset", "log_mel"):
        require(isinstance(getattr(c, name), bool), name, "use true or false")
    require(c.num_features > 0, "log_mel", "keep the bands or add mfcc, prosody or onset: the features are empty")
    require(number("log_floor") > 0, "log_floor", "use a small positive power such as 1e-10")
    if c.level_range is not None:
        require(number("level_range") > 0, "level_range", "use null (absolute levels) or nats above 0, e.g. 8")


def wav_features(path: str | Path, config: SpeechFeatureConfig, num_frames: int | None = None) -> np.ndarray:
    """Features (T, D) float32 of an audio file; see `speech_features`."""
    samples, sample_rate = load_wav(path)
    return speech_features(samples, sample_rate, config, num_frames, source=str(path))


def speaking_level(loudness: np.ndarray) -> float:
    """The speaking level (log-mel nats) of frames' loudness (T,), T >= 1: its 90th percentile."""
    return float(np.quantile(loudness, SPEAKING_QUANTILE))


def recording_level(samples: np.ndarray, sample_rate: int, config: SpeechFeatureConfig) -> float:
    """The speaking level of a whole recording (mono float samples (N,)) at config.fps: the
    level `speech_features` takes its relative log-mel against."""
    return speaking_level(frame_loudness(samples, sample_rate, config))


def frame_loudness(
    samples: np.ndarray, sample_rate: int, config: SpeechFeatureConfig, num_frames: int | None = None
) -> np.ndarray:
    """Loudness (T,) float32 of the absolute log-mel frames of `speech_features` (the mean over
    bands, nats): what `speaking_level` reads. Band-limited audio is not warned of here: the
    features of the same audio warn (a level is a level at any bandwidth)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return speech_features(samples, sample_rate, absolute_bands(config), num_frames).mean(1)


def absolute_bands(config: SpeechFeatureConfig) -> SpeechFeatureConfig:
    """`config` with the absolute log-mel bands as its only features (their mean: the loudness)."""
    return dataclasses.replace(config, mfcc=0, prosody=False, onset=False, log_mel=True, level_range=None)


def speech_features(
    samples: np.ndarray,
    sample_rate: int,
    config: SpeechFeatureConfig,
    num_frames: int | None = None,
    source: str = "audio samples",
    level: float | None = None,
) -> np.ndarray:
    """Features (T, config.num_features) float32 of mono float samples (N,) in [-1, 1].

    Frame t is centred at t / config.fps seconds. T = round(N / sample_rate * fps) (halves
    up) unless `num_frames` is given: then frames past the end of the audio are silence and
    extra audio is ignored. Warns (`warn_if_band_limited`, naming `source`) when the audio's
    Nyquist frequency is below config.fmax. With a relative config, the log-mel is taken
    relative to `level` (nats), by default the `speaking_level` of these frames.
    """
    samples = np.asarray(samples)
    if samples.ndim != 1 or not np.issubdtype(samples.dtype, np.floating) or not np.isfinite(samples).all():
        raise ValueError(f"samples must be a finite 1-D float array in [-1, 1], got {samples.dtype} {samples.shape}")
    if sample_rate != int(sample_rate) or sample_rate <= 0:
        raise ValueError(f"sample_rate must be a positive integer number of Hz, got {sample_rate!r}")
    if num_frames is None:
        num_frames = math.floor(len(samples) * config.fps / sample_rate + 0.5)
    elif num_frames != int(num_frames) or num_frames < 0:
        raise ValueError(f"num_frames must be a non-negative integer, got {num_frames!r}")
    num_frames = int(num_frames)
    warn_if_band_limited(int(sample_rate), config, source)
    if num_frames == 0:
        return np.zeros((0, config.num_features), np.float32)
    x = _resample(samples.astype(np.float32), int(sample_rate), config.sample_rate)
    centres = np.floor(np.arange(num_frames) * config.sample_rate / config.fps + 0.5).astype(np.int64)
    log_mel = _log_mel(x, centres, config)
    if config.relative:
        level = speaking_level(log_mel.mean(1)) if level is None else float(level)
        log_mel = _relative(log_mel, level, config)
    parts = [log_mel] if config.log_mel else []
    if config.mfcc:
        parts.append(scipy.fft.dct(log_mel, type=2, norm="ortho", axis=1)[:, : config.mfcc])
    if config.prosody:
        parts.append(_prosody(x, centres, config))
    if config.onset:
        lag = int(round(ONSET_LAG_SECONDS * config.sample_rate))
        earlier = _log_mel(np.concatenate([np.zeros(lag, x.dtype), x]), centres, config)  # centred lag earlier
        if config.relative:
            earlier = _relative(earlier, level, config)
        parts.append(onset_strength(earlier.astype(np.float64), log_mel.astype(np.float64))[:, None])
    return np.concatenate(parts, axis=1).astype(np.float32)


def onset_strength(earlier, later):
    """The onset strength (spectral flux) (...,) of log-mel frames (..., bands): the sum over
    bands of each rise max(0, later - earlier). moglow's one definition, for numpy arrays and
    torch tensors alike (it uses only operations both have), in the inputs' precision."""
    return (later - earlier).clip(min=0).sum(-1)


def warn_if_band_limited(sample_rate: int, config: SpeechFeatureConfig, source: str) -> None:
    """UserWarning naming `source` when audio at `sample_rate` Hz holds nothing above its
    Nyquist frequency sample_rate / 2 < config.fmax: the log-mel bands above it are empty, so
    the features differ from those of speech recorded at >= 2 * fmax Hz, as in training."""
    nyquist = sample_rate / 2
    if nyquist < config.fmax:
        warnings.warn(
            f"{source}: audio at {sample_rate} Hz holds no frequencies above {nyquist:g} Hz, so the log-mel "
            f"bands above {nyquist:g} Hz (of {config.fmin:g}-{config.fmax:g} Hz) are empty and the speech "
            f"features differ from the training ones; use speech recorded at >= {2 * config.fmax:g} Hz to "
            "match training",
            UserWarning,
            stacklevel=3,
        )


def _relative(log_mel: np.ndarray, level: float, config: SpeechFeatureConfig) -> np.ndarray:
    """Log-mel (T, bands) relative to the speaking `level`, floored config.level_range below it."""
    return np.maximum(log_mel - np.float32(level), np.float32(-config.level_range))


def _log_mel(x: np.ndarray, centres: np.ndarray, config: SpeechFeatureConfig) -> np.ndarray:
    """(T, num_mels) natural-log mel power of x (at config.sample_rate) at frame centres (samples)."""
    n_fft = config.resolved_n_fft
    window = get_window("hann", n_fft, fftbins=True).astype(np.float32)
    filters = _mel_filterbank(config.sample_rate, n_fft, config.num_mels, config.fmin, config.fmax)

    def mel_power(frames: np.ndarray) -> np.ndarray:
        spectrum = scipy.fft.rfft(frames * window, axis=1)
        return (spectrum.real**2 + spectrum.imag**2) @ filters.T

    return np.log(np.maximum(_framewise(mel_power, x, centres, n_fft), config.log_floor))


def _prosody(x: np.ndarray, centres: np.ndarray, config: SpeechFeatureConfig) -> np.ndarray:
    """(T, 3): log energy, log F0 (Hz) and voicing of x (at config.sample_rate) at frame centres."""
    n_fft = config.resolved_n_fft
    window = get_window("hann", n_fft, fftbins=True).astype(np.float32)

    def mean_square(frames: np.ndarray) -> np.ndarray:
        return ((frames * window) ** 2).sum(axis=1) / (window**2).sum()

    log_energy = np.log(np.maximum(_framewise(mean_square, x, centres, n_fft), config.log_floor))
    length = yin_frame_length(config.sample_rate)
    pitch = _framewise(lambda frames: yin(frames, config.sample_rate), x, centres, length)
    voiced = pitch[:, 1] > 0
    return np.stack([log_energy, log_f0_track(pitch[:, 0], voiced), voiced.astype(np.float64)], axis=1)


@lru_cache(maxsize=16)
def _mel_filterbank(sample_rate: int, n_fft: int, num_mels: int, fmin: float, fmax: float) -> np.ndarray:
    """(num_mels, n_fft // 2 + 1) float32 Slaney mel filters (area-normalised triangles).

    Raises ConfigError if a band falls between FFT bins (too many bands for this n_fft).
    """
    edges_hz = _mel_to_hz(np.linspace(_hz_to_mel(fmin), _hz_to_mel(fmax), num_mels + 2))
    bins_hz = np.arange(n_fft // 2 + 1) * sample_rate / n_fft
    low, centre, high = edges_hz[:-2, None], edges_hz[1:-1, None], edges_hz[2:, None]
    rising = (bins_hz - low) / (centre - low)
    falling = (high - bins_hz) / (high - centre)
    filters = np.maximum(0.0, np.minimum(rising, falling)) * (2.0 / (high - low))
    empty = np.flatnonzero(filters.max(axis=1) == 0)
    if empty.size:
        raise ConfigError(
            f"speech feature config: mel band {int(empty[0])} of num_mels={num_mels} holds no FFT bin at "
            f"n_fft={n_fft}; use fewer bands or a larger n_fft"
        )
    filters = filters.astype(np.float32)
    filters.flags.writeable = False
    return filters


_MEL_LINEAR_HZ = 200.0 / 3  # Hz per mel below 1 kHz
_MEL_BREAK_HZ = 1000.0
_MEL_BREAK = _MEL_BREAK_HZ / _MEL_LINEAR_HZ  # 15 mels at 1 kHz
_MEL_LOG_STEP = math.log(6.4) / 27  # log-Hz per mel above 1 kHz


def _hz_to_mel(hz: np.ndarray | float) -> np.ndarray:
    hz = np.asarray(hz, dtype=np.float64)
    logarithmic = _MEL_BREAK + np.log(np.maximum(hz, _MEL_BREAK_HZ) / _MEL_BREAK_HZ) / _MEL_LOG_STEP
    return np.where(hz < _MEL_BREAK_HZ, hz / _MEL_LINEAR_HZ, logarithmic)


def _mel_to_hz(mel: np.ndarray) -> np.ndarray:
    logarithmic = _MEL_BREAK_HZ * np.exp(_MEL_LOG_STEP * (np.maximum(mel, _MEL_BREAK) - _MEL_BREAK))
    return np.where(mel < _MEL_BREAK, mel * _MEL_LINEAR_HZ, logarithmic)


def _resample(x: np.ndarray, rate: int, target: int) -> np.ndarray:
    """x resampled from `rate` to `target` Hz by polyphase filtering at the exact ratio."""
    if rate == target:
        return x
    ratio = Fraction(target, rate)
    return resample_poly(x, ratio.numerator, ratio.denominator).astype(np.float32)


def _framewise(fn: Callable[[np.ndarray], np.ndarray], x: np.ndarray, centres: np.ndarray, length: int) -> np.ndarray:
    """fn applied to the frames (B, length) of x centred on `centres`, in blocks, concatenated.

    Sample `length // 2` of frame t is x[centres[t]]; samples outside x are zeros.
    """
    half = length // 2
    padded = np.pad(x, (half, max(0, int(centres[-1]) + length - half - len(x))))
    windows = sliding_window_view(padded, length)
    return np.concatenate([fn(windows[centres[i : i + _BLOCK_FRAMES]]) for i in range(0, len(centres), _BLOCK_FRAMES)])
