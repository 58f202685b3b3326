"""`moglow prepare`: a folder of BVH + WAV takes -> a corpus folder (see `moglow.data.corpus`).

Steps: pair takes by stem; read and align each take; convert the motion to the target rate
(phase-offset sequences); split every take's timeline into train / val / test; fit the motion
pipeline on the training frames; write, per take and variant (`phase<p>` and, for training,
`phase<p>-mirrored`; with `augment`, `aug<i>` and `aug<i>-mirrored`), the motion features,
speech features and style channels of the frames the variant is used for, then pipeline.json
and manifest.json. The original `phase0` variant holds the whole take; the augmented variants
(other phases, mirrored copies, augmented speech) hold only its training segments, back to
back (segments never cross). CSV and constant style channels are the same for a take's
mirrored copies; computed signals are computed from the mirrored motion. An augmented copy
(`moglow.audio.augment`) is the take's audio with its draws applied and its motion stretched
alike, resampled to the target rate; its segments' times are the take's.

Speech and style arrays keep their own units (log-mel, style units); their training-split
mean and std are recorded under `normalisation`, as are the style percentiles (over every
phase variant, mirrored included; augmented copies, whose stretched motion is not the
corpus's, are left out of these statistics as of the pipeline fit). The corpus is built in a
hidden temporary folder next to `out_dir` and renamed into place when complete; files carry no
timestamps and JSON keys are sorted, so the same input gives byte-identical output.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from moglow.audio.augment import Augmentation, SpeechAugmentConfig, augment_speech, draw, noise_generator
from moglow.audio.features import ONSET_LAG_SECONDS, SpeechFeatureConfig, recording_level, speech_features
from moglow.audio.wav import load_wav
from moglow.data.align import Alignment, align
from moglow.data.corpus import Segment
from moglow.data.manifest import ARRAYS, FORMAT_VERSION, MANIFEST, PIPELINE
from moglow.data.npz import save_npz
from moglow.data.splits import check_takes, default_split, parse_split, take_timelines
from moglow.data.takes import Take, find_takes
from moglow.errors import ConfigError, CorpusError, WriteError
from moglow.folderlock import folder_lock
from moglow.formats.atomic import writing
from moglow.limits import frame_rate
from moglow.motion.bvh import read_bvh
from moglow.motion.describe import check_y_up
from moglow.motion.pipeline import MotionPipeline, PipelineConfig
from moglow.motion.resample import resample
from moglow.motion.skeleton import Motion
from moglow.style.channels import (
    DEFAULT_CHANNELS,
    StyleChannel,
    StyleCSV,
    channel_values,
    parse_channels,
    read_metadata,
    read_style_csv,
)
from moglow.style.percentiles import DEFAULT_PERCENTILES, style_percentiles

CORPUS_PRESETS = {"upper-body": ("upper-body", "hip-centric"), "full-body": ("full-body", "deltas")}  # (joints, root)
CORPUS_ENTRIES = {MANIFEST, PIPELINE, ARRAYS}


def corpus_preset(preset: str, fps: float) -> PipelineConfig:
    """The PipelineConfig of a corpus preset: upper-body (hip-centric) or full-body (root deltas)."""
    if preset not in CORPUS_PRESETS:
        raise ConfigError(f"`preset={preset}`: unknown corpus preset; use one of {', '.join(CORPUS_PRESETS)}")
    joints, root = CORPUS_PRESETS[preset]
    return PipelineConfig(fps=fps, joints=joints, root=root)


def _check_options(max_mismatch_seconds: float, style_window_seconds: float, percentiles: Sequence[float]) -> None:
    """ConfigError naming the first out-of-range option."""
    if not max_mismatch_seconds >= 0:
        raise ConfigError(f"`max_mismatch_seconds={max_mismatch_seconds!r}`: give 0 or more seconds")
    if not style_window_seconds > 0:
        raise ConfigError(f"style_window_seconds={style_window_seconds!r}: give a positive number of seconds, e.g. 4")
    if not all(0 <= q <= 100 for q in percentiles):
        raise ConfigError(f"percentiles={tuple(percentiles)!r}: give percentages from 0 to 100")


def _metadata(data_dir: Path, path: Path | None, channels: Sequence[StyleChannel]):
    """(per-take constants, their file) if a channel needs them, else (None, None)."""
    if path is not None and not Path(path).is_file():
        raise CorpusError(f"`metadata={path}`: no such file; give the metadata file (JSON or CSV) of the takes")
    if not any(c.kind == "constant" for c in channels):
        if path is not None:
            read_metadata(Path(path))  # checked, though no channel reads it
        return None, None
    candidates = [Path(path)] if path else [data_dir / "metadata.json", data_dir / "metadata.csv"]
    for candidate in candidates:
        if candidate.is_file():
            return read_metadata(candidate), candidate
    raise CorpusError(
        f"{candidates[0]}: not found; constant style channels read a metadata file "
        f"(metadata.json {{take: {{field: number}}}} or metadata.csv with a take column, in {data_dir})"
    )


def _check_destination(out_dir: Path) -> None:
    """Refuse to replace anything but a corpus (or an empty folder)."""
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise CorpusError(f"`out={out_dir}`: exists and is not a folder; choose another `out`")
    entries = {p.name for p in out_dir.iterdir()}
    if entries and not (MANIFEST in entries and entries <= CORPUS_ENTRIES):
        raise CorpusError(
            f"`out={out_dir}`: exists and is not a moglow corpus (it holds {', '.join(sorted(entries)[:5])}); "
            "choose another `out`, or remove the folder yourself"
        )


@dataclass(frozen=True)
class _StyleSetup:
    """How style channels are computed: definitions, per-take constants, window, percentiles."""

    channels: list[StyleChannel]
    metadata: dict | None
    metadata_path: Path | None
    window_seconds: float
    percentiles: Sequence[float]


@dataclass
class _Sequence:
    """One target-rate sequence of a take with its raw speech features: a phase (`phase<p>`)
    or an augmented copy (`aug<i>`, with its draws). offset: the take's seconds at frame 0."""

    name: str
    motion: Motion
    speech: np.ndarray
    offset: float
    augmentation: Augmentation | None = None

    @property
    def time_scale(self) -> float:
        """Take seconds per second of the sequence: an augmented copy's speed factor, else 1."""
        return 1.0 if self.augmentation is None else float(self.augmentation.speed)


