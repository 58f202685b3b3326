"""A prepared corpus on disk (see `moglow.data.prepare`) and its segments.

Layout: `manifest.json` (written last: a folder without it is no corpus, see `manifest.folder_kind`),
`pipeline.json` (the fitted MotionPipeline) and `arrays/<take>.<variant>.npz`, each holding
`motion (T, Dm)` standardised features, `speech (T, Da)` and `style (T, S)` float32 in their
own units (their training-split mean and std are in the manifest's `normalisation`).
The window datasets (`moglow.data.windows`) and `describe_corpus` are importable from here too.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from moglow.data.describe import describe_corpus
from moglow.data.manifest import ARRAYS, MANIFEST, PIPELINE, STREAMS, check_contents, malformed, read_manifest
from moglow.data.npz import load_npz
from moglow.data.splits import HELD_OUT, SPLITS
from moglow.data.windows import OrderedWindowDataset, WindowDataset
from moglow.errors import ConfigError, CorpusError
from moglow.formats.jsonfile import loads
from moglow.formats.reading import read_bytes, regular_file_size
from moglow.motion.pipeline import MotionPipeline

__all__ = ["Corpus", "OrderedWindowDataset", "Segment", "WindowDataset", "describe_corpus", "read_manifest"]


@dataclass(frozen=True)
class Segment:
    """Frames [start, stop) of array file `file` (at the corpus fps), all of one split; frame
    start + k is at start_seconds + k * `frame_seconds` in take `take` (end_seconds: just after
    the last)."""

    file: str
    take: str
    variant: str
    split: str
    start: int
    stop: int
    start_seconds: float
    end_seconds: float

    @property
    def length(self) -> int:
        return self.stop - self.start

    @property
    def frame_seconds(self) -> float:
        """Take seconds per frame: 1 / fps, speed / fps in an augmented copy (`moglow.audio.augment`)."""
        return (self.end_seconds - self.start_seconds) / self.length

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _inside(directory: Path, name: str) -> Path:
    """The array file `name` of the corpus at `directory`; CorpusError if it or arrays/ is a
    symbolic link or resolves outside the corpus: a corpus is read from inside itself only."""
    path = directory / name
    if (
        (directory / ARRAYS).is_symlink()
        or path.is_symlink()
        or path.resolve().parent != (directory / ARRAYS).resolve()
    ):
        raise CorpusError(
            f"{path}: a symbolic link (or under one) that may lead outside the corpus; a corpus is read from "
            "inside its folder only: copy the file in place of the link, or re-run `moglow prepare`"
        )
    return path


def _load_arrays(directory: Path, manifest: dict) -> dict[str, dict[str, np.ndarray]]:
    """Every array file listed in the manifest, checked against its recorded size and layout
    before its data is read (`load_npz`)."""
    widths = {stream: len(manifest["features"][stream]) for stream in STREAMS}
    arrays = {}
    for name, info in sorted(manifest["files"].items()):
        path = _inside(directory, name)
        if not path.is_file() or path.stat().st_size != info["bytes"]:
            raise CorpusError(
                f"{path}: missing or of another size than {directory / MANIFEST} records; "
                "the corpus is damaged: re-run `moglow prepare`"
            )
        regular_file_size(path, CorpusError)
        try:
            data = load_npz(path, {stream: (int(info["frames"]), widths[stream]) for stream in STREAMS})
        except (OSError, EOFError, zipfile.BadZipFile, KeyError) as e:
            raise CorpusError(
                f"{path}: cannot be read as .npz ({e}); the corpus is damaged: re-run `moglow prepare`"
            ) from None
        except ValueError as e:
            why = (
                "holds Python objects, which moglow corpora never do, and is not loaded, for safety"
                if "pickle" in str(e)
                else f"{e}: its arrays do not match the manifest ({info['frames']} frames, widths {widths}, float32)"
            )
            raise CorpusError(f"{path}: {why}; the corpus is damaged: re-run `moglow prepare`") from None
        for stream in STREAMS:
            bad = ~np.isfinite(data[stream])
            if bad.any():
                frame = int(np.argmax(bad.any(axis=1)))
                raise CorpusError(
                    f"{path}: its {stream} array holds {int(bad.sum())} NaN or infinite values (the first at frame "
                    f"{frame}); the corpus is damaged: re-run `moglow prepare` on the takes"
                )
        arrays[name] = data
    return arrays


class Corpus:
    """A loaded corpus: `manifest` (dict), `arrays` (file -> {'motion', 'speech', 'style'}),
    loaded once into memory, and its segments by split."""

    def __init__(self, directory: Path, manifest: dict, arrays: dict[str, dict[str, np.ndarray]]):
        self.directory = Path(directory)
        self.manifest = manifest
        self.arrays = arrays
        self._segments = [Segment(**s) for s in manifest["segments"]]

    @classmethod
    def load(cls, directory: Path) -> Corpus:
        """Read and validate a corpus folder (CorpusError naming the fix if it is incomplete,
        damaged or of another format version)."""
        directory = Path(directory)
        manifest = read_manifest(directory)
        try:
            check_contents(directory, manifest)
            corpus = cls(directory, manifest, _load_arrays(directory, manifest))
            for s in corpus._segments:
                frames = manifest["files"].get(s.file, {}).get("frames", 0)
                if not 0 <= s.start < s.stop <= frames:
                    raise CorpusError(
                        f"{directory / MANIFEST}: segment {s.start}-{s.stop} of {s.file} lies outside its "
                        f"{frames} frames; the corpus is damaged: re-run `moglow prepare`"
                    )
        except (KeyError, TypeError, AttributeError) as e:
            raise malformed(directory, e) from None
        return corpus

    @cached_property
    def pipeline(self) -> MotionPipeline:
        """The fitted MotionPipeline (from pipeline.json)."""
        path = self.directory / PIPELINE
        fix = "the corpus is damaged: re-run `moglow prepare`"
        try:
            return MotionPipeline.from_dict(
                loads(read_bytes(path, CorpusError, what="pipeline file", fix=fix).decode())
            )
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise CorpusError(f"{path}: not valid JSON ({e}); {fix}") from None
        except (KeyError, TypeError, ValueError) as e:
            raise CorpusError(f"{path}: a field is missing or malformed ({e!r}); {fix}") from None
        except ConfigError as e:
            raise CorpusError(f"{path}: {e}") from None

    @property
    def fps(self) -> float:
        return float(self.manifest["fps"])

    @property
    def feature_names(self) -> dict[str, list[str]]:
        """{'motion': [...], 'speech': [...], 'style': [...]} column names."""
        return self.manifest["features"]

    @property
    def style_names(self) -> list[str]:
        return self.manifest["features"]["style"]

    def dims(self) -> dict[str, int]:
        """Widths of the three streams: {'motion': Dm, 'speech': Da, 'style': S}."""
        return {stream: len(names) for stream, names in self.feature_names.items()}

    def segments(self, split: str, gap_frames: int = 0) -> list[Segment]:
        """The segments of `split` ('train', 'val' or 'test'), in manifest order. gap_frames:
        training frames within that many frames (at the corpus fps) of a held-out interval of
        their take are cut away, so a training segment may shrink, split or vanish."""
        if split not in SPLITS:
            raise CorpusError(f"unknown split {split!r}: use one of {', '.join(SPLITS)}")
        chosen = [s for s in self._segments if s.split == split]
        if split != "train" or gap_frames <= 0:
            return chosen
        return [piece for s in chosen for piece in self._outside_gaps(s, gap_frames)]

    def held_out(self, take: str) -> np.ndarray:
        """(N, 2) [start, end) seconds of the take's val and test intervals."""
        pieces = [(a, b) for split, a, b in self.manifest["takes"][take]["splits"] if split in HELD_OUT]
        return np.array(pieces, dtype=np.float64).reshape(-1, 2)

    def _outside_gaps(self, segment: Segment, gap_frames: int) -> list[Segment]:
        """The runs of `segment`'s frames lying at least `gap_frames` of its frames from every
        held-out interval of its take."""
        held, step = self.held_out(segment.take), segment.frame_seconds
        times = segment.start_seconds + np.arange(segment.length) * step
        gap, eps = gap_frames * step, 1e-6
        near = (times[:, None] >= held[:, 0] - gap - eps) & (times[:, None] < held[:, 1] + gap - eps)
        keep = np.concatenate([[False], ~near.any(axis=1), [False]])
        edges = np.flatnonzero(np.diff(keep.astype(np.int8)))
        return [
            Segment(
                segment.file,
                segment.take,
                segment.variant,
                segment.split,
                segment.start + a,
                segment.start + b,
                segment.start_seconds + a * step,
                segment.start_seconds + b * step,
            )
            for a, b in zip(edges[::2], edges[1::2])
        ]

    def window(self, segment: Segment, offset: int, frames: int) -> dict[str, np.ndarray]:
        """Frames [offset, offset + frames) of `segment`: {'motion', 'speech', 'style'} views."""
        start = segment.start + offset
        data = self.arrays[segment.file]
        return {stream: data[stream][start : start + frames] for stream in STREAMS}
