"""The study manifest STUDY_DIR/study.json: question, conditions, segments, stimuli, training
examples; and the questions of the paper's two scales (human-likeness, appropriateness), in
our phrasing (not checked against the paper's exact words)."""

from __future__ import annotations

import json
from pathlib import Path

from moglow.errors import ConfigError

MANIFEST = "study.json"
FORMAT_VERSION = 1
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


def load_manifest(study_dir: str | Path) -> dict:
    """The manifest of a study folder made by `moglow study create` (ConfigError otherwise)."""
    path = Path(study_dir) / MANIFEST
    if not path.is_file():
        raise ConfigError(
            f"{study_dir}: no {MANIFEST}; make the study first with `moglow study create {study_dir} ...`"
        )
    manifest = json.loads(path.read_text())
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ConfigError(
            f"{path}: format_version {manifest.get('format_version')!r}, this moglow reads "
            f"{FORMAT_VERSION}; make the study again with this moglow"
        )
    return manifest
