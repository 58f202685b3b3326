"""Beat consistency: speech onsets against kinematic beats (local minima of hand speed).

- Speech onsets: the onset strength is the spectral flux of the 27-band log-mel spectrogram at
  100 frames/s (`moglow.audio.speech_features`): per frame, the sum over bands of the rise of
  the log-mel energy since the previous frame, scaled to a maximum of 1. An onset is a frame
  that is the largest within +-30 ms and exceeds the mean within +-100 ms by 0.07.
- Kinematic beats: local minima of the hands' speed (the mean of the right and left hand
  speeds, hip-centric, at the evaluation rate) whose prominence (the highest speed within
  +-0.25 s, less the minimum) is at least 5 % of the take's 95th-percentile hand speed; a beat
  lies between the two frames its velocity is the difference of.
- Score: the mean over kinematic beats b of exp(-d(b)^2 / (2 sigma^2)), d(b) the distance in
  seconds to the nearest speech onset, sigma = 0.1 s (`SIGMA_SECONDS`): 1 when every beat
  falls on an onset, near 0 when none is within a few sigma. Compare with the reference's and
  with `chance`, the score of beats at uniformly random times (dense onsets make it high).
- Shifted null: the same beats scored against the take's onsets shifted circularly (modulo
  the take's length) by every `SHIFT_STEP_SECONDS` from `SHIFT_MARGIN_SECONDS` to the length
  less that margin (73 shifts for 40 s). Timing unrelated to this speech scores about as
  well shifted as matched; the empirical p is the fraction of the shifts, and the matched
  score itself, that score at least the matched score (1 / (shifts + 1) at best). Takes are
  pooled per shift: a group's matched and shifted scores are each the mean over all its
  beats (a beat-weighted mean of the takes' scores), at the shifts every take has.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from moglow.audio import SpeechFeatureConfig, onset_strength, speech_features
from moglow.motion.kinematics import derivative_magnitudes

SIGMA_SECONDS = 0.1
ONSET_FPS = 100.0
PROMINENCE_SECONDS = 0.25
PROMINENCE_FRACTION = 0.05
SHIFT_STEP_SECONDS = 0.5
SHIFT_MARGIN_SECONDS = 2.0


def _window_reduce(x: np.ndarray, half: int, reduce) -> np.ndarray:
    """reduce over the centred windows [t - half, t + half] of x (T,), edge-padded."""
    padded = np.pad(x, half, mode="edge")
    return reduce(sliding_window_view(padded, 2 * half + 1), axis=1)


def onset_curve(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """(T,) spectral flux of the log-mel spectrogram at `ONSET_FPS`, max 1 (0 for silence)."""
    mel = speech_features(samples, sample_rate, SpeechFeatureConfig(fps=ONSET_FPS), source="speech onsets")
    mel = mel.astype(np.float64)
    flux = np.concatenate([[0.0], onset_strength(mel[:-1], mel[1:])])
    top = flux.max(initial=0.0)
    return flux / top if top > 0 else flux


def speech_onsets(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """Onset times (N,) in seconds of mono float speech (see the module doc)."""
    strength = onset_curve(samples, sample_rate)
    peak = strength >= _window_reduce(strength, 3, np.max)
    loud = strength >= _window_reduce(strength, 10, np.mean) + 0.07
    return np.flatnonzero(peak & loud) / ONSET_FPS


def kinematic_beats(hand_positions: np.ndarray, fps: float) -> np.ndarray:
    """Beat times (N,) in seconds: prominent local minima of the mean hand speed of
    hand_positions (T, 2, 3) at `fps` (see the module doc)."""
    speed = derivative_magnitudes(hand_positions, fps, 1).mean(axis=1)
    if len(speed) < 3:
        return np.zeros(0)
    inner = np.flatnonzero((speed[1:-1] < speed[:-2]) & (speed[1:-1] <= speed[2:])) + 1
    half = max(1, int(round(PROMINENCE_SECONDS * fps)))
    prominence = _window_reduce(speed, half, np.max)[inner] - speed[inner]
    keep = inner[prominence >= PROMINENCE_FRACTION * np.percentile(speed, 95)]
    return (keep + 0.5) / fps


def beat_consistency(beats: np.ndarray, onsets: np.ndarray, sigma: float = SIGMA_SECONDS) -> float:
    """Mean over `beats` of exp(-d^2 / (2 sigma^2)), d the distance to the nearest of `onsets`
    (seconds); NaN without beats, 0 without onsets."""
    beats, onsets = np.asarray(beats, dtype=np.float64), np.sort(np.asarray(onsets, dtype=np.float64))
    if beats.size == 0:
        return float("nan")
    if onsets.size == 0:
        return 0.0
    i = np.clip(np.searchsorted(onsets, beats), 1, max(1, onsets.size - 1))
    nearest = np.minimum(np.abs(beats - onsets[i - 1]), np.abs(beats - onsets[np.minimum(i, onsets.size - 1)]))
    return float(np.mean(np.exp(-(nearest**2) / (2.0 * sigma**2))))


def chance_consistency(onsets: np.ndarray, seconds: float, sigma: float = SIGMA_SECONDS) -> float:
    """The score of beats spread uniformly over [0, seconds): what timing unrelated to the
    speech gets against these onsets."""
    return beat_consistency(np.arange(0.0, seconds, 1.0 / ONSET_FPS), onsets, sigma)


def shift_offsets(seconds: float, step: float = SHIFT_STEP_SECONDS, margin: float = SHIFT_MARGIN_SECONDS) -> np.ndarray:
    """The shifted null's offsets (S,) in seconds for a take of `seconds`: every `step` from
    `margin` to `seconds - margin` (none for a take under 2 margin)."""
    return np.arange(margin, seconds - margin + 1e-9, step)


def shifted_consistency(beats: np.ndarray, onsets: np.ndarray, seconds: float, offsets: np.ndarray) -> np.ndarray:
    """(S,) `beat_consistency` of `beats` against `onsets` shifted by each of `offsets`
    (seconds), modulo the take's length `seconds`."""
    onsets = np.asarray(onsets, dtype=np.float64)
    return np.array([beat_consistency(beats, np.mod(onsets + o, seconds)) for o in offsets], dtype=np.float64)


