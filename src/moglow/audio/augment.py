"""Speech augmentation (`moglow prepare --augment`): a take's audio as another microphone, room
and voice would give it, before featurisation, so that a model hears what voices share.

Each augmented copy of a take draws, from a generator seeded by (seed, copy, take name):
- gain: a level change, uniform in +-gain_db dB (no clipping: features read float samples);
- tilt: a spectral slope about 1 kHz, uniform in +-tilt_db dB per octave (below 50 Hz flat),
  as another microphone's or room's colour;
- noise: a pink noise floor (power 1/f above 50 Hz), uniform in noise_db = (low, high) dB below
  the recording's speaking power (the 90th percentile of 50 ms frames' mean square), as a
  room's; ZEGGS pauses are digital silence, other recordings' are not;
- speed: a tape-speed change by resampling, the factor uniform in 1 +- speed (a rational
  number with a denominator of at most 100): pitch, formants and tempo scale together. The
  caller stretches the motion alike (`moglow.data.prepare`): the take lasts 1 / factor as long.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass
from fractions import Fraction
from numbers import Integral, Real

import numpy as np
import scipy.fft
from scipy.signal import resample_poly

from moglow.errors import ConfigError
from moglow.formats.settings import config_from_dict, settings_dict

MAX_COPIES = 16
_FLAT_BELOW_HZ = 50.0  # tilt and pink noise are flat below this
_LEVEL_FRAME_SECONDS = 0.05


@dataclass(frozen=True)
class SpeechAugmentConfig:
    """How many augmented copies of every take's training speech `moglow prepare` adds and the
    ranges they are drawn from; recorded in the corpus manifest. copies: 0 = none; seed: the
    draws' seed; gain_db, tilt_db (dB per octave), speed (fraction): half-widths of uniform
    ranges about no change; noise_db: (low, high) dB below the speaking power, or None for no
    noise."""

    copies: int = 0
    seed: int = 0
    gain_db: float = 12.0
    tilt_db: float = 3.0
    noise_db: tuple[float, float] | None = (15.0, 45.0)
    speed: float = 0.08

    def __post_init__(self) -> None:
        if isinstance(self.noise_db, list):
            object.__setattr__(self, "noise_db", tuple(self.noise_db))
        _validate(self)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["noise_db"] = list(self.noise_db) if self.noise_db is not None else None
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SpeechAugmentConfig:
        """Inverse of `to_dict`; missing keys take their defaults, unknown keys are refused."""
        return config_from_dict(cls, d, "speech augmentation")

    @classmethod
    def from_settings(cls, items: list[str]) -> SpeechAugmentConfig:
        """The config with `key=value` items (the command line's `--augment`) applied, each
        value read as JSON, e.g. ['copies=2', 'noise_db=[20,40]', 'speed=0.05']."""
        return cls.from_dict(
            settings_dict(items, "speech augmentation setting", "copies=2", "a number, a list or null")
        )


def _validate(c: SpeechAugmentConfig) -> None:
    """ConfigError naming the first invalid field, its value and what is allowed."""

    def number(value, name: str, integer: bool = False) -> float:
        kind = Integral if integer else Real
        if isinstance(value, bool) or not isinstance(value, kind) or not math.isfinite(value):
            raise ConfigError(
                f"speech augmentation: {name}={value!r} must be {'an integer' if integer else 'a number'}"
            )
        return value

    if not 0 <= number(c.copies, "copies", integer=True) <= MAX_COPIES:
        raise ConfigError(f"speech augmentation: copies={c.copies} is invalid; use 0 (none) to {MAX_COPIES}")
    if number(c.seed, "seed", integer=True) < 0:
        raise ConfigError(f"speech augmentation: seed={c.seed} is invalid; use 0 or more")
    for name, high in (("gain_db", 40.0), ("tilt_db", 12.0), ("speed", 0.5)):
        if not 0 <= number(getattr(c, name), name) <= high:
            raise ConfigError(f"speech augmentation: {name}={getattr(c, name)!r} is invalid; use 0 to {high:g}")
    if c.noise_db is not None:
        if not isinstance(c.noise_db, tuple) or len(c.noise_db) != 2:
            shown = list(c.noise_db) if isinstance(c.noise_db, tuple) else c.noise_db
            raise ConfigError(f"speech augmentation: noise_db={shown!r}: give [low, high] dB or null")
        low, high = (number(v, "noise_db") for v in c.noise_db)
        if not 0 <= low <= high:
            raise ConfigError(
                f"speech augmentation: noise_db={list(c.noise_db)!r} is invalid; give 0 <= low <= high dB "
                "below the speaking level, e.g. [15, 45]"
            )


@dataclass(frozen=True)
class Augmentation:
    """One augmented copy's draws: gain_db, tilt_db (per octave), noise_db (below the speaking
    power; None: no noise), speed (the tape-speed factor as a fraction, p / q)."""

    gain_db: float
    tilt_db: float
    noise_db: float | None
    speed: Fraction

    def to_dict(self) -> dict:
        return {
            "gain_db": round(self.gain_db, 4),
            "tilt_db": round(self.tilt_db, 4),
            "noise_db": None if self.noise_db is None else round(self.noise_db, 4),
            "speed": [self.speed.numerator, self.speed.denominator],
        }


def _generator(config: SpeechAugmentConfig, take: str, copy: int, stream: int) -> np.random.Generator:
    """The generator of one copy's draws (stream 0) or noise (stream 1)."""
    return np.random.default_rng([config.seed, copy, zlib.crc32(take.encode()), stream])


