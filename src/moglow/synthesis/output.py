"""Writing a synthesis result: sample_000.bvh ..., features.npz, settings.json, all or nothing.

Everything is written into a temporary folder beside the output folder, which is then renamed
into place in one step. The output folder must be new or empty: earlier takes and other files
are never overwritten or removed.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from moglow.errors import ConfigError
from moglow.formats.atomic import atomic_folder, writing
from moglow.formats.layout import SYNTHESIS_FEATURES, SYNTHESIS_SETTINGS, sample_name
from moglow.motion.bvh import write_bvh
from moglow.motion.skeleton import Motion


def check_output_dir(out_dir: str | Path) -> Path:
    """The output folder, after checking it is new or empty (ConfigError otherwise)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"`out={out_dir}`: is a file, not a folder; give a folder for the samples")
    if out_dir.is_dir():
        held = sorted(p.name for p in out_dir.iterdir())
        if held:
            listed = ", ".join(held[:3]) + (f" and {len(held) - 3} more" if len(held) > 3 else "")
            raise ConfigError(
                f"`out={out_dir}`: the folder already holds {listed}; give a new or empty folder "
                "(moglow never overwrites earlier takes)"
            )
    return out_dir


def check_formats(formats: Sequence[str]) -> list[str]:
    """The formats beside BVH (glb, gltf, fbx) of `formats`; ConfigError for an unknown one, or
    fbx without Blender (`moglow.export.fbx`)."""
    from moglow.export.commands import EXPORT_SUFFIXES
    from moglow.export.fbx import NO_BLENDER, find_blender

    known = [suffix.lstrip(".") for suffix in EXPORT_SUFFIXES]
    extra = [f for f in dict.fromkeys(formats) if f != "bvh"]
    unknown = [f for f in extra if f not in known]
    if unknown:
        raise ConfigError(f"`format={','.join(formats)}`: {', '.join(unknown)} is not one of bvh, {', '.join(known)}")
    if "fbx" in extra:
        if find_blender() is None:
            raise ConfigError(f"`format=fbx`: {NO_BLENDER}")
    return extra


def write_outputs(
    out_dir: str | Path,
    motions: Sequence[Motion],
    arrays: Mapping[str, np.ndarray],
    settings: Mapping,
    formats: Sequence[str] = ("bvh",),
) -> list[Path]:
    """Write one BVH per motion (and beside it one file per other format in `formats`: glb,
    gltf, fbx; `moglow.export`), `arrays` as features.npz and `settings` as settings.json into
    the new or empty folder `out_dir`. Returns the written paths, settings.json last."""
    out_dir = check_output_dir(out_dir)
    extra = check_formats(formats)
    kept = f"; nothing was written to {out_dir} (its partial samples were removed)"
    with writing(out_dir, kept), atomic_folder(out_dir) as staging:  # out_dir is absent or empty (checked above)
        names = [sample_name(i) for i in range(len(motions))]
        for name, motion in zip(names, motions):
            write_bvh(motion, staging / name)
        if extra:
            from moglow.export.commands import write_motion

            others = [Path(name).with_suffix(f".{suffix}").name for name in names for suffix in extra]
            for other, motion in zip(others, [m for m in motions for _ in extra]):
                write_motion(motion, staging / other)
            names += others
        np.savez(staging / SYNTHESIS_FEATURES, **{k: np.asarray(v) for k, v in arrays.items()})
        (staging / SYNTHESIS_SETTINGS).write_text(json.dumps(settings, indent=2) + "\n")
        names += [SYNTHESIS_FEATURES, SYNTHESIS_SETTINGS]
    return [out_dir / name for name in names]
