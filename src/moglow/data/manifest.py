"""The corpus format: its version, file names and the reading of its manifest."""

from __future__ import annotations

import json
from pathlib import Path

from moglow.errors import CorpusError

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
PIPELINE = "pipeline.json"
ARRAYS = "arrays"
STREAMS = ("motion", "speech", "style")


def read_manifest(directory: Path) -> dict:
    """The manifest of the corpus at `directory`, its format version checked."""
    path = directory / MANIFEST
    if not directory.is_dir():
        raise CorpusError(f"{directory}: no such corpus folder; make one with `moglow prepare DATA_DIR --out {directory}`")
    if not path.is_file():
        state = "an incomplete corpus (its preparation was interrupted)" if any(directory.iterdir()) else "empty"
        raise CorpusError(f"{path} is missing: {directory} is {state}; re-run `moglow prepare DATA_DIR --out {directory}`")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CorpusError(f"{path}: not valid JSON ({e}); re-run `moglow prepare`") from None
    version = manifest.get("format_version") if isinstance(manifest, dict) else None
    if version != FORMAT_VERSION:
        raise CorpusError(
            f"{path}: format_version {version!r}, but this moglow reads corpus format {FORMAT_VERSION}; "
            f"re-run `moglow prepare DATA_DIR --out {directory}` with this moglow"
        )
    return manifest


def malformed(directory: Path, error: Exception) -> CorpusError:
    """The CorpusError for a manifest at `directory` with a missing or mistyped field."""
    return CorpusError(
        f"{directory / MANIFEST}: a field is missing or malformed ({error!r}); the corpus is damaged: "
        "re-run `moglow prepare`"
    )
