"""Joint positions for evaluation and their speed, acceleration and jerk per joint group.

Positions come from forward kinematics at one common frame rate (20 fps by default), in two
variants: `full-body` (world positions as recorded) and `hip-centric` (the root translation
zeroed and its heading removed: `MotionPipeline.hip_centric_positions`, the positions the
style signals use). Derivatives are `moglow.motion.kinematics.derivative_magnitudes` (finite
differences, as the GENEA challenges compute them, also behind the render's histograms); the
mean is over frames and over the joints of a group.

Joint groups: `hands` (the right and left hand joints), `arms` (each hand's ancestors up to,
not including, the joint where the arm branches off the spine: upper arm, forearm, shoulder if
any) and `all` (every joint but the fingers).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from moglow.errors import ConfigError
from moglow.motion.joints import hand_joints, is_finger
from moglow.motion.kinematics import derivative_magnitudes, forward_kinematics
from moglow.motion.pipeline import MotionPipeline, PipelineConfig
from moglow.motion.resample import resample
from moglow.motion.skeleton import Motion, Skeleton

VARIANTS = ("hip-centric", "full-body")
GROUPS = ("hands", "arms", "all")
QUANTITIES = ("speed", "acceleration", "jerk")


def joint_groups(skeleton: Skeleton) -> dict[str, list[int]]:
    """{'hands': [right, left], 'arms': [...], 'all': [...]} joint indices (see the module doc)."""
    hands = list(hand_joints(skeleton, "evaluation"))
    arms = []
    for hand in hands:
        j = int(skeleton.parents[hand])
        while j > 0 and len(skeleton.children(int(skeleton.parents[j]))) == 1:
            arms.append(j)
            j = int(skeleton.parents[j])
        if j > 0:
            arms.append(j)  # the joint whose parent branches (the shoulder or upper arm)
    every = [j for j, name in enumerate(skeleton.names) if not is_finger(name)]
    return {"hands": hands, "arms": sorted(set(arms)), "all": every}


def at_rate(motion: Motion, fps: float, rate: str, fix: str) -> Motion:
    """`motion` resampled to `fps`; a take below it is refused (upsampling would invent
    motion) with a ConfigError naming the `rate` ("the evaluation rate") and the `fix`."""
    if motion.fps < fps * (1 - 1e-6):
        raise ConfigError(f"a take at {motion.fps:g} fps is below {rate} of {fps:g} fps; {fix}")
    return resample(motion, fps) if abs(motion.fps - fps) > 1e-9 * fps else motion


def evaluation_positions(motion: Motion, fps: float = 20.0) -> dict[str, np.ndarray]:
    """{'hip-centric': (T, J, 3), 'full-body': (T, J, 3)} float64 positions of `motion`
    resampled to `fps` (`at_rate`)."""
    motion = at_rate(motion, fps, "the evaluation rate", f"evaluate at its rate or lower (`fps={motion.fps:g}`)")
    pipeline = MotionPipeline(PipelineConfig(fps=fps, joints=[motion.skeleton.names[0]]), motion.skeleton)
    return {"hip-centric": pipeline.hip_centric_positions(motion), "full-body": forward_kinematics(motion)}


def pooled_means(positions: Sequence[np.ndarray], fps: float, groups: dict[str, list[int]]) -> dict:
    """{group: {quantity: mean}} over all frames of several takes (each (T, J, 3)), every
    frame weighing the same; takes shorter than 4 frames are refused."""
    short = [len(p) for p in positions if len(p) < 4]
    if not positions or short:
        raise ConfigError(f"kinematic statistics need takes of at least 4 frames (got {short or 'no takes'})")
    sums = {g: dict.fromkeys(QUANTITIES, 0.0) for g in groups}
    counts = dict.fromkeys(QUANTITIES, 0)
    for p in positions:
        for order, quantity in enumerate(QUANTITIES, start=1):
            magnitudes = derivative_magnitudes(p, fps, order)
            counts[quantity] += len(magnitudes)
            for g, joints in groups.items():
                sums[g][quantity] += float(magnitudes[:, joints].mean(axis=1).sum())
    return {g: {q: sums[g][q] / counts[q] for q in QUANTITIES} for g in groups}


def kinematic_stats(motions: Sequence[Motion], fps: float = 20.0) -> dict[str, dict[str, dict[str, float]]]:
    """Mean speed (units/s), acceleration (units/s^2) and jerk (units/s^3) of `motions`
    (one skeleton) at `fps`: {variant: {group: {quantity: value}}}, variants `VARIANTS`,
    groups `GROUPS`, pooled over every frame of every take."""
    if not motions:
        raise ConfigError("kinematic_stats: no motions given")
    groups = joint_groups(motions[0].skeleton)
    positions = [evaluation_positions(m, fps) for m in motions]
    return {v: pooled_means([p[v] for p in positions], fps, groups) for v in VARIANTS}


def kinematic_ratios(generated: dict, reference: dict) -> dict:
    """generated / reference, entry by entry, of two `kinematic_stats` results (1: as the truth)."""
    return {
        v: {
            g: {
                q: generated[v][g][q] / reference[v][g][q] if reference[v][g][q] > 0 else float("nan")
                for q in generated[v][g]
            }
            for g in generated[v]
        }
        for v in generated
    }
