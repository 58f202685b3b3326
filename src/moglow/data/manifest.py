"""The corpus format: its version, file names and the reading of its manifest.

A folder without manifest.json is named for what it is instead (`folder_kind`): a training run,
a synthesis output, a folder of takes, or a corpus whose preparation was interrupted.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from moglow.data.takes import media_files
from moglow.errors import CorpusError, MoglowError
from moglow.formats.jsonfile import read_json
from moglow.formats.layout import RUN_CHECKPOINTS, RUN_CONFIG, SYNTHESIS_FEATURES, SYNTHESIS_SETTINGS, sample_files
from moglow.limits import MAX_FPS, MIN_FPS
from moglow.safenames import is_plain_name

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
PIPELINE = "pipeline.json"
ARRAYS = "arrays"
STREAMS = ("motion", "speech", "style")

# `moglow prepare --out X` builds X in a hidden folder .X.partial-* beside it (moglow.data.prepare).
STAGING = re.compile(r"^\.(?P<target>.+)\.partial-[^.]+$")


def _run_config(directory: Path) -> dict | None:
    """The config.json of a training run in `directory` (its 'train' and 'model' entries), or None."""
    try:
        config = read_json(directory / RUN_CONFIG)
    except MoglowError:
        return None
    return config if isinstance(config, dict) and {"train", "model"} <= set(config) else None


def folder_kind(directory: Path) -> str:
    """What the folder `directory` holds: 'corpus', 'run' (a training run), 'synthesis' (a
    synthesis output), 'staging' (the temporary folder of an interrupted preparation),
    'incomplete' (corpus files without manifest.json), 'takes' (BVH and WAV files), 'empty' or
    'other'."""
    directory = Path(directory)
    names = {p.name for p in directory.iterdir()}
    if (directory / MANIFEST).is_file():
        return "corpus"
    if names & set(RUN_CHECKPOINTS) or _run_config(directory) is not None:
        return "run"
    synthesis = (directory / SYNTHESIS_FEATURES).exists() or sample_files(directory)
    if (directory / SYNTHESIS_SETTINGS).is_file() and synthesis:
        return "synthesis"
    if STAGING.match(directory.name) and names <= {PIPELINE, ARRAYS}:
        return "staging"
    if (directory / PIPELINE).is_file() or any((directory / ARRAYS).glob("*.npz")):
        return "incomplete"
    if all(media_files(directory)):
        return "takes"
    return "other" if names else "empty"


def listing(directory: Path, names, limit: int = 5) -> str:
    """`names` (entries of `directory`) as a short text, folders marked with a slash."""
    shown = [n + "/" if (directory / n).is_dir() else n for n in sorted(names)]
    return ", ".join(shown[:limit]) + (f" and {len(shown) - limit} more" if len(shown) > limit else "")


def not_a_corpus(directory: Path) -> CorpusError:
    """The CorpusError for `directory`, which holds no manifest.json: what it is and the fix."""
    directory = Path(directory)
    prepare = f"moglow prepare (`out={directory}`)"
    if not directory.exists():
        left = sorted(directory.parent.glob(f".{directory.name}.partial-*")) if directory.parent.is_dir() else []
        if left:
            return CorpusError(
                f"{directory}: no such corpus folder; its preparation was interrupted (it left "
                f"{left[0]}); delete that and re-run {prepare}"
            )
        return CorpusError(f"{directory}: no such corpus folder; make one with {prepare}")
    if not directory.is_dir():
        return CorpusError(
            f"{directory} is a file, not a corpus folder; give the folder written by moglow prepare (its `out`)"
        )
    try:
        kind = folder_kind(directory)
    except OSError as e:
        return CorpusError(f"{directory}: cannot be read ({e.strerror}); check its permissions")
    if kind == "run":
        best = directory / RUN_CHECKPOINTS[0]
        state = (
            f"inspect or synthesize its best.pt (`moglow inspect {best}`)"
            if best.is_file()
            else "it has saved no checkpoint yet"
        )
        corpus = (_run_config(directory) or {}).get("corpus")
        return CorpusError(
            f"{directory} is a moglow training run, not a corpus (no {MANIFEST}): {state}"
            + (f"; its corpus is {corpus}" if corpus else "")
        )
    if kind == "synthesis":
        samples = sample_files(directory)
        return CorpusError(
            f"{directory} is a synthesis output ({SYNTHESIS_SETTINGS}, {len(samples)} sample BVH files), not a corpus: "
            + (f"inspect a sample with `moglow inspect {samples[0]}`" if samples else f"see its {SYNTHESIS_SETTINGS}")
        )
    if kind == "takes":
        bvhs, wavs = media_files(directory)
        return CorpusError(
            f"{directory} is a folder of takes ({len(bvhs)} BVH and {len(wavs)} WAV files), not a "
            f"corpus: prepare a corpus from it (moglow prepare {directory})"
        )
    if kind == "staging":
        target = directory.parent / STAGING.match(directory.name)["target"]
        return CorpusError(
            f"{directory} is the temporary folder of an interrupted `moglow prepare`, not a corpus; "
            f"delete it and re-run moglow prepare (`out={target}`)"
        )
    if kind == "incomplete":
        held = listing(directory, {p.name for p in directory.iterdir()} & {PIPELINE, ARRAYS})
        return CorpusError(
            f"{directory / MANIFEST} is missing: {directory} is an incomplete corpus (it holds {held} "
            f"but no {MANIFEST}, which `moglow prepare` writes last: its preparation or copy was "
            f"interrupted); re-run {prepare}"
        )
    if kind == "empty":
        return CorpusError(f"{directory} is empty, not a moglow corpus; make one with {prepare}")
    return CorpusError(
        f"{directory} is not a moglow corpus (no {MANIFEST}; it holds "
        f"{listing(directory, [p.name for p in directory.iterdir()])}); give a folder written by "
        "moglow prepare (its `out`)"
    )


def read_manifest(directory: Path) -> dict:
    """The manifest of the corpus at `directory`, its format version checked."""
    path = directory / MANIFEST
    if not path.is_file():
        raise not_a_corpus(directory)
    manifest = read_json(path, CorpusError, "re-run `moglow prepare`")
    version = manifest.get("format_version") if isinstance(manifest, dict) else None
    if version != FORMAT_VERSION:
        raise CorpusError(
            f"{path}: format_version {version!r}, but this moglow reads corpus format {FORMAT_VERSION}; "
            f"re-run moglow prepare (`out={directory}`) with this moglow"
        )
    _check_names(path, manifest)
    return manifest


def _check_names(path: Path, manifest: dict) -> None:
    """CorpusError unless every array file the manifest lists is arrays/<plain file name> and
    every take name is a plain file name (a tampered manifest must not reach outside the corpus)."""

    def entries(key: str, kind: type):  # malformed fields are Corpus.load's to report
        value = manifest.get(key)
        return value if isinstance(value, kind) else kind()

    listed = [
        (f"files entry {name!r}", name.partition("/")[2] if name.startswith(f"{ARRAYS}/") else None)
        for name in entries("files", dict)
    ]
    listed += [(f"take name {name!r}", name) for name in entries("takes", dict)]
    listed += [
        (f"segment take {s.get('take')!r}", s.get("take"))
        for s in entries("segments", list)
        if isinstance(s, dict) and "take" in s
    ]
    for field, name in listed:
        if not is_plain_name(name):
            raise CorpusError(
                f"{path}: {field} is not a plain file name inside the corpus ({ARRAYS}/NAME.npz for files, "
                "no folders, '..' or hidden names for takes); the manifest was edited or damaged: re-run "
                "`moglow prepare` on the takes"
            )


def malformed(directory: Path, error: Exception) -> CorpusError:
    """The CorpusError for a manifest at `directory` with a missing or mistyped field."""
    return CorpusError(
        f"{directory / MANIFEST}: a field is missing or malformed ({error!r}); the corpus is damaged: "
        "re-run `moglow prepare`"
    )


def check_contents(directory: Path, manifest: dict) -> None:
    """CorpusError naming the field unless the manifest's numbers are usable: a frame rate in
    [MIN_FPS, MAX_FPS], finite normalisation means and positive finite stds of one value per
    feature, finite style percentiles (KeyError/TypeError for a missing fps or mistyped fields)."""
    path = directory / MANIFEST

    def refuse(field: str, problem: str) -> CorpusError:
        return CorpusError(
            f"{path}: {field} {problem}; the manifest was edited or damaged: re-run `moglow prepare` on the takes"
        )

    fps = manifest["fps"]
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not MIN_FPS <= fps <= MAX_FPS:
        raise refuse(f"fps = {fps!r}", f"is not a frame rate of {MIN_FPS:g} to {MAX_FPS:g} frames per second")
    for stream, stats in manifest.get("normalisation", {}).items():
        if not isinstance(stats, dict):  # motion: standardised in the arrays by pipeline.json
            continue
        width = len(manifest["features"][stream])
        mean, std = (np.asarray(stats[k], dtype=np.float64) for k in ("mean", "std"))
        if mean.shape != (width,) or std.shape != (width,):
            raise refuse(
                f"normalisation of {stream}", f"holds {mean.size} means and {std.size} stds for {width} features"
            )
        if not np.isfinite(mean).all() or not (np.isfinite(std) & (std > 0)).all():
            raise refuse(
                f"normalisation of {stream}",
                "holds a NaN or infinite mean, or a std that is not a positive number (prepare writes 1 for a "
                "constant channel)",
            )
    for name, table in manifest.get("style", {}).get("percentiles", {}).items():
        values = np.asarray(list(table.values()), dtype=np.float64)
        if not np.isfinite(values).all():
            raise refuse(f"style percentiles of {name!r}", "hold NaN or infinite values")
