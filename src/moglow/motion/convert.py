"""`moglow convert`: a BVH resampled and/or cut down to a joint selection, written as BVH."""

from __future__ import annotations

import os

import numpy as np

from moglow.errors import BVHError
from moglow.limits import frame_rate
from moglow.motion.bvh import read_bvh, write_bvh
from moglow.motion.joints import select_joints
from moglow.motion.resample import resample
from moglow.motion.skeleton import Motion


def subset_motion(motion: Motion, keep: list[int]) -> Motion:
    """`motion` on the joints `keep` (sorted, each one's parent kept). A kept joint that lost
    all its child joints gets an End Site at the offset of the longest of them, so its bone
    still reaches where its farthest child began (a hand: the longest finger's base)."""
    keep = sorted(keep)
    skeleton = motion.skeleton.subset(keep)
    kept = set(keep)
    for new, old in enumerate(keep):
        children = motion.skeleton.children(old)
        if children and not kept.intersection(children) and new not in skeleton.end_sites:
            offsets = motion.skeleton.offsets[children]
            skeleton.end_sites[new] = offsets[np.argmax(np.linalg.norm(offsets, axis=1))]
    return Motion(skeleton, motion.fps, motion.rotations[:, keep], motion.positions[:, keep])


def convert_bvh(
    in_path: str | os.PathLike,
    out_path: str | os.PathLike,
    fps: float | None = None,
    joints: str | list[str] | None = None,
) -> Motion:
    """Read `in_path`, keep the joints `joints` (preset or names, see `select_joints`; all if
    None), resample to `fps` (frames/second; unchanged if None) and write `out_path`
    atomically. Returns the Motion written."""
    if fps is not None:
        fps = frame_rate(fps)
    motion = read_bvh(in_path)
    if motion.num_frames == 0:
        raise BVHError(
            f"{in_path}: holds no frames (Frames: 0), so there is nothing to convert and no file was "
            "written; give a BVH with motion"
        )
    if joints is not None:
        motion = subset_motion(motion, select_joints(motion.skeleton, joints, source=str(in_path)))
    if fps is not None:
        motion = resample(motion, fps)
    write_bvh(motion, out_path)
    return motion
