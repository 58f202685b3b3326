"""Rotation conversions, vectorised over any leading shape.

Quaternions are unit, scalar last (x, y, z, w). Euler angles are in degrees unless
`degrees=False`, with BVH semantics: order 'ZYX' means R = Rz * Ry * Rx (intrinsic, the order
the channels are listed). Exponential maps are axis * angle (radians), shape (..., 3).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ")
TAIT_BRYAN_ORDERS = EULER_ORDERS[:6]  # three distinct axes: gimbal lock at a middle angle of +-90


def _flat(a: np.ndarray, width: int) -> tuple[np.ndarray, tuple[int, ...]]:
    a = np.asarray(a, dtype=np.float64)
    return a.reshape(-1, width), a.shape[:-1]


_AXES = {"X": 0, "Y": 1, "Z": 2}


def _check_order(order: str) -> tuple[int, int, int]:
    """Axis indices of a BVH Euler order such as 'ZYX' (any case); ValueError if not one of
    EULER_ORDERS."""
    if order.upper() not in EULER_ORDERS:
        raise ValueError(f"Euler order {order!r} is not one of {', '.join(EULER_ORDERS)}")
    return tuple(_AXES[a] for a in order.upper())


def euler_to_quat(angles: np.ndarray, order: str, degrees: bool = True) -> np.ndarray:
    """(..., 3) Euler angles in `order` (BVH/intrinsic) -> (..., 4) quaternions.

    Order 'ABC' is q = qA(angles[..., 0]) * qB(angles[..., 1]) * qC(angles[..., 2]), built
    one axis at a time on separate component arrays (fast for millions of angles).
    """
    axes = _check_order(order)
    half = 0.5 * np.moveaxis(np.asarray(angles, dtype=np.float64), -1, 0)
    if degrees:
        half = np.radians(half)
    sin, cos = np.sin(half), np.cos(half)
    v = [np.zeros_like(cos[0]) for _ in range(3)]  # vector part x, y, z
    v[axes[0]], w = sin[0], cos[0]
    for m, s, c in zip(axes[1:], sin[1:], cos[1:], strict=True):
        # (v, w) * (s e_m, c) = (c v + s w e_m + s v x e_m, c w - s v_m)
        m1, m2 = (m + 1) % 3, (m + 2) % 3
        rotated = [None, None, None]
        rotated[m] = c * v[m] + s * w
        rotated[m1] = c * v[m1] + s * v[m2]
        rotated[m2] = c * v[m2] - s * v[m1]
        v, w = rotated, c * w - s * v[m]
    return np.stack(v + [w], axis=-1)


def quat_to_euler(quat: np.ndarray, order: str, degrees: bool = True) -> np.ndarray:
    """(..., 4) quaternions -> (..., 3) Euler angles in `order` (BVH/intrinsic), each
    rotation on its own (`euler_continuous` makes a time series continuous).

    Direct quaternion method of Bernardes and Viollet (PLoS ONE 2022) for any axis sequence.
    The middle angle is in [-90, 90] degrees (Tait-Bryan orders such as 'ZYX') or [0, 180]
    (proper orders such as 'ZXZ'), the others in [-180, 180]; in gimbal lock the last angle
    is 0.
    """
    # Intrinsic A, B, C is extrinsic C, B, A with the angles reversed.
    k, j, i = _check_order(order)
    q = np.moveaxis(np.asarray(quat, dtype=np.float64), -1, 0).copy()  # contiguous components
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) / 2  # +1 for a cyclic axis sequence, -1 otherwise
    w, qi, qj, qk = q[3], q[i], q[j], sign * q[k]
    if proper:
        a, b, c, d = w, qi, qj, qk
    else:
        a, b, c, d = w - qj, qi + qk, qj + w, qk - qi
    middle = 2.0 * np.arctan2(np.hypot(c, d), np.hypot(a, b))
    half_sum, half_diff = np.arctan2(b, a), np.arctan2(d, c)
    first, last = half_sum - half_diff, half_sum + half_diff
    at_zero, at_pi = np.abs(middle) < 1e-9, np.abs(middle - np.pi) < 1e-9
    # Gimbal lock: only the sum (middle 0) or difference (middle pi) is defined; put it all
    # in the extrinsic last angle so that the intrinsic last angle is 0.
    last = np.where(at_zero, 2.0 * half_sum, np.where(at_pi, 2.0 * half_diff, last))
    first = np.where(at_zero | at_pi, 0.0, first)
    if not proper:
        last = sign * last
        middle = middle - np.pi / 2
    first, last = (np.remainder(x + np.pi, 2 * np.pi) - np.pi for x in (first, last))
    angles = np.stack([last, middle, first], axis=-1)  # back to the intrinsic order
    return np.degrees(angles) if degrees else angles


def middle_angle_extent(quat: np.ndarray, orders: tuple[str, ...] = TAIT_BRYAN_ORDERS) -> np.ndarray:
    """Largest |middle angle| (degrees, 0..90) over axis 0 (time) of (T, ..., 4) quaternions
    written in each Tait-Bryan order: (len(orders), ...). 90 is that order's gimbal lock.

    For order 'ABC' (R = RA RB RC) |sin(middle)| = |R[A, C]|, one matrix element, so no
    Euler angles are computed. T = 0 gives 0.
    """
    q = np.moveaxis(np.asarray(quat, dtype=np.float64), -1, 0)
    if q.ndim < 2 or q.shape[1] == 0:
        return np.zeros((len(orders),) + q.shape[2:])
    x, y, z, w = q / np.linalg.norm(q, axis=0)
    # Off-diagonal elements of the rotation matrix of a unit quaternion.
    element = {
        (0, 1): 2 * (x * y - z * w), (1, 0): 2 * (x * y + z * w),
        (0, 2): 2 * (x * z + y * w), (2, 0): 2 * (x * z - y * w),
        (1, 2): 2 * (y * z - x * w), (2, 1): 2 * (y * z + x * w),
    }  # fmt: skip
    extents = []
    for order in orders:
        a, _, c = _check_order(order)
        if a == c:
            raise ValueError(f"Euler order {order!r} is a proper order; middle_angle_extent takes Tait-Bryan orders")
        extents.append(np.abs(element[a, c]).max(axis=0))
    return np.degrees(np.arcsin(np.clip(np.stack(extents), 0.0, 1.0)))


def euler_continuous(angles: np.ndarray, order: str, degrees: bool = True, flip=True) -> np.ndarray:
    """(T, ..., 3) Euler angles in `order` -> the same rotations as angles continuous along
    axis 0 (time), as Blender's compatible Euler: frame 0 is kept; every later frame takes,
    of the rotation's two triples (a, b, c) and (a + 180, 180 - b, c + 180) (Tait-Bryan
    orders; proper orders: (a + 180, -b, c + 180)), each angle moved by whole turns, the one
    nearest the previous frame's (least sum of absolute differences). So a middle angle that
    crosses 90 degrees makes no 180-degree jump in the other two.

    `flip`: bool, broadcastable to the (...) shape: where False only the first triple is used
    (a joint missing a rotation channel must keep that angle at 0). Vectorised: the triple
    kind of frame t follows from frame t - 1's through one of four maps of {0, 1}, composed by
    cumulative sums instead of a loop over frames.
    """
    _check_order(order)
    first = np.array(angles, dtype=np.float64)
    if first.ndim < 2 or len(first) < 2:
        return first
    half = 180.0 if degrees else np.pi
    second = first + half
    second[..., 1] = (-first[..., 1]) if order[0] == order[2] else (half - first[..., 1])
    triples = np.stack([first, second])  # (kind, T, ..., 3)
    wrapped = np.remainder(triples[None, :, 1:] - triples[:, None, :-1] + half, 2 * half) - half
    distance = np.abs(wrapped).sum(axis=-1)  # (previous kind, kind, T - 1, ...)
    to_second = (distance[:, 1] < distance[:, 0]) & np.asarray(flip, dtype=bool)  # (previous kind, T - 1, ...)
    kinds = _compose_choices(to_second[0], to_second[1])
    chosen = np.concatenate([first[:1], np.where(kinds[..., None], second[1:], first[1:])])
    turns = np.rint(np.diff(chosen, axis=0) / (2 * half))  # whole turns between frames
    chosen[1:] -= 2 * half * np.cumsum(turns, axis=0)
    return chosen


def _compose_choices(after_first: np.ndarray, after_second: np.ndarray) -> np.ndarray:
    """Kinds (N, ...) bool of frames 1..N, given per frame the kind chosen after a frame of
    the first kind and after one of the second (frame 0 is of the first kind). A frame
    where both agree sets the kind; one where they differ keeps it or swaps it."""
    steps = np.arange(len(after_first)).reshape((-1,) + (1,) * (after_first.ndim - 1))
    fixed = after_first == after_second
    swaps = np.cumsum(after_first & ~after_second, axis=0)  # swaps up to and including each frame
    last_fixed = np.maximum.accumulate(np.where(fixed, steps, -1), axis=0)
    at = np.maximum(last_fixed, 0)
    known = last_fixed >= 0
    value = np.take_along_axis(after_first, at, axis=0) & known
    swaps_since = swaps - np.where(known, np.take_along_axis(swaps, at, axis=0), 0)
    return value ^ (swaps_since % 2 == 1)


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(..., 4) -> (..., 3, 3)."""
    flat, lead = _flat(quat, 4)
    return Rotation.from_quat(flat).as_matrix().reshape(lead + (3, 3))


