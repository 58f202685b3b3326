"""Motion carried onto another skeleton (`retarget`), vectorised over frames.

For a target joint t mapped to source joint s, its *bones* are the segments from t to its
nearest mapped descendants c (through unmapped joints) whose source joints lie below s. Each
mapped joint's world rotation is the source's, corrected for the two rest poses in world space:
- one bone: the source's world rotation times the rest alignment (the shortest turn taking the
  target's rest bone onto the source's), then the shortest turn taking that bone onto the
  source's bone as it is posed (zero where the source has no joints between);
- several bones: the rotation that best turns the target's rest bones onto the source's posed
  ones (Kabsch); where a bone passes an unmapped joint (a shoulder between chest and arm), that
  joint turns so that the bone points exactly as the source's;
- none (a hand without mapped fingers): the source's rotation times its mapped parent's rest
  alignment.
Unmapped joints keep their rest pose relative to their parent; every joint keeps the target's
bone lengths. The top mapped joint's position is the source's, its height above the floor and
its floor position scaled by the ratio of hip heights (`hip_height`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from moglow.motion.kinematics import forward_kinematics_arrays
from moglow.motion.rotations import matrix_to_quat, quat_conjugate, quat_multiply, quat_rotate
from moglow.motion.skeleton import POSITION_CHANNELS, Motion, Skeleton


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """(J, 3) world joint positions of the rest pose (identity rotations, OFFSETs)."""
    rest = Motion.rest(skeleton, 1, 1.0)
    return forward_kinematics_arrays(skeleton, rest.rotations, rest.positions)[1][0]


def hip_height(motion: Motion) -> tuple[float, float]:
    """(hip height, floor height) along +Y in the take's units. With legs (rest joints below the
    root by over a quarter of the rest figure's height): the root's rest height above the
    lowest joint, and the floor that far below the root's median height over the frames.
    Without (an upper body): the root's median height, over a floor at 0. End Sites are left
    out, so that a glTF of the skeleton (which has none) measures the same."""
    heights = rest_positions(motion.skeleton)[:, 1]
    low, top, root = heights.min(), heights.max(), heights[0]
    median = float(np.median(motion.positions[:, 0, 1]))  # joint 0 is a root: local is world
    if root - low > 0.25 * (top - low):
        return float(root - low), median - float(root - low)
    return median, 0.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def shortest_turn(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions turning the directions u onto v (..., 3) by the shortest arc (half a
    turn about an axis perpendicular to u where they are opposite)."""
    u, v = np.broadcast_arrays(_unit(np.asarray(u, np.float64)), _unit(np.asarray(v, np.float64)))
    q = np.concatenate([np.cross(u, v), 1.0 + np.sum(u * v, axis=-1, keepdims=True)], axis=-1)
    opposite = q[..., 3] < 1e-9
    if opposite.any():
        w = u[opposite]
        side = np.where(np.abs(w[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        q[opposite] = np.concatenate([_unit(np.cross(w, side)), np.zeros((len(w), 1))], axis=1)
    return _unit(q)


def best_turn(rest: np.ndarray, posed: np.ndarray) -> np.ndarray:
    """(T, 4) rotations R minimising sum_k |R rest_k - posed_k|^2 over unit directions rest
    (K, 3) and posed (T, K, 3) (Kabsch, through a batched SVD)."""
    h = np.einsum("ki,tkj->tij", _unit(rest), _unit(posed))
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    vt[:, 2] *= d[:, None]
    return matrix_to_quat(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2))


def bones(source: Skeleton, target: Skeleton, mapping: dict[int, int]) -> dict[int, list[tuple[int, list[int]]]]:
    """Target joint t -> [(c, path)]: its nearest mapped descendants c whose source joints are
    below t's, with the unmapped target joints strictly between (path, top first)."""

    def below(a: int, b: int) -> bool:
        b = int(source.parents[b])
        while b >= 0 and b != a:
            b = int(source.parents[b])
        return b == a

    out = {}
    for t in mapping:
        found, stack = [], [(c, []) for c in reversed(target.children(t))]
        while stack:
            c, path = stack.pop()
            if c in mapping:
                if below(mapping[t], mapping[c]):
                    found.append((c, path))
            else:
                stack += [(g, path + [c]) for g in reversed(target.children(c))]
        out[t] = found
    return out


def retarget(source: Motion, target: Motion, mapping: dict[int, int]) -> Motion:
    """`source`'s motion on `target`'s skeleton (its rest pose, proportions and units), at the
    source's frame rate; `mapping`: target joint -> source joint (`joint_maps.joint_map`).
    `target`'s frames serve only to place its floor (`hip_height`)."""
    S, G = source.skeleton, target.skeleton
    T, J = source.num_frames, G.num_joints
    world_s, pos_s = forward_kinematics_arrays(S, source.rotations, source.positions)
    rest_s, rest_t = rest_positions(S), rest_positions(G)
    segments = bones(S, G, mapping)
    world = np.zeros((T, J, 4))
    world[..., 3] = 1.0
    aligned = np.zeros((J, 4))  # rest alignment of each mapped joint (target rest -> source rest)
    aligned[:, 3] = 1.0
    done = np.zeros(J, dtype=bool)
    for t in range(J):
        p = int(G.parents[t])
        if t not in mapping:
            if not done[t]:  # at rest under its parent (a joint turned for a bone is done already)
                world[:, t] = world[:, p] if p >= 0 else world[:, t]
                aligned[t] = aligned[p] if p >= 0 else aligned[t]
            done[t] = True
            continue
        s = mapping[t]
        ends = segments[t]
        rest_t_dirs = np.array([rest_t[c] - rest_t[t] for c, _ in ends]).reshape(-1, 3)
        rest_s_dirs = np.array([rest_s[mapping[c]] - rest_s[s] for c, _ in ends]).reshape(-1, 3)
        posed = np.stack([pos_s[:, mapping[c]] - pos_s[:, s] for c, _ in ends], axis=1) if ends else None
        spread = (
            len(ends) > 1
            and np.linalg.norm(np.cross(_unit(rest_t_dirs[0]), _unit(rest_t_dirs[1:])), axis=-1).max() > 1e-3
        )
        if not ends:
            aligned[t] = aligned[p] if p >= 0 else aligned[t]
            world[:, t] = quat_multiply(world_s[:, s], aligned[t])
        elif not spread:
            aligned[t] = shortest_turn(rest_t_dirs[0], rest_s_dirs[0])
            carried = quat_multiply(world_s[:, s], aligned[t])
            predicted = quat_rotate(world_s[:, s], rest_s_dirs[0])
            world[:, t] = quat_multiply(shortest_turn(predicted, posed[:, 0]), carried)
        else:
            aligned[t] = best_turn(rest_t_dirs, rest_s_dirs[None])[0]
            world[:, t] = best_turn(rest_t_dirs, posed)
            for k, (c, path) in enumerate(ends):
                if path:
                    _aim_through(world, G, rest_t, t, path[0], c, posed[:, k])
                    done[path[0]] = True
                    aligned[path[0]] = aligned[t]
        done[t] = True
    local = world.copy()
    moved = G.parents >= 0
    local[:, moved] = quat_multiply(quat_conjugate(world[:, G.parents[moved]]), world[:, moved])
    return _place_root(source, target, mapping, local, pos_s, world)


def _aim_through(world: np.ndarray, G: Skeleton, rest: np.ndarray, t: int, i: int, c: int, direction: np.ndarray):
    """Turn the unmapped joint i (a child of t) so that t -> c points along `direction` (T, 3),
    the joints from i to c at rest; sets world[:, i] from world[:, t] in place."""
    d = _unit(direction)
    a = quat_rotate(world[:, t], rest[i] - rest[t])  # t -> i, posed
    reach = np.linalg.norm(rest[c] - rest[i])
    along = np.sum(d * a, axis=-1)
    lam = along + np.sqrt(np.maximum(along**2 - np.sum(a * a, axis=-1) + reach**2, 0.0))
    carried = quat_rotate(world[:, t], rest[c] - rest[i])  # i -> c with i at rest
    world[:, i] = quat_multiply(shortest_turn(carried, lam[:, None] * d - a), world[:, t])


def _place_root(
    source: Motion, target: Motion, mapping: dict[int, int], local: np.ndarray, pos_s: np.ndarray, world: np.ndarray
) -> Motion:
    """The retargeted Motion: target rest translations, and the root's placing its top mapped
    joint where the source's is, scaled by the hip height ratio above the floor."""
    G = target.skeleton
    T = source.num_frames
    h_s, floor_s = hip_height(source)
    h_t, floor_t = hip_height(target)
    ratio = h_t / h_s if h_s > 0 else 1.0
    top = min(mapping)  # the first mapped joint in file order: no mapped joint is above it
    root = top
    while G.parents[root] >= 0:
        root = int(G.parents[root])
    up = np.array([0.0, 1.0, 0.0])
    wanted = floor_t * up + ratio * (pos_s[:, mapping[top]] - floor_s * up)  # (T, 3)
    positions = np.repeat(G.offsets[None], T, axis=0)
    if top == root:
        positions[:, root] = wanted
    else:  # the joints from the root to top are unmapped: they keep their rest pose, at the root's turn
        rest = rest_positions(G)
        positions[:, root] = wanted - quat_rotate(world[:, root], rest[top] - rest[root])
    skeleton = G
    if not G.has_positions(root):  # the root must carry the translation
        channels = list(G.channels)
        channels[root] = POSITION_CHANNELS + tuple(channels[root])
        skeleton = replace(G, channels=channels, names=list(G.names), end_sites=dict(G.end_sites))
    return Motion(skeleton, source.fps, local, positions)