@dataclass
class _LoadedTake:
    """A take read and aligned: its target-rate phase sequences and augmented copies, and its
    style CSV."""

    take: Take
    alignment: Alignment
    source_fps: float
    phases: list[_Sequence]
    copies: list[_Sequence]
    csv: StyleCSV | None


def _speech_per_phase(
    samples: np.ndarray,
    sample_rate: int,
    speech: SpeechFeatureConfig,
    sequences: list[Motion],
    source_fps: float,
    source: str,
) -> list[np.ndarray]:
    """Speech features centred on each phase sequence's frames: for phase sequences of a take
    at k * fps (k = source_fps / fps; a take shorter than k frames has fewer than k phases),
    features at k * fps (same FFT size) taken every k-th frame from frame p. `source` names
    the WAV in warnings."""
    k = int(round(source_fps / speech.fps)) if len(sequences) > 1 else 1
    dense = dataclasses.replace(speech, fps=speech.fps * k, n_fft=speech.resolved_n_fft) if k > 1 else speech
    frames = max(p + k * (seq.num_frames - 1) + 1 for p, seq in enumerate(sequences))
    level = recording_level(samples, sample_rate, speech) if speech.relative else None  # at the model rate
    features = speech_features(samples, sample_rate, dense, num_frames=frames, source=source, level=level)
    return [features[p::k][: seq.num_frames] for p, seq in enumerate(sequences)]


def _augmented_copies(
    take: Take, motion: Motion, samples: np.ndarray, rate: int, speech: SpeechFeatureConfig, augment
) -> list[_Sequence]:
    """The take's augmented copies `aug1` .. (aligned motion at its source rate and samples)."""
    copies = []
    for i in range(1, augment.copies + 1):
        aug = draw(augment, take.name, i)
        stretched = Motion(motion.skeleton, motion.fps * float(aug.speed), motion.rotations, motion.positions)
        seq = resample(stretched, speech.fps)
        audio = augment_speech(samples, rate, aug, noise_generator(augment, take.name, i))
        features = _speech_per_phase(audio, rate, speech, [seq], motion.fps, f"{take.wav} (augmented copy {i})")[0]
        copies.append(_Sequence(f"aug{i}", seq, features, 0.0, aug))
    return copies


