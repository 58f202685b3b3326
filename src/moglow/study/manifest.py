"""The study manifest STUDY_DIR/study.json: question, conditions, segments, the rated stimuli,
the practice stimuli (format 2: made from segments of their own, never among the rated ones); and the questions of the paper's two scales (human-likeness, appropriateness), in
our phrasing (not checked against the paper's exact words)."""

from __future__ import annotations

from pathlib import Path

from moglow.errors import ConfigError
from moglow.formats.jsonfile import read_json_object

MANIFEST = "study.json"
FORMAT_VERSION = 2  # 2: practice stimuli of their own ("practice"); 1: practice drawn from the rated stimuli
READABLE_VERSIONS = (1, 2)  # a format-1 study can still be analysed (its practice ratings never were)
QUESTIONS = {
    "human-likeness": {
        "text": "How human-like does the gesture motion appear?",
        "low": "not at all human-like",
        "high": "completely human-like",
    },
    "appropriateness": {
        "text": "How appropriate are the gestures for the speech?",
        "low": "not at all appropriate",
        "high": "completely appropriate",
    },
}


def question(name: str) -> dict:
    """The question `name` (a key of QUESTIONS) or, for any other text ending in '?', that
    question with a 1 (worst) to 5 (best) scale."""
    if name in QUESTIONS:
        return {"id": name, **QUESTIONS[name]}
    if name.strip().endswith("?"):
        return {"id": "custom", "text": name.strip(), "low": "worst", "high": "best"}
    raise ConfigError(f"`question_name={name}`: use {' or '.join(QUESTIONS)}, or your own question ending in '?'")


def load_manifest(study_dir: str | Path, versions: tuple[int, ...] = READABLE_VERSIONS) -> dict:
    """The manifest of a study folder made by `moglow study create`, of one of the format
    `versions` (ConfigError naming the file otherwise: missing, unreadable, oversized, nested
    too deep, not JSON, another version)."""
    path = Path(study_dir) / MANIFEST
    if not path.is_file():
        raise ConfigError(
            f"{study_dir}: no {MANIFEST}; make the study first with `moglow study create {study_dir} ...`"
        )
    fix = f"make the study again with `moglow study create {study_dir} ...`"
    manifest = read_json_object(path, fix, ConfigError)
    if manifest.get("format_version") not in versions:
        raise ConfigError(
            f"{path}: format_version {manifest.get('format_version')!r}, this moglow reads "
            f"{' or '.join(map(str, versions))} here"
            + (" (format 1 showed practice videos that were also rated)" if manifest.get("format_version") == 1 else "")
            + f"; {fix}"
        )
    for key, kind in (("stimuli", list), ("training", list), ("practice", list), ("question", dict)):
        if not isinstance(manifest.get(key, [] if key in ("training", "practice") else None), kind):
            raise ConfigError(f"{path}: `{key}` missing or not a {kind.__name__}; {fix}")
    for item in manifest["stimuli"] + manifest.get("practice", []):
        if not (isinstance(item, dict) and isinstance(item.get("id"), str)):
            raise ConfigError(f"{path}: a stimulus without a text `id` ({str(item)[:60]}); {fix}")
        video = item.get("video", "")
        if not isinstance(video, str) or Path(video).is_absolute() or ".." in Path(video).parts:
            raise ConfigError(
                f"{path}: stimulus {item['id'][:20]!r}: `video` not a path inside the study folder; {fix}"
            )
    return manifest
