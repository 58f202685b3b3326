"""Pitch (F0) of speech frames by YIN (de Cheveigne and Kawahara 2002), vectorised over frames.

`yin` finds F0 between F0_MIN_HZ and F0_MAX_HZ in frames of `yin_frame_length` samples;
`log_f0_track` turns per-frame estimates into a continuous log-F0 curve.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft

F0_MIN_HZ = 50.0
F0_MAX_HZ = 500.0
YIN_THRESHOLD = 0.15  # a frame is voiced if its normalised difference dips below this


def yin_frame_length(sample_rate: int) -> int:
    """Samples per YIN frame: two periods of the lowest F0 (the lag range plus its window)."""
    return 2 * math.ceil(sample_rate / F0_MIN_HZ)


def yin(frames: np.ndarray, sample_rate: int) -> np.ndarray:
    """(B, 2): F0 in Hz and voicing (1/0) of frames (B, 2 * tau_max) at `sample_rate` Hz.

    The difference function d(tau) = sum_j (x_j - x_{j+tau})^2 over the first half of the
    frame is normalised by its running mean; the first local minimum below YIN_THRESHOLD
    between the F0_MAX_HZ and F0_MIN_HZ periods is refined by a parabola. Unvoiced frames
    have F0 0.
    """
    x = frames.astype(np.float64)
    tau_max = x.shape[1] // 2
    size = scipy.fft.next_fast_len(x.shape[1])
    cross = scipy.fft.irfft(
        np.conj(scipy.fft.rfft(x[:, :tau_max], size, axis=1)) * scipy.fft.rfft(x, size, axis=1), size, axis=1
    )[:, : tau_max + 1]
    energy = np.concatenate([np.zeros((len(x), 1)), np.cumsum(x**2, axis=1)], axis=1)
    lags = np.arange(tau_max + 1)
    shifted = energy[:, lags + tau_max] - energy[:, lags]
    diff = np.maximum(energy[:, [tau_max]] + shifted - 2 * cross, 0.0)
    running = np.cumsum(diff[:, 1:], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        normalised = np.where(running > 0, diff[:, 1:] * lags[1:] / running, 1.0)
    normalised = np.concatenate([np.ones((len(x), 1)), normalised], axis=1)

    tau_min = max(1, math.floor(sample_rate / F0_MAX_HZ))
    prev, here, nxt = normalised[:, tau_min - 1 : -2], normalised[:, tau_min:-1], normalised[:, tau_min + 1 :]
    dip = (here < YIN_THRESHOLD) & (here <= prev) & (here < nxt)
    voiced = dip.any(axis=1)
    first = np.argmax(dip, axis=1)
    rows = np.arange(len(x))
    y0, y1, y2 = prev[rows, first], here[rows, first], nxt[rows, first]
    curvature = y0 - 2 * y1 + y2
    offset = np.where(curvature > 0, 0.5 * (y0 - y2) / np.where(curvature > 0, curvature, 1.0), 0.0)
    f0 = sample_rate / (tau_min + first + offset)
    return np.stack([np.where(voiced, f0, 0.0), voiced.astype(np.float64)], axis=1)


def log_f0_track(f0: np.ndarray, voiced: np.ndarray) -> np.ndarray:
    """(T,) natural log of F0 (Hz) from per-frame f0 (T,) and voiced (T,) bool: linear through
    unvoiced frames, held at the ends; the log of the geometric middle of the F0 range if no
    frame is voiced."""
    t = np.arange(len(f0))
    if not voiced.any():
        return np.full(len(f0), 0.5 * math.log(F0_MIN_HZ * F0_MAX_HZ))
    return np.interp(t, t[voiced], np.log(f0[voiced]))