def _read_takes(
    takes: list[Take],
    config: PipelineConfig,
    speech: SpeechFeatureConfig,
    augment: SpeechAugmentConfig,
    max_mismatch: float,
    bar: tqdm,
) -> tuple[MotionPipeline, list[_LoadedTake]]:
    """Every take read, aligned and at the target rate, with its augmented copies; an unfitted
    pipeline on the first take's skeleton (all takes must share it)."""
    pipeline, loaded = None, []
    for take in takes:
        bar.set_postfix_str(f"reading {take.name}")
        motion = read_bvh(take.bvh)
        check_y_up(motion, str(take.bvh), CorpusError)
        if pipeline is None:
            try:
                pipeline = MotionPipeline(config, motion.skeleton)
            except ConfigError as e:  # the preset does not fit this skeleton
                raise ConfigError(f"{take.bvh}: {e}") from None
        first = pipeline.skeleton
        if motion.skeleton.names != first.names or not np.array_equal(motion.skeleton.parents, first.parents):
            raise CorpusError(
                f"{take.bvh}: its skeleton ({motion.skeleton.num_joints} joints) differs from "
                f"{takes[0].bvh}'s ({first.num_joints} joints); prepare takes of one skeleton together"
            )
        samples, rate = load_wav(take.wav)
        source_fps = motion.fps
        motion, samples, alignment = align(take, motion, samples, rate, max_mismatch)
        sequences = pipeline.to_target_rate(motion)
        offsets = [p / source_fps for p in range(len(sequences))] if len(sequences) > 1 else [0.0]
        features = _speech_per_phase(samples, rate, speech, sequences, source_fps, str(take.wav))
        phases = [_Sequence(f"phase{p}", *row) for p, row in enumerate(zip(sequences, features, offsets))]
        loaded.append(
            _LoadedTake(
                take,
                alignment,
                source_fps,
                phases,
                _augmented_copies(take, motion, samples, rate, speech, augment),
                read_style_csv(take.csv) if take.csv else None,
            )
        )
        bar.update()
    return pipeline, loaded


def _frame_at(seconds: float, offset: float, fps: float, num_frames: int) -> int:
    """The first frame (of a sequence whose frame 0 is at `offset` s) at or after `seconds`."""
    return int(np.clip(np.ceil((seconds - offset) * fps - 1e-6), 0, num_frames))


class _Piece(NamedTuple):
    """Frames [start, stop) of one sequence in one split; start_seconds: the time of frame
    start in the take, end_seconds: of frame stop."""

    split: str
    start: int
    stop: int
    start_seconds: float
    end_seconds: float


def _pieces(timeline, offset: float, fps: float, num_frames: int, splits: Iterable[str]) -> list[_Piece]:
    """The non-empty pieces of the take's timeline [(split, start s, end s)] that are in
    `splits`, in frames of a sequence whose frame 0 is at `offset` seconds."""
    out = []
    for split, start, end in timeline:
        a, b = _frame_at(start, offset, fps, num_frames), _frame_at(end, offset, fps, num_frames)
        if split in splits and b > a:
            out.append(_Piece(split, a, b, offset + a / fps, offset + b / fps))
    return out


def _sequence_pieces(seq: _Sequence, timeline, fps: float, splits: Iterable[str]) -> list[_Piece]:
    """`_pieces` of a sequence at `fps` frames per second of its own time."""
    return _pieces(timeline, seq.offset, fps / seq.time_scale, seq.motion.num_frames, splits)


def _fit(pipeline: MotionPipeline, loaded: list[_LoadedTake], timelines: dict, split: str | None) -> None:
    """Fit the pipeline on the training frames of every phase sequence (it adds mirrored
    copies; augmented copies are left out)."""
    fps = pipeline.config.fps
    training = [
        seq.motion.slice(piece.start, piece.stop)
        for t in loaded
        for seq in t.phases
        for piece in _sequence_pieces(seq, timelines[t.take.name], fps, ["train"])
    ]
    if not training:
        raise CorpusError(f"`split={split}`: leaves no training data; hold out less")
    pipeline.fit(training)


def _variant_arrays(
    pipeline: MotionPipeline, t: _LoadedTake, seq: _Sequence, mirrored: bool, keep: np.ndarray, style: _StyleSetup
) -> dict[str, np.ndarray]:
    """Motion features, speech features and style channels of frames `keep` of one variant."""
    motion = pipeline.mirror(seq.motion) if mirrored else seq.motion
    values = channel_values(
        style.channels,
        pipeline.hip_centric_positions(motion),
        pipeline.config.fps,
        *pipeline.hand_joints,
        pipeline.lateral_axis,
        take=t.take.name,
        time_offset=seq.offset,
        time_scale=seq.time_scale,
        csv_table=t.csv,
        metadata=style.metadata,
        metadata_path=style.metadata_path,
        window_seconds=style.window_seconds,
    )
    return {"motion": pipeline.transform(motion)[keep], "speech": seq.speech[keep], "style": values[keep]}