def matrix_to_quat(mat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4)."""
    mat = np.asarray(mat, dtype=np.float64)
    lead = mat.shape[:-2]
    return Rotation.from_matrix(mat.reshape(-1, 3, 3)).as_quat().reshape(lead + (4,))


def quat_to_expmap(quat: np.ndarray) -> np.ndarray:
    """(..., 4) -> (..., 3) axis-angle (radians), angle in [0, pi]."""
    flat, lead = _flat(quat, 4)
    return Rotation.from_quat(flat).as_rotvec().reshape(lead + (3,))


def expmap_to_quat(expmap: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle (radians, any angle) -> (..., 4)."""
    flat, lead = _flat(expmap, 3)
    return Rotation.from_rotvec(flat).as_quat().reshape(lead + (4,))


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (rotation b first, then a), broadcasting, (..., 4)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion, (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4), broadcasting."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_continuous(quat: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 (time) so consecutive quaternions have a positive dot product."""
    q = np.array(quat, dtype=np.float64)
    if q.shape[0] < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    q[1:] *= flips[..., None]
    return q


def quat_to_expmap_continuous(quat: np.ndarray) -> np.ndarray:
    """(T, ..., 4) quaternions -> (T, ..., 3) exponential maps continuous in time.

    Signs are made continuous first (`quat_continuous`); the map is then the quaternion's log
    with angle 2 * atan2(|v|, w) in [0, 2 pi), so it never jumps where the angle passes pi.
    """
    q = quat_continuous(quat)
    v, w = q[..., :3], q[..., 3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-12), 2.0)  # small angles: ~2 v
    return v * scale[..., None]


def expmap_continuous(expmap: np.ndarray) -> np.ndarray:
    """Make a (T, ..., 3) exponential-map sequence continuous in time (no 2 pi jumps)."""
    return quat_to_expmap_continuous(expmap_to_quat(expmap))
