"""Frame-rate conversion: slerp of rotations, linear interpolation of translations.

Source frame i lies at i / motion.fps seconds and output frame k at k / fps seconds; the output
holds every frame whose time lies within the source's span [0, (T - 1) / motion.fps].
"""

from __future__ import annotations

import numpy as np

from moglow.errors import ConfigError
from moglow.motion.skeleton import Motion


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation between unit quaternions q0, q1 (..., 4) at fractions t
    (broadcast against q0[..., 0]); the shorter arc is taken (q1 sign-aligned to q0)."""
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where((dot < 0)[..., None], -q1, q1)
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    angle = np.arccos(dot)
    sin = np.sin(angle)
    small = sin < 1e-8
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * angle) / safe)
    w1 = np.where(small, t, np.sin(t * angle) / safe)
    q = w0[..., None] * q0 + w1[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _check_fps(fps: float) -> float:
    if not np.isfinite(fps) or fps <= 0:
        raise ConfigError(f"fps: {fps!r} is not a positive frame rate; give frames per second, e.g. 20.")
    return float(fps)


def resample(motion: Motion, fps: float) -> Motion:
    """`motion` at `fps` frames/second: output frame k is source time k / fps."""
    fps = _check_fps(fps)
    T = motion.num_frames
    if T < 2:
        return Motion(motion.skeleton, fps, motion.rotations.copy(), motion.positions.copy())
    step = motion.fps / fps  # source frames per output frame
    count = int(np.floor((T - 1) / step + 1e-9)) + 1
    x = np.arange(count) * step
    i0 = np.minimum(np.floor(x + 1e-9).astype(np.int64), T - 2)
    frac = np.clip(x - i0, 0.0, 1.0)
    rot = slerp(motion.rotations[i0], motion.rotations[i0 + 1], frac[:, None])
    f = frac[:, None, None]
    pos = (1.0 - f) * motion.positions[i0] + f * motion.positions[i0 + 1]
    return Motion(motion.skeleton, fps, rot, pos)


def phase_sequences(motion: Motion, fps: float) -> list[Motion]:
    """The paper's phase-offset augmentation: when motion.fps / fps is an integer k, the k
    sequences of every k-th frame starting at frames 0 .. k-1 (60 -> 20 fps: three); for any
    other ratio, `[resample(motion, fps)]`."""
    fps = _check_fps(fps)
    ratio = motion.fps / fps
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-6 * ratio:
        return [resample(motion, fps)]
    return [
        Motion(motion.skeleton, fps, motion.rotations[p::k].copy(), motion.positions[p::k].copy())
        for p in range(min(k, motion.num_frames))
    ]