def _write_arrays(
    tmp: Path, loaded: list[_LoadedTake], pipeline: MotionPipeline, timelines: dict, style: _StyleSetup, bar: tqdm
) -> tuple[list[dict], dict, list[np.ndarray], list[np.ndarray]]:
    """Write every take's variants to tmp/arrays; return the segments, the files' sizes and
    the training frames' speech (phases, not mirrored) and style (phases, mirrored too): the
    augmented copies are left out of both."""
    segments, files, speech_train, style_train = [], {}, [], []
    (tmp / ARRAYS).mkdir()
    for t in loaded:
        bar.set_postfix_str(f"writing {t.take.name}")
        for seq in t.phases + t.copies:
            for mirrored in (False, True) if pipeline.config.mirror else (False,):
                original = seq.name == "phase0" and not mirrored
                splits = ["train", "val", "test"] if original else ["train"]
                pieces = _sequence_pieces(seq, timelines[t.take.name], pipeline.config.fps, splits)
                if not pieces:
                    continue
                keep = np.concatenate([np.arange(piece.start, piece.stop) for piece in pieces])
                arrays = _variant_arrays(pipeline, t, seq, mirrored, keep, style)
                variant = seq.name + ("-mirrored" if mirrored else "")
                file = f"{ARRAYS}/{t.take.name}.{variant}.npz"
                with writing(tmp / file):
                    save_npz(tmp / file, arrays)
                files[file] = {"bytes": (tmp / file).stat().st_size, "frames": len(keep)}
                start = 0
                for piece in pieces:
                    stop = start + piece.stop - piece.start
                    segments.append(
                        Segment(
                            file, t.take.name, variant, piece.split, start, stop, piece.start_seconds, piece.end_seconds
                        ).to_dict()
                    )
                    if piece.split == "train" and seq.augmentation is None:
                        style_train.append(arrays["style"][start:stop])
                        if not mirrored:
                            speech_train.append(arrays["speech"][start:stop])
                    start = stop
        bar.update()
    return segments, files, speech_train, style_train


def _stats(chunks: list[np.ndarray]) -> dict[str, list[float]]:
    """Mean and std per column of the stacked chunks; std 1 for (near-)constant columns."""
    stacked = np.concatenate(chunks).astype(np.float64)
    std = stacked.std(axis=0)
    return {"mean": stacked.mean(axis=0).tolist(), "std": np.where(std > 1e-6, std, 1.0).tolist()}


def _write_json(path: Path, data: dict) -> None:
    with writing(path):
        path.write_text(json.dumps(data, sort_keys=True, indent=1) + "\n")


def _move_into_place(tmp: Path, out_dir: Path) -> None:
    """Rename `tmp` to `out_dir`; an old `out_dir` is deleted once replaced, or put back if
    the rename fails."""
    if not out_dir.exists():
        os.replace(tmp, out_dir)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
    try:
        os.replace(out_dir, old / out_dir.name)
        try:
            os.replace(tmp, out_dir)
        except BaseException:
            os.replace(old / out_dir.name, out_dir)
            raise
    finally:
        shutil.rmtree(old)


