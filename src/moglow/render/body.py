"""The drawn character: capsules (thick rounded segments) between keypoints of a skeleton.

A `BodyModel` is made once per skeleton from its joint names and rest pose; `body_keypoints`
turns a Motion into per-frame keypoints (the joints' world positions plus the head centre and
a face marker). Sizes are fractions of the shoulder width, so any skeleton and any length unit
gives the same look. Y is up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from moglow.errors import ConfigError
from moglow.motion.joints import hand_joints, is_finger, joint_side
from moglow.motion.kinematics import forward_kinematics_arrays
from moglow.motion.rotations import quat_conjugate, quat_rotate
from moglow.motion.skeleton import Motion, Skeleton

UP = np.array([0.0, 1.0, 0.0])

# Radii as fractions of the shoulder width (the distance between the upper-arm joints).
RADIUS = {
    "torso": 0.24,
    "bridge": 0.2,
    "neck": 0.13,
    "arm": 0.12,
    "leg": 0.15,
    "foot": 0.1,
    "hand": 0.13,
    "palm": 0.06,
    "finger": 0.028,
    "head": 0.4,
    "face": 0.07,
}
COLOURS = {  # RGB in [0, 1]
    0: (0.29, 0.33, 0.41),  # centre line: slate
    1: (0.17, 0.54, 0.62),  # the character's left: teal
    -1: (0.88, 0.40, 0.31),  # the character's right: coral
    "head": (0.93, 0.94, 0.95),
}
TRUNK = ("torso", "bridge", "neck")
MIN_BONE = 0.02  # bones shorter than this fraction of the shoulder width are not drawn

_LEG_WORDS = ("leg", "thigh", "knee", "shin", "calf", "femur")
_FOOT_WORDS = ("foot", "toe", "ankle")
_SIDES = {"left": 1, "right": -1, None: 0}


def side_of(name: str) -> int:
    """+1 for the character's left, -1 for its right, 0 for the centre line (from the name)."""
    return _SIDES[joint_side(name)]


def _has(name: str, words: tuple[str, ...]) -> bool:
    low = name.lower()
    return any(w in low for w in words)


@dataclass(frozen=True)
class BodyModel:
    """How to draw one skeleton.

    Keypoints are the J joints, then (if the skeleton has a head or two arms) the head centre
    (index J) and the face marker (J + 1). capsules (C, 2) index keypoint pairs (equal indices:
    a sphere); radii (C,) in BVH units; colours (C, 3); outlined and shadowed (C,) bool;
    groups (C,) int: capsules of one group (the trunk: spine, neck, shoulder and hip bridges)
    are depth-sorted together and share one outline; depth_bias (C,) BVH units by which a
    capsule sorts nearer than it is (the face marker, a decal on the head, shows exactly while
    it is on the head's near half).
    scale is the shoulder width in BVH units; forward (3,) the horizontal rest-pose facing;
    has_legs: False for an upper-body skeleton (drawn hovering, `moglow.render.scene`).
    """

    skeleton: Skeleton
    scale: float
    forward: np.ndarray
    capsules: np.ndarray
    radii: np.ndarray
    colours: np.ndarray
    outlined: np.ndarray
    shadowed: np.ndarray
    groups: np.ndarray
    depth_bias: np.ndarray
    head: HeadSpec | None
    has_legs: bool = True

    @property
    def num_keypoints(self) -> int:
        return self.skeleton.num_joints + (2 if self.head is not None else 0)


@dataclass(frozen=True)
class HeadSpec:
    """Head centre = anchor_weights @ joints + distance * (carrier's rotation applied to
    local_up); the face marker sits on the head's surface along the carrier's local_forward."""

    anchor_weights: np.ndarray  # (J,), sums to 1
    carrier: int
    local_up: np.ndarray  # (3,) unit, in the carrier's frame
    local_forward: np.ndarray  # (3,) unit, in the carrier's frame
    distance: float
    radius: float


def _first(skeleton: Skeleton, side: int, words: tuple[str, ...]) -> int | None:
    """The first joint (file order) on `side` whose name contains one of `words`."""
    for j, name in enumerate(skeleton.names):
        if side_of(name) == side and _has(name, words):
            return j
    return None


def _grandparent(skeleton: Skeleton, j: int | None) -> int | None:
    if j is None or skeleton.parents[j] < 0 or skeleton.parents[skeleton.parents[j]] < 0:
        return None
    return int(skeleton.parents[skeleton.parents[j]])


