"""A figure of capsules, one per bone, for viewers that show only meshes (`--mesh capsules`).

Every bone (a joint to each of its children and its End Site) becomes a capsule around the
segment, rigidly skinned to the joint it starts at; built vectorised from one template.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from moglow.motion.rotations import quat_rotate

SEGMENTS = 12  # vertices around each ring
RINGS = 4  # rings per hemisphere, the equator included


@dataclass
class CapsuleMesh:
    """positions, normals (V, 3) float32 in the skeleton's rest frame (its units); joints (V,)
    the joint index each vertex follows; triangles (F, 3) uint32 vertex indices,
    counter-clockwise seen from outside."""

    positions: np.ndarray
    normals: np.ndarray
    joints: np.ndarray
    triangles: np.ndarray


def _template() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit capsule along +Y: directions (V, 3) from its centres, top (V,) bool (the vertex
    belongs to the hemisphere at the bone's end), triangles (F, 3)."""
    bottom = np.linspace(-np.pi / 2, 0.0, RINGS + 1)[1:]
    top = np.linspace(0.0, np.pi / 2, RINGS + 1)[:-1]
    latitude = np.concatenate([bottom, top])  # (2 RINGS,)
    longitude = np.linspace(0.0, 2 * np.pi, SEGMENTS, endpoint=False)
    lat, lon = np.meshgrid(latitude, longitude, indexing="ij")
    ring = np.stack([np.cos(lat) * np.cos(lon), np.sin(lat), np.cos(lat) * np.sin(lon)], axis=-1).reshape(-1, 3)
    directions = np.concatenate([[[0.0, -1.0, 0.0]], ring, [[0.0, 1.0, 0.0]]])
    is_top = np.concatenate([[False], np.repeat(np.arange(2 * RINGS) >= RINGS, SEGMENTS), [True]])
    n_rings, last = 2 * RINGS, 1 + 2 * RINGS * SEGMENTS
    k = np.arange(SEGMENTS)
    k1 = (k + 1) % SEGMENTS
    at = lambda r, s: 1 + r * SEGMENTS + s  # noqa: E731
    tris = [np.stack([np.zeros_like(k), at(0, k), at(0, k1)], axis=1)]
    for r in range(n_rings - 1):
        tris += [
            np.stack([at(r, k), at(r + 1, k), at(r + 1, k1)], 1),
            np.stack([at(r, k), at(r + 1, k1), at(r, k1)], 1),
        ]
    tris.append(np.stack([np.full_like(k, last), at(n_rings - 1, k1), at(n_rings - 1, k)], axis=1))
    triangles = np.concatenate(tris)
    # orient every triangle outwards: its face normal along the mean of its vertex directions
    corners = directions[triangles] + np.where(is_top[triangles], 1.0, 0.0)[..., None] * [0.0, 1.0, 0.0]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    inward = np.einsum("fi,fi->f", face, directions[triangles].mean(axis=1)) < 0
    triangles[inward] = triangles[inward][:, ::-1]
    return directions, is_top, triangles


def _turn_y_to(u: np.ndarray) -> np.ndarray:
    """(B, 4) quaternions turning +Y onto the unit vectors u (B, 3) by the shortest arc."""
    y = np.array([0.0, 1.0, 0.0])
    q = np.concatenate([np.cross(y, u), 1.0 + u[:, 1:2]], axis=1)
    opposite = q[:, 3] < 1e-9
    q[opposite] = [1.0, 0.0, 0.0, 0.0]  # -Y: half a turn about X
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def capsule_mesh(starts: np.ndarray, ends: np.ndarray, joints: np.ndarray, height: float) -> CapsuleMesh | None:
    """Capsules around the bones starts[b] -> ends[b] ((B, 3) rest positions), vertices of
    bone b following joint joints[b]. Radius: a quarter of the bone's length, at most
    2.5 % of the figure's `height` (same units). None when every bone has zero length."""
    starts, ends = np.asarray(starts, np.float64), np.asarray(ends, np.float64)
    length = np.linalg.norm(ends - starts, axis=1)
    keep = length > 1e-6 * max(height, 1e-12)
    if not keep.any():
        return None
    starts, ends, joints, length = starts[keep], ends[keep], np.asarray(joints)[keep], length[keep]
    radius = np.minimum(0.25 * length, 0.025 * height)
    directions, is_top, triangles = _template()
    turn = _turn_y_to((ends - starts) / length[:, None])  # (B, 4)
    normals = quat_rotate(turn[:, None], directions[None])  # (B, V, 3)
    centre = starts[:, None] + np.where(is_top[None, :, None], ends[:, None] - starts[:, None], 0.0)
    positions = centre + radius[:, None, None] * normals
    V = len(directions)
    faces = triangles[None] + V * np.arange(len(starts))[:, None, None]
    return CapsuleMesh(
        positions=positions.reshape(-1, 3).astype(np.float32),
        normals=normals.reshape(-1, 3).astype(np.float32),
        joints=np.repeat(joints, V),
        triangles=faces.reshape(-1, 3).astype(np.uint32),
    )
