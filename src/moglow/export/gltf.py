"""glTF 2.0 out (and a skeleton back in) through pygltflib.

`write_gltf(motion, "take.glb")` writes the skeleton as a node hierarchy (each joint's rest
translation; BVH rests have no rotation), one animation clip with a rotation channel
(quaternion, LINEAR, signs continuous) for every joint and a translation channel for every
joint with BVH position channels (the root), keyed at the take's frame times, and with
`mesh="capsules"` a capsule figure skinned to it. glTF's conventions: metres, +Y up,
right-handed; lengths are scaled from the units `moglow inspect` guesses and the body's
measured up axis is turned onto +Y. `.glb` is binary, `.gltf` JSON with the buffer embedded.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pygltflib

from moglow.errors import ExportError
from moglow.export.capsules import capsule_mesh
from moglow.formats.atomic import atomic_path, writing
from moglow.motion.describe import UNIT_METRES, guess_units, up_direction
from moglow.motion.kinematics import forward_kinematics_arrays
from moglow.motion.rotations import quat_continuous, quat_multiply, quat_rotate
from moglow.motion.skeleton import Motion, Skeleton

MESHES = ("capsules", "none")
_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")


@dataclass
class GltfFrame:
    """How a BVH take maps into glTF's frame: glTF = scale * turn(BVH). scale: metres per BVH
    unit; turn: (4,) quaternion taking the body's up axis `up` to +Y; units: the unit name."""

    scale: float
    turn: np.ndarray
    units: str
    up: str

    def point(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) BVH-frame points or vectors -> glTF frame (metres, +Y up)."""
        return self.scale * quat_rotate(self.turn, p)


_UP_TURNS = {  # quaternion (x, y, z, w) turning the axis onto +Y, shortest arc
    "+Y": (0.0, 0.0, 0.0, 1.0),
    "-Y": (1.0, 0.0, 0.0, 0.0),
    "+Z": (-np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)),
    "-Z": (np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)),
    "+X": (0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)),
    "-X": (0.0, 0.0, -np.sqrt(0.5), np.sqrt(0.5)),
}


def gltf_frame(motion: Motion, units: str | None = None, source: str = "the take") -> GltfFrame:
    """The frame conversion for `motion`: `units` (one of UNIT_METRES) or the guess of `moglow
    inspect`; the up axis measured from root to head (+Y when there is no head to measure)."""
    up = up_direction(motion) or "+Y"
    if units is None:
        frames = np.linspace(0, motion.num_frames - 1, min(motion.num_frames, 200)).astype(np.int64)
        world = forward_kinematics_arrays(motion.skeleton, motion.rotations[frames], motion.positions[frames])[1]
        guess = guess_units(motion.skeleton, world, up)
        units = guess.split()[0]
        if units not in UNIT_METRES:
            raise ExportError(
                f"{source}: cannot tell its length units ({guess}); give them with `units=cm` (or m, mm, inches)"
            )
    if units not in UNIT_METRES:
        raise ExportError(f"`units={units}`: not a length unit; use one of {', '.join(UNIT_METRES)}", field="units")
    return GltfFrame(UNIT_METRES[units], np.array(_UP_TURNS[up]), units, up)


def to_gltf_frame(motion: Motion, frame: GltfFrame) -> Motion:
    """`motion` with lengths in metres and +Y up (local rotations conjugated by the turn, so
    that forward kinematics of the result is `frame.point` of the original's)."""
    turn, back = frame.turn, frame.turn * [-1, -1, -1, 1]
    s = motion.skeleton
    skeleton = Skeleton(
        list(s.names),
        s.parents.copy(),
        frame.point(s.offsets),
        list(s.channels),
        {j: frame.point(v) for j, v in s.end_sites.items()},
    )
    rotations = quat_multiply(quat_multiply(turn, motion.rotations), back)
    return Motion(skeleton, motion.fps, rotations, frame.point(motion.positions))


class _Blob:
    """The binary buffer and its views and accessors, each array 4-byte aligned."""

    def __init__(self, gltf: pygltflib.GLTF2):
        self.gltf, self.parts, self.size = gltf, [], 0

    def add(self, array: np.ndarray, kind: str, component: int, target: int | None = None, bounds=False) -> int:
        data = np.ascontiguousarray(array).tobytes()
        self.gltf.bufferViews.append(
            pygltflib.BufferView(buffer=0, byteOffset=self.size, byteLength=len(data), target=target)
        )
        pad = -len(data) % 4
        self.parts += [data, b"\0" * pad]
        self.size += len(data) + pad
        flat = np.asarray(array).reshape(len(array), -1)
        accessor = pygltflib.Accessor(
            bufferView=len(self.gltf.bufferViews) - 1,
            componentType=component,
            count=len(array),
            type=kind,
            min=flat.min(axis=0).tolist() if bounds else None,
            max=flat.max(axis=0).tolist() if bounds else None,
        )
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def _bones(motion: Motion, world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest bones (starts, ends (B, 3), joints (B,)): every joint to each child and to its End Site."""
    s = motion.skeleton
    child = np.flatnonzero(s.parents >= 0)
    ends = list(s.end_sites)
    starts = np.concatenate([world[s.parents[child]], world[ends] if ends else np.zeros((0, 3))])
    stops = np.concatenate(
        [world[child], world[ends] + np.array([s.end_sites[j] for j in ends]) if ends else np.zeros((0, 3))]
    )
    return starts, stops, np.concatenate([s.parents[child], np.array(ends, dtype=np.int64)])


def motion_to_gltf(motion: Motion, mesh: str = "capsules", name: str = "take") -> pygltflib.GLTF2:
    """The glTF document of `motion`, already in glTF's frame (`to_gltf_frame`), its buffer
    set as the binary blob. Node j is joint j; with a mesh, node J holds it and skin 0."""
    if mesh not in MESHES:
        raise ExportError(f"`mesh={mesh}`: use one of {', '.join(MESHES)}", field="mesh")
    if motion.num_frames == 0:
        raise ExportError(f"{name}: holds no frames (Frames: 0); there is no animation to export")
    s = motion.skeleton
    J, T = s.num_joints, motion.num_frames
    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(generator="moglow", version="2.0"))
    gltf.buffers.append(pygltflib.Buffer())
    blob = _Blob(gltf)
    for j in range(J):
        gltf.nodes.append(
            pygltflib.Node(
                name=s.names[j], translation=[float(v) for v in s.offsets[j]], children=s.children(j) or None
            )
        )
    roots = [int(j) for j in np.flatnonzero(s.parents < 0)]
    scene_nodes = list(roots)

    rest = forward_kinematics_arrays(s, Motion.rest(s, 1, motion.fps).rotations, s.offsets[None])[1][0]
    height = float(np.ptp(rest[:, 1])) or float(np.ptp(rest)) or 1.0
    capsules = capsule_mesh(*_bones(motion, rest), height=height) if mesh == "capsules" else None
    if capsules is not None:
        weights = np.zeros((len(capsules.joints), 4), np.float32)
        weights[:, 0] = 1.0
        joints = np.zeros((len(capsules.joints), 4), np.uint16)
        joints[:, 0] = capsules.joints
        attributes = pygltflib.Attributes(
            POSITION=blob.add(capsules.positions, "VEC3", _FLOAT, _ARRAY_BUFFER, bounds=True),
            NORMAL=blob.add(capsules.normals, "VEC3", _FLOAT, _ARRAY_BUFFER),
            JOINTS_0=blob.add(joints, "VEC4", _USHORT, _ARRAY_BUFFER),
            WEIGHTS_0=blob.add(weights, "VEC4", _FLOAT, _ARRAY_BUFFER),
        )
        indices = blob.add(capsules.triangles.reshape(-1), "SCALAR", _UINT, _ELEMENT_ARRAY_BUFFER, bounds=True)
        gltf.materials.append(
            pygltflib.Material(
                name="capsules",
                pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
                    baseColorFactor=[0.55, 0.62, 0.75, 1.0], metallicFactor=0.0, roughnessFactor=0.8
                ),
            )
        )
        gltf.meshes.append(
            pygltflib.Mesh(
                name="capsules",
                primitives=[pygltflib.Primitive(attributes=attributes, indices=indices, material=0)],
            )
        )
        inverse_bind = np.tile(np.eye(4, dtype=np.float32), (J, 1, 1))
        inverse_bind[:, 3, :3] = -rest  # column-major: the translation is the 4th column
        gltf.skins.append(
            pygltflib.Skin(
                name=name,
                joints=list(range(J)),
                inverseBindMatrices=blob.add(inverse_bind.reshape(J, 16), "MAT4", _FLOAT),
                skeleton=roots[0] if len(roots) == 1 else None,
            )
        )
        gltf.nodes.append(pygltflib.Node(name=f"{name}_capsules", mesh=0, skin=0))
        scene_nodes.append(J)

    times = (np.arange(T) / motion.fps).astype(np.float32)
    time_accessor = blob.add(times, "SCALAR", _FLOAT, bounds=True)
    rotations = quat_continuous(motion.rotations).astype(np.float32)
    rotations /= np.linalg.norm(rotations, axis=-1, keepdims=True)
    samplers, channels = [], []
    for j in range(J):
        samplers.append(
            pygltflib.AnimationSampler(input=time_accessor, output=blob.add(rotations[:, j], "VEC4", _FLOAT))
        )
        channels.append(
            pygltflib.AnimationChannel(sampler=j, target=pygltflib.AnimationChannelTarget(node=j, path="rotation"))
        )
    for j in [j for j in range(J) if s.has_positions(j) or s.parents[j] < 0]:
        output = blob.add(motion.positions[:, j].astype(np.float32), "VEC3", _FLOAT)
        samplers.append(pygltflib.AnimationSampler(input=time_accessor, output=output))
        channels.append(
            pygltflib.AnimationChannel(
                sampler=len(samplers) - 1, target=pygltflib.AnimationChannelTarget(node=j, path="translation")
            )
        )
    gltf.animations.append(pygltflib.Animation(name=name, samplers=samplers, channels=channels))
    gltf.scenes.append(pygltflib.Scene(name=name, nodes=scene_nodes))
    gltf.scene = 0
    data = blob.bytes()
    gltf.buffers[0].byteLength = len(data)
    gltf.set_binary_blob(data)
    return gltf


GLTF_SUFFIXES = (".glb", ".gltf")


def write_gltf(
    motion: Motion, path: str | os.PathLike, mesh: str = "capsules", units: str | None = None, source: str | None = None
) -> GltfFrame:
    """Write `motion` (BVH frame and units) to `path` (.glb or .gltf) atomically, converted to
    glTF's frame (`gltf_frame`); returns the conversion used."""
    path = Path(path)
    if path.suffix.lower() not in GLTF_SUFFIXES:
        raise ExportError(f"{path}: a glTF file ends in .glb (binary) or .gltf (JSON)")
    frame = gltf_frame(motion, units, source or str(path))
    gltf = motion_to_gltf(to_gltf_frame(motion, frame), mesh=mesh, name=path.stem)
    if path.suffix.lower() == ".glb":
        data = b"".join(gltf.save_to_bytes())
    else:
        gltf.convert_buffers(pygltflib.BufferFormat.DATAURI)
        data = gltf.to_json().encode("utf-8")
    with writing(path, f"; {path.name} is as it was before"), atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return frame


def _node_matrix(node: pygltflib.Node) -> np.ndarray:
    """(4, 4) local transform of a glTF node (row-major, column vectors)."""
    if node.matrix:
        return np.array(node.matrix, dtype=np.float64).reshape(4, 4).T
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(node.rotation or [0, 0, 0, 1]).as_matrix() * np.array(node.scale or [1, 1, 1])
    m[:3, 3] = node.translation or [0, 0, 0]
    return m


def read_gltf_skeleton(path: str | os.PathLike, fps: float = 30.0) -> Motion:
    """The skeleton of a glTF/GLB file as a BVH-style Motion of one frame at rest (metres):
    the joints of its first skin (or every node without a mesh), each joint's OFFSET its rest
    position relative to its parent in world axes, so that the rest rotations are identity."""
    path = Path(path)
    try:
        with warnings.catch_warnings():  # pygltflib warns about a bad header, then fails
            warnings.simplefilter("ignore")
            gltf = pygltflib.GLTF2().load(str(path))
    except Exception as err:  # pygltflib raises many kinds on a bad file
        raise ExportError(f"{path}: cannot be read as glTF ({err})") from None
    if gltf is None or not gltf.nodes:
        raise ExportError(f"{path}: holds no nodes; expected a glTF file with a skeleton")
    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}
    chosen = set(gltf.skins[0].joints) if gltf.skins else {i for i, n in enumerate(gltf.nodes) if n.mesh is None}
    world: dict[int, np.ndarray] = {}

    def world_of(i: int) -> np.ndarray:
        if i not in world:
            up = parent.get(i)
            world[i] = (world_of(up) if up is not None else np.eye(4)) @ _node_matrix(gltf.nodes[i])
        return world[i]

    order, stack = [], sorted(i for i in chosen if _joint_parent(i, parent, chosen) is None)[::-1]
    while stack:  # depth-first, children in node order: parents come first
        i = stack.pop()
        order.append(i)
        stack += sorted((c for c in chosen if _joint_parent(c, parent, chosen) == i), reverse=True)
    index = {i: k for k, i in enumerate(order)}
    parents = np.array([index.get(_joint_parent(i, parent, chosen), -1) for i in order])
    positions = np.array([world_of(i)[:3, 3] for i in order])
    offsets = positions - np.where(parents[:, None] >= 0, positions[np.maximum(parents, 0)], 0.0)
    names = [gltf.nodes[i].name or f"node{i}" for i in order]
    channels = [_ROOT_CHANNELS if p < 0 else _ROOT_CHANNELS[3:] for p in parents]
    return Motion.rest(Skeleton(names, parents, offsets, channels), 1, fps)


def _joint_parent(i: int, parent: dict[int, int], chosen: set[int]) -> int | None:
    """The nearest ancestor of node i among the chosen joints, or None."""
    up = parent.get(i)
    while up is not None and up not in chosen:
        up = parent.get(up)
    return up
