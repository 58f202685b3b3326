"""Synthetic skeletons and takes for the motion tests (no files needed).

`symmetric_skeleton()`: 22 joints, Y up, facing +Z, the character's left at +X, left and right
offsets exact mirror images: Hips (6 channels), Spine, Chest, Neck, Head, HeadEnd (a helper
leaf), per side Shoulder, Arm, ForeArm, Hand, HandIndex1 (a finger), UpLeg, Leg, Foot.
"""

from __future__ import annotations

import numpy as np

from moglow.motion.rotations import euler_to_quat, expmap_to_quat, quat_multiply, quat_rotate
from moglow.motion.skeleton import Motion, Skeleton

ROT = ("Zrotation", "Yrotation", "Xrotation")
POS = ("Xposition", "Yposition", "Zposition")


def symmetric_skeleton(lateral: int = 0) -> Skeleton:
    """The test skeleton; `lateral` = 2 swaps x and z, so left/right lie along Z (facing -X)."""
    joints = [  # name, parent, offset (left = +x)
        ("Hips", -1, (0, 90, 0)),
        ("Spine", 0, (0, 10, -1)),
        ("Chest", 1, (0, 15, 0)),
        ("Neck", 2, (0, 20, 0)),
        ("Head", 3, (0, 8, 2)),
        ("HeadEnd", 4, (0, 12, 0)),
    ]
    for side, s in (("Left", 1), ("Right", -1)):
        base = len(joints)
        joints += [
            (f"{side}Shoulder", 2, (5 * s, 15, 0)),
            (f"{side}Arm", base, (12 * s, 0, 0)),
            (f"{side}ForeArm", base + 1, (28 * s, 0, -1)),
            (f"{side}Hand", base + 2, (25 * s, 0, 0)),
            (f"{side}HandIndex1", base + 3, (8 * s, 0, 1)),
        ]
    for side, s in (("Left", 1), ("Right", -1)):
        base = len(joints)
        joints += [
            (f"{side}UpLeg", 0, (10 * s, -5, 0)),
            (f"{side}Leg", base, (0, -45, 1)),
            (f"{side}Foot", base + 1, (0, -42, -2)),
        ]
    names = [j[0] for j in joints]
    offsets = np.array([j[2] for j in joints], dtype=np.float64)
    end_sites = {names.index("HeadEnd"): np.zeros(3)}
    for side, s in (("Left", 1), ("Right", -1)):
        end_sites[names.index(f"{side}HandIndex1")] = np.array([3.0 * s, 0, 0])
        end_sites[names.index(f"{side}Foot")] = np.array([0, -5.0, 12])
    if lateral == 2:
        offsets = offsets[:, [2, 1, 0]]
        end_sites = {k: v[[2, 1, 0]] for k, v in end_sites.items()}
    # Reorder into depth-first file order (parents before children, subtrees contiguous).
    parents = np.array([j[1] for j in joints])
    order: list[int] = []

    def visit(j: int) -> None:
        order.append(j)
        for c in np.flatnonzero(parents == j):
            visit(int(c))

    visit(0)
    remap = {old: new for new, old in enumerate(order)}
    return Skeleton(
        names=[names[j] for j in order],
        parents=np.array([remap[parents[j]] if parents[j] >= 0 else -1 for j in order]),
        offsets=offsets[order],
        channels=[POS + ROT if j == 0 else ROT for j in order],
        end_sites={remap[k]: v for k, v in end_sites.items()},
    )


def random_motion(skeleton: Skeleton, frames: int, fps: float, seed: int, degrees: float = 35.0) -> Motion:
    """A smooth random take: every joint rotates by sums of sinusoids (up to about `degrees`),
    the hips walk a curved path, bob and turn through more than 360 degrees."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    J = skeleton.num_joints
    freq = rng.uniform(0.1, 1.5, size=(3, J, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(3, J, 3))
    amp = np.radians(degrees) / 3 * rng.uniform(0.3, 1.0, size=(3, J, 3))
    expmap = np.sum(amp * np.sin(2 * np.pi * freq * t[:, None, None, None] + phase), axis=1)
    rotations = expmap_to_quat(expmap)
    yaw = 0.9 * t + 0.6 * np.sin(0.7 * t)
    turn = np.stack([np.zeros_like(yaw), np.sin(yaw / 2), np.zeros_like(yaw), np.cos(yaw / 2)], axis=-1)
    rotations[:, 0] = quat_multiply(turn, rotations[:, 0])
    positions = np.broadcast_to(skeleton.offsets, (frames, J, 3)).copy()
    positions[:, 0] = np.stack(
        [40 * np.sin(0.3 * t) + 10 * t, 90 + 2 * np.sin(3 * t), 25 * np.cos(0.2 * t) - 5 * t], axis=-1
    )
    return Motion(skeleton, fps, rotations, positions)


def turned_z_up(motion: Motion) -> Motion:
    """The take turned +90 degrees about X at the root, so that its up (+Y) points along +Z."""
    turn = euler_to_quat(np.array([90.0, 0.0, 0.0]), "XYZ")
    rotations, positions = motion.rotations.copy(), motion.positions.copy()
    rotations[:, 0] = quat_multiply(turn, rotations[:, 0])
    positions[:, 0] = quat_rotate(turn, positions[:, 0])
    return Motion(motion.skeleton, motion.fps, rotations, positions)


def near_gimbal_lock_motion(frames: int = 400, fps: float = 20.0, seed: int = 6) -> Motion:
    """`random_motion` on the test skeleton (every joint ZYX) with forearms bent about Y through
    70..106 degrees, then turned about Z by up to 25 degrees, with a sampled model's jitter (1
    degree per frame): the ZYX middle angle hovers about its gimbal lock at 90, as FB-C's
    forearms do; the hips turn about Y (ZYX's middle axis) through about 1000 degrees."""
    motion = random_motion(symmetric_skeleton(), frames, fps, seed=seed)
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    rotations = motion.rotations.copy()
    for k, name in enumerate(("LeftForeArm", "RightForeArm")):
        bend, swing = (90.0 - 2 * k) + 16.0 * np.sin(2 * np.pi * 0.2 * t), 5.0 + 20.0 * np.sin(2 * np.pi * 0.13 * t + k)
        bend, swing = bend + rng.normal(0, 1, frames), swing + rng.normal(0, 1, frames)
        zeros = np.zeros(frames)
        rotations[:, motion.skeleton.index(name)] = quat_multiply(
            euler_to_quat(np.stack([zeros, bend, zeros], axis=-1), "ZYX"),
            euler_to_quat(np.stack([swing, zeros, zeros], axis=-1), "ZYX"),
        )
    return Motion(motion.skeleton, fps, rotations, motion.positions)
