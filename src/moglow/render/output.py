"""Output paths of videos and figures, checked before any work is done (written by `formats.atomic`)."""

from __future__ import annotations

import os
from pathlib import Path

from moglow.errors import ConfigError

KEPT = "; the partial file was removed and {name} was not changed"  # what a failed write leaves


def check_output(path: Path, suffix: str) -> Path:
    """`path`, its folder created; ConfigError naming the file if it has another suffix than
    `suffix` (e.g. '.mp4'), is a folder, or cannot be written."""
    if path.suffix.lower() != suffix:
        raise ConfigError(f"{path}: the output is written as {suffix[1:].upper()}; give a path ending in {suffix}")
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder; give a file path ending in {suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(
            f"{path}: cannot create the output folder ({e.strerror}); choose another output path"
        ) from None
    if not os.access(path.parent, os.W_OK):
        raise ConfigError(f"{path}: the folder {path.parent} is not writable; choose another output path")
    return path