def _ancestors(skeleton: Skeleton, j: int) -> list[int]:
    """j and its ancestors, from j up to the root."""
    chain = [j]
    while skeleton.parents[chain[-1]] >= 0:
        chain.append(int(skeleton.parents[chain[-1]]))
    return chain


def _head_joint(skeleton: Skeleton) -> int | None:
    """A joint named '...head' (not 'HeadEnd', 'HeadTop', 'forehead')."""
    for j, name in enumerate(skeleton.names):
        low = name.lower().split(":")[-1]
        if low.endswith("head") and "fore" not in low and side_of(name) == 0:
            return j
    return None


def body_model(skeleton: Skeleton) -> BodyModel:
    """The drawing of `skeleton`: bones between each joint and its parent (zero-length helper
    bones skipped), a head (above the Head joint, or above the shoulders when the skeleton has
    none), shoulder and hip bridges, hand blobs when there are no fingers."""
    rest = Motion.rest(skeleton, 1, 1.0)
    rest_rot, rest_pos = (a[0] for a in forward_kinematics_arrays(skeleton, rest.rotations, rest.positions))
    J = skeleton.num_joints
    sides = np.array([side_of(n) for n in skeleton.names])
    try:
        right_hand, left_hand = hand_joints(skeleton)
        hands = {1: left_hand, -1: right_hand}
    except ConfigError:  # no arms: no shoulders, hands or head above the shoulders
        hands = {1: None, -1: None}
    upper_arms = {s: _grandparent(skeleton, hands[s]) for s in (1, -1)}
    thighs = {s: _grandparent(skeleton, _first(skeleton, s, _FOOT_WORDS)) for s in (1, -1)}
    has_arms = None not in upper_arms.values()
    scale = (
        float(np.linalg.norm(rest_pos[upper_arms[1]] - rest_pos[upper_arms[-1]]))
        if has_arms
        else 0.15 * float(np.ptp(rest_pos, axis=0).max())
    ) or 1.0
    forward = _rest_facing(rest_pos, sides)
    head_joint = _head_joint(skeleton)

    capsules = _bones(skeleton, sides, scale, head_joint, [*upper_arms.values(), *thighs.values()])
    for pair in (upper_arms, thighs):
        if None not in pair.values():
            capsules.append((pair[1], pair[-1], "bridge", 0))
    finger = np.array([is_finger(n) for n in skeleton.names])
    for s, h in hands.items():
        if h is not None and not finger[[j for j in range(J) if h in _ancestors(skeleton, j)]].any():
            capsules.append((h, h, "hand", s))
    head = _head_spec(skeleton, rest_rot, rest_pos, head_joint, upper_arms if has_arms else None, forward, scale)
    if head is not None:
        if head_joint is None:  # a neck from the top of the spine to the head
            capsules.append((_lowest_common_ancestor(skeleton, upper_arms[1], upper_arms[-1]), J, "neck", 0))
        capsules += [(J, J, "head", "head"), (J + 1, J + 1, "face", 0)]

    kinds = np.array([c[2] for c in capsules])
    has_legs = bool(np.isin(kinds, ("leg", "foot")).any())
    # A legless figure casts only its trunk's shadow: a soft spot under the hips, where the
    # arms' shadows on the floor would read as legs.
    shadowed = np.isin(kinds, TRUNK) if not has_legs else ~np.isin(kinds, ("finger", "palm", "face"))
    return BodyModel(
        skeleton=skeleton,
        scale=scale,
        forward=forward,
        capsules=np.array([c[:2] for c in capsules], dtype=np.int64).reshape(-1, 2),
        radii=np.array([RADIUS[k] for k in kinds]) * scale,
        colours=np.array([COLOURS[c[3]] for c in capsules], dtype=np.float64).reshape(-1, 3),
        outlined=~np.isin(kinds, ("finger", "palm", "face")),
        shadowed=shadowed,
        groups=np.where(np.isin(kinds, TRUNK), 0, np.arange(1, len(kinds) + 1)),
        depth_bias=np.where(kinds == "face", (RADIUS["head"] - RADIUS["face"]) * scale, 0.0),
        head=head,
        has_legs=has_legs,
    )


def _rest_facing(rest_pos: np.ndarray, sides: np.ndarray) -> np.ndarray:
    """(3,) horizontal unit vector the rest pose faces: left-side joints on its left, Y up;
    +Z (the BVH convention) when the names give no sides."""
    if not ((sides == 1).any() and (sides == -1).any()):
        return np.array([0.0, 0.0, 1.0])
    forward = np.cross(rest_pos[sides == 1].mean(0) - rest_pos[sides == -1].mean(0), UP)
    norm = np.linalg.norm(forward)
    return forward / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])


