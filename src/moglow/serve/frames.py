"""Pose frames as the live protocol sends them (docs/serve.md), and back.

A frame is the pose of one model frame on the checkpoint's full skeleton: the root joint's
position (3,) in BVH units (Y up) and every joint's local rotation (J, 4) as a unit quaternion
(x, y, z, w), in the skeleton's joint order, relative to its parent (world = parent * local).
Binary layout, little-endian: uint32 frame index, float32 root position (3), float32
quaternions (J * 4); 16 + 16 J bytes.
"""

from __future__ import annotations

import struct

import numpy as np

from moglow.motion.root import integrate_root
from moglow.serve.protocol import ProtocolError

HEADER = struct.Struct("<I")


def skeleton_message(synthesizer, latency_seconds: float, frames: str) -> dict:
    """The first message of a stream: the skeleton (names, parents, offsets in BVH units, rest
    rotations: identity, the BVH zero pose), the frame rate and layout, and the latency."""
    skeleton = synthesizer.pipeline.skeleton
    joints = skeleton.num_joints
    return {
        "type": "skeleton",
        "fps": synthesizer.fps,
        "joints": list(skeleton.names),
        "parents": [int(p) for p in skeleton.parents],
        "offsets": skeleton.offsets.tolist(),
        "rest_rotations": [[0.0, 0.0, 0.0, 1.0]] * joints,
        "rotation_orders": [skeleton.rotation_order(j) for j in range(joints)],
        "frames": frames,
        "frame_bytes": HEADER.size + 4 * (3 + 4 * joints),
        "style": list(synthesizer.style_names),
        "latency_seconds": latency_seconds,
        "up": "+Y",
        "units": "BVH units of the training takes (cm for ZEGGS)",
    }


class PoseDecoder:
    """Standardised feature frames (k, Dm), in order, -> root positions (k, 3) and joint
    rotations (k, J, 4) on the full skeleton, as `Synthesizer.motions` makes them for the whole
    take: a full-body root integrates from the origin across calls (FB-U) or follows `root`
    (FB-C, a RootPath)."""

    def __init__(self, synthesizer, root=None):
        self.pipeline = synthesizer.pipeline
        self.full_body = synthesizer.full_body
        self.root = root
        self.frames_done = 0
        self._xz, self._heading = np.zeros(2), 0.0
        self._mean = self.pipeline.feature_mean[:3].astype(np.float64)
        self._std = self.pipeline.feature_std[:3].astype(np.float64)

    def decode(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        start, stop = self.frames_done, self.frames_done + len(features)
        trajectory = None
        if self.full_body and self.root is not None:
            xz, heading = self.root.trajectory(stop)
            trajectory = xz[start:stop], heading[start:stop]
        elif self.full_body and len(features):
            deltas = features[:, :3].astype(np.float64) * self._std + self._mean
            trajectory = integrate_root(deltas, self._xz, self._heading)
            self._xz, self._heading = trajectory[0][-1], float(trajectory[1][-1])
        self.frames_done = stop
        if not len(features):
            joints = self.pipeline.skeleton.num_joints
            return np.zeros((0, 3)), np.zeros((0, joints, 4))
        motion = self.pipeline.inverse(features, root_trajectory=trajectory)
        return motion.positions[:, 0], motion.rotations


def encode_binary(index: int, root: np.ndarray, rotations: np.ndarray) -> bytes:
    """One frame's binary message (see the module doc)."""
    values = np.concatenate([np.asarray(root).reshape(3), np.asarray(rotations).reshape(-1)])
    return HEADER.pack(index) + values.astype("<f4").tobytes()


def encode_json(index: int, fps: float, root: np.ndarray, rotations: np.ndarray) -> dict:
    """One frame's JSON message: frame index, time (seconds), root (3,), rotations (J, 4)."""
    return {
        "type": "frame",
        "frame": index,
        "time": index / fps,
        "root": [float(v) for v in root],
        "rotations": np.asarray(rotations, dtype=np.float32).tolist(),
    }


def decode_binary(data: bytes, num_joints: int) -> tuple[int, np.ndarray, np.ndarray]:
    """(frame index, root position (3,), rotations (J, 4)) float32 of a binary frame message."""
    size = HEADER.size + 4 * (3 + 4 * num_joints)
    if len(data) != size:
        raise ProtocolError(f"a frame message of {len(data)} bytes; {num_joints} joints make {size}")
    (index,) = HEADER.unpack_from(data)
    values = np.frombuffer(data, dtype="<f4", offset=HEADER.size)
    return index, values[:3].copy(), values[3:].reshape(num_joints, 4).copy()
