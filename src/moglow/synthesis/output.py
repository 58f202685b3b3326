"""Writing a synthesis result: sample_000.bvh ..., features.npz, settings.json, all or nothing.

Everything is written into a temporary folder beside the output folder first. A new output
folder is then renamed into place in one step; into an existing folder the files are moved
one by one with `os.replace` (each file complete), settings.json last, and samples left over
from an earlier, larger run into the same folder (it holds a settings.json) are removed.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from moglow.errors import ConfigError
from moglow.motion.bvh import write_bvh
from moglow.motion.skeleton import Motion

SETTINGS_NAME = "settings.json"
FEATURES_NAME = "features.npz"


def sample_name(i: int) -> str:
    """File name of sample i: sample_000.bvh, sample_001.bvh, ..."""
    return f"sample_{i:03d}.bvh"


def write_outputs(out_dir: str | Path, motions: Sequence[Motion], arrays: Mapping[str, np.ndarray],
                  settings: Mapping) -> list[Path]:
    """Write one BVH per motion, `arrays` as features.npz and `settings` as settings.json into
    `out_dir` (created if needed). Returns the written paths, settings.json last."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {out_dir}: is a file, not a folder; give a folder for the samples")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = out_dir.parent / f".{out_dir.name}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    staging.mkdir()  # with the user's umask, as the folder it may become
    try:
        names = [sample_name(i) for i in range(len(motions))]
        for name, motion in zip(names, motions):
            write_bvh(motion, staging / name)
        np.savez(staging / FEATURES_NAME, **{k: np.asarray(v) for k, v in arrays.items()})
        (staging / SETTINGS_NAME).write_text(json.dumps(settings, indent=2) + "\n")
        names += [FEATURES_NAME, SETTINGS_NAME]
        if not out_dir.exists():
            os.replace(staging, out_dir)
        else:
            previous_run = (out_dir / SETTINGS_NAME).is_file()
            for name in names:
                os.replace(staging / name, out_dir / name)
            if previous_run:
                for stale in set(p.name for p in out_dir.glob("sample_[0-9][0-9][0-9].bvh")) - set(names):
                    (out_dir / stale).unlink()
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out_dir / name for name in names]