def _bones(
    skeleton: Skeleton, sides: np.ndarray, scale: float, head_joint: int | None, limb_roots: list[int | None]
) -> list[tuple[int, int, str, int]]:
    """(parent, child, kind, colour key) of each drawn bone. Shoulders and hips (the joints
    from a limb's root up to the centre line) belong to the trunk."""
    girdle = set()
    for j in limb_roots:
        while j is not None and j >= 0 and sides[j] != 0:
            girdle.add(j)
            j = int(skeleton.parents[j])
    finger = [is_finger(n) for n in skeleton.names]
    bones = []
    for c in range(skeleton.num_joints):
        p = int(skeleton.parents[c])
        if p < 0 or (head_joint is not None and head_joint in _ancestors(skeleton, p)):
            continue  # the root, or inside the head
        if np.linalg.norm(skeleton.offsets[c]) < MIN_BONE * scale and not skeleton.has_positions(c):
            continue  # a zero-length helper bone
        name, colour = skeleton.names[c], int(sides[c])
        if finger[c]:
            kind = "finger" if finger[p] else "palm"
        elif c in girdle:
            kind, colour = "bridge", 0
        elif sides[c] == 0:
            kind = "neck" if _has(name, ("neck", "head")) else "torso"
        elif _has(name, _FOOT_WORDS):
            kind = "foot"
        elif _has(name, _LEG_WORDS):
            kind = "leg"
        else:
            kind = "arm"
        bones.append((p, c, kind, colour))
    return bones


def _lowest_common_ancestor(skeleton: Skeleton, a: int, b: int) -> int:
    chain_b = set(_ancestors(skeleton, b))
    return next(j for j in _ancestors(skeleton, a) if j in chain_b)


def _head_spec(skeleton, rest_rot, rest_pos, head_joint, upper_arms, forward, scale) -> HeadSpec | None:
    """Where the head goes: just above the Head joint along its bone to the first child (or
    its End Site, or its parent's bone); without a Head joint, above the middle of the
    shoulders along the upper spine."""
    J = skeleton.num_joints
    weights = np.zeros(J)
    radius = RADIUS["head"] * scale
    if head_joint is not None:
        carrier = head_joint
        weights[head_joint] = 1.0
        children = [c for c in skeleton.children(head_joint) if np.linalg.norm(skeleton.offsets[c]) > 0]
        if children:
            up = rest_pos[children[0]] - rest_pos[head_joint]
        elif head_joint in skeleton.end_sites and np.linalg.norm(skeleton.end_sites[head_joint]) > 0:
            up = quat_rotate(rest_rot[head_joint], skeleton.end_sites[head_joint])
        else:
            up = rest_pos[head_joint] - rest_pos[skeleton.parents[head_joint]]
        distance = 0.55 * radius
    elif upper_arms is not None:
        carrier = _lowest_common_ancestor(skeleton, upper_arms[1], upper_arms[-1])
        weights[[upper_arms[1], upper_arms[-1]]] = 0.5
        up = weights @ rest_pos - rest_pos[carrier]
        distance = 0.85 * scale
    else:
        return None
    norm = np.linalg.norm(up)
    up = up / norm if norm > 1e-9 else UP
    inverse = quat_conjugate(rest_rot[carrier])
    return HeadSpec(
        anchor_weights=weights,
        carrier=int(carrier),
        local_up=quat_rotate(inverse, up),
        local_forward=quat_rotate(inverse, forward),
        distance=distance,
        radius=radius,
    )


def body_keypoints(model: BodyModel, motion: Motion) -> np.ndarray:
    """(T, K, 3) keypoints in world coordinates (BVH units): joints, head centre, face marker."""
    world_rot, world_pos = forward_kinematics_arrays(motion.skeleton, motion.rotations, motion.positions)
    if model.head is None:
        return world_pos
    h = model.head
    carrier_rot = world_rot[:, h.carrier]
    centre = np.einsum("j,tjk->tk", h.anchor_weights, world_pos) + h.distance * quat_rotate(carrier_rot, h.local_up)
    face = centre + 0.9 * h.radius * quat_rotate(carrier_rot, h.local_forward)
    return np.concatenate([world_pos, centre[:, None], face[:, None]], axis=1)


def facing(model: BodyModel, motion: Motion) -> np.ndarray:
    """(3,) horizontal unit vector: the rest-pose facing turned by the root's mean rotation."""
    turned = quat_rotate(motion.rotations[:, 0], model.forward).mean(0)
    turned[1] = 0.0
    norm = np.linalg.norm(turned)
    return turned / norm if norm > 1e-9 else model.forward
