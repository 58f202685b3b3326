"""The fingerprint of a prepared corpus: what tells a run, an experiment or a cached FGD encoder
that the corpus was prepared again."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from moglow.data.manifest import MANIFEST, PIPELINE


def corpus_fingerprint(corpus_dir: str | os.PathLike) -> str:
    """sha256 (hex) of the corpus's manifest.json and pipeline.json (prepare writes them
    byte-identically for the same takes and options): it changes when the corpus is prepared
    again differently."""
    digest = hashlib.sha256()
    for name in (MANIFEST, PIPELINE):
        digest.update((Path(corpus_dir) / name).read_bytes())
    return digest.hexdigest()
