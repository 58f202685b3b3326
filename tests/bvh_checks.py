"""Checks of BVH text as other tools read it: channel values as numbers, without our parser's
conversions. `assert_channels_follow_rotations` is applied to every BVH the suite writes in
its own process (conftest.py) and called on the outputs of CLI runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from moglow.motion.bvh import parse_bvh
from moglow.motion.skeleton import ROTATION_CHANNELS

STEP_LIMIT_DEGREES = 90.0
# Euler channels change at up to 1 / cos(middle angle) times the rotation's own rate: twice at
# the writer's 60-degree margin (SAFE_MIDDLE_DEGREES); far more only near gimbal lock, or in a
# flip.
STEP_PER_TURN = 2.0


def frame_rows(text: str) -> np.ndarray:
    """(T, C) channel values of BVH text, read without our parser."""
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Frame Time"))
    return np.loadtxt(lines[at + 1 :], ndmin=2)


def channel_steps(text: str) -> tuple[np.ndarray, np.ndarray]:
    """Per frame step and joint: the largest change of any of its rotation channels and the
    angle its rotation turns by (geodesic), both in degrees, (T - 1, J) each. Joints without
    rotation channels give 0."""
    motion = parse_bvh(text, "written")
    width = sum(len(ch) for ch in motion.skeleton.channels)
    values = frame_rows(text).reshape(motion.num_frames, width) if motion.num_frames else np.zeros((0, width))
    joint_of = np.array([j for j, ch in enumerate(motion.skeleton.channels) for _ in ch])
    is_rotation = np.array([c in ROTATION_CHANNELS for ch in motion.skeleton.channels for c in ch])
    T, J = motion.num_frames, motion.skeleton.num_joints
    steps = np.zeros((max(T - 1, 0), J))
    if T > 1 and is_rotation.any():
        column_steps = np.abs(np.diff(values[:, is_rotation], axis=0))
        np.maximum.at(steps.T, joint_of[is_rotation], column_steps.T)
    dots = np.abs(np.sum(motion.rotations[1:] * motion.rotations[:-1], axis=-1))
    turns = np.degrees(2 * np.arccos(np.clip(dots, 0.0, 1.0)))
    return steps, turns


def assert_channels_follow_rotations(
    text_or_path: str | Path, limit: float = STEP_LIMIT_DEGREES, per_turn: float = STEP_PER_TURN
) -> None:
    """No rotation channel changes by more than `limit` degrees from one frame to the next
    unless the joint's rotation itself turns that far in that frame (the step is at most
    `per_turn` times the turn)."""
    text = Path(text_or_path).read_text() if isinstance(text_or_path, Path) else text_or_path
    steps, turns = channel_steps(text)
    bad = (steps > limit) & (steps > per_turn * turns)
    if bad.any():
        names = parse_bvh(text, "written").skeleton.names
        where = [f"frame {t + 1}, {names[j]}: {steps[t, j]:.0f} for {turns[t, j]:.0f}" for t, j in np.argwhere(bad)[:5]]
        raise AssertionError(
            f"{bad.sum()} channel steps over {limit:g} degrees where the rotation turns less "
            f"(channel step for the rotation's turn): {'; '.join(where)}"
        )