def noise_generator(config: SpeechAugmentConfig, take: str, copy: int) -> np.random.Generator:
    """The generator of copy `copy` of take `take`'s noise (`augment_speech`)."""
    return _generator(config, take, copy, 1)


def draw(config: SpeechAugmentConfig, take: str, copy: int) -> Augmentation:
    """The draws of copy `copy` (1 ..) of take `take`."""
    rng = _generator(config, take, copy, 0)
    gain, tilt, u_noise, u_speed = rng.uniform(-1.0, 1.0, 2).tolist() + rng.uniform(0.0, 1.0, 2).tolist()
    noise = (
        None if config.noise_db is None else config.noise_db[0] + u_noise * (config.noise_db[1] - config.noise_db[0])
    )
    speed = Fraction(1.0 + (2.0 * u_speed - 1.0) * config.speed).limit_denominator(100)
    return Augmentation(gain * config.gain_db, tilt * config.tilt_db, noise, speed)


def _speaking_power(samples: np.ndarray, sample_rate: int) -> float:
    """The 90th percentile of 50 ms frames' mean square (the whole signal's if shorter)."""
    n = max(1, int(round(_LEVEL_FRAME_SECONDS * sample_rate)))
    frames = samples[: len(samples) // n * n].reshape(-1, n) if len(samples) >= n else samples[None]
    return float(np.quantile(np.mean(frames.astype(np.float64) ** 2, axis=1), 0.9))


def _octaves(num_samples: int, sample_rate: int) -> np.ndarray:
    """log2(max(f, 50 Hz) / 1 kHz) of the rfft bins of `num_samples` samples."""
    f = np.fft.rfftfreq(num_samples, 1.0 / sample_rate)
    return np.log2(np.maximum(f, _FLAT_BELOW_HZ) / 1000.0)


def augment_speech(samples: np.ndarray, sample_rate: int, aug: Augmentation, noise: np.random.Generator) -> np.ndarray:
    """Mono float samples (N,) with `aug` applied: gain and tilt, noise drawn from `noise`
    (`noise_generator`) below the result's speaking power, then the speed change; float32 at the
    same rate, about N / speed samples (`resample_poly`'s ceil(N q / p) for speed p / q)."""
    x = np.asarray(samples, dtype=np.float64)
    octaves = _octaves(len(x), sample_rate)
    y = scipy.fft.irfft(scipy.fft.rfft(x) * 10.0 ** ((aug.gain_db + aug.tilt_db * octaves) / 20.0), n=len(x))
    if aug.noise_db is not None:
        pink = scipy.fft.irfft(scipy.fft.rfft(noise.standard_normal(len(x))) * 2.0 ** (-octaves / 2.0), n=len(x))
        target = _speaking_power(y, sample_rate) * 10.0 ** (-aug.noise_db / 10.0)
        y += pink * math.sqrt(target / max(float(np.mean(pink**2)), 1e-30))
    if aug.speed != 1:
        y = resample_poly(y, aug.speed.denominator, aug.speed.numerator)
    return y.astype(np.float32)
