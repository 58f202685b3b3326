"""`moglow inspect`: say what a BVH, WAV, corpus folder or checkpoint holds."""

from __future__ import annotations

from pathlib import Path

from moglow.errors import MoglowError


def describe_path(path: Path) -> str:
    """A human-readable summary of `path`, chosen by what it is."""
    path = Path(path)
    if not path.exists():
        raise MoglowError(f"{path}: no such file or folder")
    if path.is_dir():
        from moglow.data.corpus import describe_corpus

        return describe_corpus(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from moglow.motion.bvh import read_bvh
        from moglow.motion.describe import describe_motion

        return describe_motion(read_bvh(path), source=path)
    if suffix == ".wav":
        from moglow.audio.describe import describe_wav

        return describe_wav(path)
    if suffix in (".pt", ".ckpt", ".pth"):
        from moglow.training.checkpoint import describe_checkpoint

        return describe_checkpoint(path)
    raise MoglowError(f"{path}: cannot inspect a '{suffix}' file; give a .bvh, .wav, .pt checkpoint or a corpus folder")
