"""Finding the takes of a data folder: BVH and WAV files paired by file stem."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

from moglow.errors import CorpusError


@dataclass(frozen=True)
class Take:
    """One recording: its name (the file stem), motion and speech files, and the optional
    style CSV next to the BVH (`<name>.csv`)."""

    name: str
    bvh: Path
    wav: Path

    @property
    def csv(self) -> Path | None:
        path = self.bvh.with_suffix(".csv")
        return path if path.is_file() else None


def _by_stem(folder: Path, suffix: str) -> dict[str, Path]:
    return {p.stem: p for p in sorted(folder.iterdir()) if p.is_file() and p.suffix.lower() == suffix}


def find_takes(data_dir: Path) -> list[Take]:
    """Takes of `data_dir`, sorted by name. BVH files are read from `data_dir/motion/` if it
    exists, else `data_dir`; WAV files from `data_dir/audio/` if it exists, else `data_dir`.
    Unpaired files are reported with a warning; a folder without any pair is a CorpusError."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise CorpusError(f"{data_dir}: no such folder; give the folder holding the BVH and WAV takes")
    motion_dir = data_dir / "motion" if (data_dir / "motion").is_dir() else data_dir
    audio_dir = data_dir / "audio" if (data_dir / "audio").is_dir() else data_dir
    bvhs, wavs = _by_stem(motion_dir, ".bvh"), _by_stem(audio_dir, ".wav")
    unpaired = sorted(
        [str(p) for stem, p in bvhs.items() if stem not in wavs]
        + [str(p) for stem, p in wavs.items() if stem not in bvhs]
    )
    if unpaired:
        warnings.warn(
            f"{data_dir}: {len(unpaired)} file(s) without a partner of the same name are skipped: "
            + ", ".join(unpaired),
            stacklevel=2,
        )
    takes = [Take(stem, bvhs[stem], wavs[stem]) for stem in sorted(bvhs.keys() & wavs.keys())]
    if not takes:
        raise CorpusError(
            f"{data_dir}: no take found (a take is NAME.bvh with NAME.wav, in one folder or in "
            f"motion/ and audio/ subfolders); found {len(bvhs)} BVH and {len(wavs)} WAV files"
        )
    return takes
