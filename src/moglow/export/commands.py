"""`moglow export` and `moglow retarget`: files in, files out, formats chosen by suffix."""

from __future__ import annotations

import os
from pathlib import Path

from moglow.errors import ExportError, RetargetError
from moglow.export.fbx import write_fbx
from moglow.export.gltf import GLTF_SUFFIXES, read_gltf_skeleton, write_gltf
from moglow.motion.bvh import read_bvh, write_bvh
from moglow.motion.joint_maps import joint_map, load_map
from moglow.motion.retarget import retarget
from moglow.motion.skeleton import Motion

EXPORT_SUFFIXES = GLTF_SUFFIXES + (".fbx",)


def write_motion(motion: Motion, path: str | os.PathLike, mesh: str = "capsules", units: str | None = None) -> Path:
    """Write `motion` as the suffix of `path` says: .bvh, .glb, .gltf or .fbx (through Blender)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        write_bvh(motion, path)
    elif suffix in GLTF_SUFFIXES:
        write_gltf(motion, path, mesh=mesh, units=units)
    elif suffix == ".fbx":
        write_fbx(motion, path, mesh=mesh, units=units)
    else:
        raise ExportError(f"{path}: cannot tell the format from '{suffix}'; use .bvh, .glb, .gltf or .fbx")
    return path


def export_file(
    take: str | os.PathLike, out: str | os.PathLike, mesh: str = "capsules", units: str | None = None
) -> Path:
    """`moglow export`: the BVH `take` as glTF (.glb, .gltf) or FBX (.fbx) at `out`."""
    out = Path(out)
    if out.suffix.lower() not in EXPORT_SUFFIXES:
        raise ExportError(f"{out}: export writes .glb, .gltf or .fbx (got '{out.suffix}')", field="out")
    return write_motion(read_bvh(take), out, mesh=mesh, units=units)


def read_target(path: str | os.PathLike) -> tuple[Motion, str | None]:
    """A retargeting target: a BVH (its skeleton and frames) or a glTF's skeleton at rest
    (metres); with the target's units where the format fixes them ("m" for glTF)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return read_bvh(path), None
    if suffix in GLTF_SUFFIXES:
        return read_gltf_skeleton(path), "m"
    raise RetargetError(f"{path}: a target skeleton is a .bvh, .glb or .gltf file", field="to")


def retarget_file(
    take: str | os.PathLike,
    to: str | os.PathLike,
    out: str | os.PathLike,
    map: str | os.PathLike | None = None,  # noqa: A002 (the command line's name)
    mesh: str = "capsules",
) -> Path:
    """`moglow retarget`: the BVH `take`'s motion on the skeleton of `to` (BVH, glb, gltf),
    written to `out` (.bvh, .glb, .gltf, .fbx); `map`: a JSON map {source joint: target joint}
    instead of the built-in name maps. Nothing is written when the map or target does not fit."""
    out = Path(out)
    if out.suffix.lower() not in (".bvh",) + EXPORT_SUFFIXES:
        raise RetargetError(f"{out}: retarget writes .bvh, .glb, .gltf or .fbx (got '{out.suffix}')", field="out")
    source = read_bvh(take)
    target, units = read_target(to)
    custom = load_map(map) if map is not None else None
    mapping = joint_map(source.skeleton, target.skeleton, custom, where=str(map) if map else f"{to}")
    return write_motion(retarget(source, target, mapping), out, mesh=mesh, units=units)
