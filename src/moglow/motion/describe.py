"""A readable summary of a Motion for `moglow inspect`: timing, joint tree, channels, units."""

from __future__ import annotations

import numpy as np

from moglow.motion.joint_maps import describe_scheme
from moglow.motion.joints import top_joint
from moglow.motion.kinematics import forward_kinematics_arrays
from moglow.motion.skeleton import Motion, Skeleton

UNIT_METRES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inches": 0.0254}  # one BVH unit, in metres
TYPICAL_HEIGHT_M = 1.5  # top joint (head, or shoulders of an upper body) above the feet or floor
_MAX_FRAMES = 1000  # frames used for the units guess (evenly spaced)
MAX_TREE_LINES = 300  # joints listed in the joint tree; the rest are counted
MAX_INDENT = 32  # levels of indentation shown; deeper joints are marked with their depth


def guess_units(skeleton: Skeleton, positions: np.ndarray, up: str = "+Y") -> str:
    """Guess the length unit from world joint positions (T, J, 3) measured along `up` (the
    body's up axis, "+Y", "+Z", "-Y", ...; see `up_direction`).

    The measured height is the median over frames of the top joint's height along `up` above
    the lower of the floor (0) and the lowest joint; with no frames it is the height of the
    skeleton's rest pose. The unit is the one that makes it closest to a person's 1.5 m.
    Returns e.g. "cm (measured height 163.2 units along +Y)".
    """
    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) == 0:
        rest = np.zeros((1, skeleton.num_joints, 4))
        rest[..., 3] = 1.0
        positions = forward_kinematics_arrays(skeleton, rest, skeleton.offsets[None])[1]
    heights = (-1.0 if up[0] == "-" else 1.0) * positions[..., "XYZ".index(up[1])]
    height = float(np.median(heights.max(axis=1) - np.minimum(heights.min(axis=1), 0.0)))
    if not height > 0:
        return f"unknown (measured height {height:.1f} units along {up})"
    unit = min(UNIT_METRES, key=lambda u: abs(np.log(height * UNIT_METRES[u] / TYPICAL_HEIGHT_M)))
    return f"{unit} (measured height {height:.1f} units along {up})"


def blender_import_settings(units: str, up: str | None) -> str:
    """The options of Blender's File > Import > Motion Capture (.bvh) that show a file with
    these `units` (a `guess_units` answer) and `up` axis upright at its real size in metres."""
    unit = units.split()[0]
    scale = f"Scale {UNIT_METRES[unit]:g} ({unit} to metres)" if unit in UNIT_METRES else "Scale 1"
    up = up or "+Y"
    forward = "Y" if up[1] == "Z" else "-Z"
    return f"{scale}, Forward {forward}, Up {up.lstrip('+')}, Update Scene FPS and Update Scene Duration on"


def up_direction(motion: Motion, max_frames: int = 200) -> str | None:
    """The axis the body's up points along, "+Y" for the BVH this package reads: the sign and
    axis of the largest component of the median vector from the root to the head (or chest,
    see `joints.top_joint`) over up to `max_frames` evenly spaced frames. None when the
    skeleton has no such joint."""
    head = top_joint(motion.skeleton)
    if head is None or motion.num_frames == 0:
        return None
    frames = np.linspace(0, motion.num_frames - 1, min(motion.num_frames, max_frames)).astype(np.int64)
    world = forward_kinematics_arrays(motion.skeleton, motion.rotations[frames], motion.positions[frames])[1]
    up = np.median(world[:, head] - world[:, 0], axis=0)
    axis = int(np.argmax(np.abs(up)))
    return f"{'+' if up[axis] >= 0 else '-'}{'XYZ'[axis]}"


def check_y_up(motion: Motion, source: str, error: type[Exception]) -> None:
    """Raise `error` naming `source` when the body's up is measurably not +Y."""
    up = up_direction(motion)
    if up not in (None, "+Y"):
        raise error(f"{source}: the head is along {up} from the root, but moglow reads Y-up BVH; {_Y_UP_FIX}")


_Y_UP_FIX = (
    "export the take again with Y up (Blender's BVH export writes Blender's Z up: select the "
    "armature, rotate it -90 degrees about X, Object > Apply > Rotation, then export)"
)


def describe_motion(motion: Motion, source: str) -> str:
    """Multi-line summary: frames, fps, duration, joint and channel counts, units guess (along
    the up axis), up axis, the settings that import it into Blender upright in metres, and
    the joint tree (indented by depth) with each joint's channels in file order."""
    skeleton = motion.skeleton
    frames = np.linspace(0, motion.num_frames - 1, min(motion.num_frames, _MAX_FRAMES)).astype(np.int64)
    world = forward_kinematics_arrays(skeleton, motion.rotations[frames], motion.positions[frames])[1]
    up = up_direction(motion)
    units = guess_units(skeleton, world, up or "+Y")
    orders = sorted({skeleton.rotation_order(j) for j in range(skeleton.num_joints)} - {""})
    num_channels = sum(len(c) for c in skeleton.channels)
    lines = [
        f"{source}",
        f"  frames:   {motion.num_frames} at {motion.fps:g} fps ({motion.duration:.2f} s)",
        f"  joints:   {skeleton.num_joints}, {num_channels} channels, {len(skeleton.end_sites)} End Sites, "
        f"rotation order {', '.join(orders) or 'none'}",
        f"  units:    {units}",
        f"  up:       {_describe_up(up)}",
        f"  blender:  import with {blender_import_settings(units, up)}",
        f"  maps:     {describe_scheme(skeleton)}",
        "  joint tree [channels]:",
    ]
    depth = np.zeros(skeleton.num_joints, dtype=np.int64)
    for j, p in enumerate(skeleton.parents):  # parents come before their children
        depth[j] = 0 if p < 0 else depth[p] + 1
    for j in range(min(skeleton.num_joints, MAX_TREE_LINES)):
        end_site = " + End Site" if j in skeleton.end_sites else ""
        deep = f"(level {depth[j]}) " if depth[j] > MAX_INDENT else ""
        indent = "  " * min(depth[j], MAX_INDENT)
        lines.append(f"    {indent}{deep}{skeleton.names[j]} [{' '.join(skeleton.channels[j])}]{end_site}")
    if skeleton.num_joints > MAX_TREE_LINES:
        lines.append(
            f"    ... and {skeleton.num_joints - MAX_TREE_LINES} more joints (the deepest at level {depth.max()})"
        )
    return "\n".join(lines)


def _describe_up(up: str | None) -> str:
    if up is None:
        return "unknown (no head or chest joint to measure it)"
    if up == "+Y":
        return "+Y (root to head)"
    return f"{up} (root to head): moglow reads Y-up BVH; to train on it, {_Y_UP_FIX}"