@contextmanager
def _staging(out_dir: Path) -> Iterator[Path]:
    """A hidden temporary folder next to `out_dir`, moved to `out_dir` (replacing an old
    corpus there) when the block completes and deleted if it fails or is interrupted."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=out_dir.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o755)
        _move_into_place(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def prepare_corpus(
    data_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    preset: str = "upper-body",
    split: str | None = None,
    max_mismatch_seconds: float = 1.0,
    style: Sequence[str | StyleChannel] = DEFAULT_CHANNELS,
    *,
    fps: float = 20.0,
    speech: SpeechFeatureConfig | None = None,
    augment: SpeechAugmentConfig | None = None,
    metadata: str | os.PathLike | None = None,
    style_window_seconds: float = 4.0,
    percentiles: Sequence[float] = DEFAULT_PERCENTILES,
    progress: bool = True,
) -> Path:
    """Prepare the takes of `data_dir` into a corpus at `out_dir` (returned).

    preset: 'upper-body' or 'full-body'; split: a split spec (`moglow.data.splits`), None for
    the default; max_mismatch_seconds: the largest motion/audio length difference trimmed;
    style: style channel definitions (`moglow.style.channels`); fps: target frame rate;
    speech: speech feature config (its fps must be `fps`); augment: augmented copies of the
    training speech (`moglow.audio.augment`; None: none); metadata: the file of per-take
    constants (default: metadata.json or metadata.csv in data_dir); style_window_seconds:
    the style signals' centred window; percentiles: those saved (0-100).
    """
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    _check_options(max_mismatch_seconds, style_window_seconds, percentiles)
    fps = frame_rate(fps)
    speech = speech or SpeechFeatureConfig.from_settings([], fps)
    augment = augment or SpeechAugmentConfig()
    if abs(speech.fps - fps) > 1e-9 * fps:
        raise ConfigError(f"speech feature config: fps={speech.fps:g} must equal the corpus fps {fps:g}")
    if speech.onset and fps * ONSET_LAG_SECONDS > 1 + 1e-9:
        raise ConfigError(
            f"speech feature config: onset=True at fps={fps:g}: the onset strength looks {ONSET_LAG_SECONDS:g} s back, "
            f"more than a frame, which streaming synthesis does not reproduce; use fps <= {1 / ONSET_LAG_SECONDS:g} "
            "or onset=false"
        )
    config = corpus_preset(preset, fps)
    channels = parse_channels(style)
    with folder_lock(out_dir, "prepare"):
        try:
            return _prepare(
                data_dir,
                out_dir,
                config,
                channels,
                split,
                speech,
                augment,
                metadata,
                preset,
                max_mismatch_seconds,
                style_window_seconds,
                percentiles,
                progress,
            )
        except WriteError as e:
            state = "as it was" if out_dir.exists() else "not created"
            raise WriteError(
                f"{e}. The partial corpus was removed and {out_dir} is {state}: free some space "
                "and run `moglow prepare` again"
            ) from None


def _prepare(
    data_dir: Path,
    out_dir: Path,
    config: PipelineConfig,
    channels: list[StyleChannel],
    split: str | None,
    speech: SpeechFeatureConfig,
    augment: SpeechAugmentConfig,
    metadata,
    preset: str,
    max_mismatch_seconds: float,
    style_window_seconds: float,
    percentiles: Sequence[float],
    progress: bool,
) -> Path:
    """`prepare_corpus` with the destination locked."""
    fps = config.fps
    _check_destination(out_dir)
    takes = find_takes(data_dir)
    ranges = parse_split(split) if split else None
    check_takes(ranges or [], [t.name for t in takes])
    style_setup = _StyleSetup(channels, *_metadata(data_dir, metadata, channels), style_window_seconds, percentiles)

    with (
        _staging(out_dir) as tmp,
        tqdm(total=2 * len(takes), desc=f"prepare {out_dir.name}", unit="step", disable=not progress) as bar,
    ):
        pipeline, loaded = _read_takes(takes, config, speech, augment, max_mismatch_seconds, bar)
        durations = {t.take.name: t.alignment.seconds for t in loaded}
        timelines = take_timelines(durations, default_split(durations) if ranges is None else ranges)
        _fit(pipeline, loaded, timelines, split)
        segments, files, speech_train, style_train = _write_arrays(tmp, loaded, pipeline, timelines, style_setup, bar)
        _write_json(tmp / PIPELINE, pipeline.to_dict())
        style_names = [c.name for c in channels]
        manifest = {
            "format_version": FORMAT_VERSION,
            "fps": fps,
            "source": {"preset": preset, "split": split, "max_mismatch_seconds": max_mismatch_seconds},
            "takes": {t.take.name: _take_entry(t, timelines[t.take.name]) for t in loaded},
            "segments": segments,
            "files": files,
            "features": {"motion": pipeline.feature_names, "speech": speech.feature_names, "style": style_names},
            "speech": speech.to_dict(),
            "augment": augment.to_dict(),
            "style": {
                "channels": [c.to_dict() for c in channels],
                "window_seconds": style_window_seconds,
                "percentiles": style_percentiles(style_train, style_names, percentiles),
            },
            "normalisation": {
                "motion": "standardised in the arrays by pipeline.json's feature_mean and feature_std",
                "speech": _stats(speech_train),
                "style": _stats(style_train),
            },
        }
        _write_json(tmp / MANIFEST, manifest)  # last: a folder without it is not a corpus
    return out_dir


def _take_entry(t: _LoadedTake, timeline: list) -> dict:
    return {
        "bvh": t.take.bvh.name,
        "wav": t.take.wav.name,
        "source_fps": t.source_fps,
        "frames": int(t.phases[0].motion.num_frames),
        "phases": len(t.phases),
        "augmented": {seq.name: seq.augmentation.to_dict() for seq in t.copies},
        "duration_seconds": t.alignment.seconds,
        "motion_seconds": t.alignment.motion_seconds,
        "audio_seconds": t.alignment.audio_seconds,
        "splits": [list(piece) for piece in timeline],
    }