def empirical_p(matched: float, shifted: np.ndarray) -> float:
    """(1 + #shifted scoring >= matched) / (1 + #shifted): the matched score counts itself."""
    shifted = np.asarray(shifted, dtype=np.float64)
    return float((1 + np.count_nonzero(shifted >= matched - 1e-12)) / (1 + shifted.size))


def shifted_null(takes: list[tuple[np.ndarray, np.ndarray, float]]) -> dict | None:
    """The pooled shifted null of (beats, onsets, seconds) per take (see the module doc):
    {'score', 'shifted_mean', 'shifted_sd', 'shifts', 'p', 'take_p'} (take_p: each take's own
    p, None for a take without beats); the shifted figures are None for a take too short to
    shift; None without beats."""
    offsets = shift_offsets(min((seconds for _, _, seconds in takes), default=0.0))
    counts = np.array([len(b) for b, _, _ in takes], dtype=np.float64)
    if counts.sum() == 0:
        return None
    score, pooled, take_p = 0.0, np.zeros(offsets.size), []
    for (beats, onsets, seconds), weight in zip(takes, counts / counts.sum()):
        if len(beats) == 0:
            take_p.append(None)
            continue
        matched = beat_consistency(beats, onsets)
        shifted = shifted_consistency(beats, onsets, seconds, offsets)
        score += weight * matched
        pooled += weight * shifted
        take_p.append(empirical_p(matched, shifted) if offsets.size else None)
    has_shifts = offsets.size > 0
    return {
        "score": float(score),
        "shifted_mean": float(pooled.mean()) if has_shifts else None,
        "shifted_sd": float(pooled.std()) if has_shifts else None,
        "shifts": int(offsets.size),
        "p": empirical_p(score, pooled) if has_shifts else None,
        "take_p": take_p,
    }
