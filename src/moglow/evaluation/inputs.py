"""The takes `moglow evaluate` reads: groups of BVH files, their speech, and their checks.

A group is a folder of BVH files (one system, or one system at one requested style level) or
one BVH file; a synthesis output folder brings its settings.json (speech, requested style).
The speech of a take: with `speech` (a WAV file or a folder), the WAV named like the take
(`<stem>.wav`), else the folder's only WAV, else the file itself; without it, the speech
that settings.json names, else the WAV beside the BVH with its stem. Every check runs before
anything is computed or written: a take of another skeleton than the reference, a take below
the evaluation frame rate, a folder without BVH, speech shorter than its motion, are
MoglowErrors naming the file and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from moglow.audio import load_wav
from moglow.data.takes import media_files
from moglow.errors import AudioError, ConfigError
from moglow.formats.jsonfile import read_json_object
from moglow.formats.layout import SYNTHESIS_SETTINGS
from moglow.motion.bvh import read_bvh
from moglow.motion.skeleton import Motion

SPEECH_SLACK_FRAMES = 1.5  # speech may end this many motion frames before the motion


@dataclass
class Take:
    """One BVH take: its file, Motion and speech WAV (or None)."""

    path: Path
    motion: Motion
    speech: Path | None = None


@dataclass
class Group:
    """Takes evaluated together: `name` (the folder's, unique in a report), `path`, `takes`,
    and the synthesis `settings` (settings.json) or {}."""

    name: str
    path: Path
    takes: list[Take]
    settings: dict = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return sum(t.motion.num_frames for t in self.takes)

    @property
    def seconds(self) -> float:
        return sum(t.motion.duration for t in self.takes)


def _bvh_files(path: Path, role: str) -> list[Path]:
    if path.exists() and not path.is_dir():  # a device or pipe too: read_bvh says what it is
        if path.suffix.lower() != ".bvh":
            raise ConfigError(f"{role} {path}: not a BVH file; give BVH files or folders of them")
        return [path]
    if not path.is_dir():
        raise ConfigError(f"{role} {path}: no such file or folder; check the path")
    bvhs = media_files(path)[0]
    if not bvhs:
        raise ConfigError(
            f"{role} {path}: the folder holds no BVH file; give a folder of BVH takes "
            "(e.g. a `moglow synthesize` output) or the BVH files themselves"
        )
    return bvhs


def _settings(folder: Path) -> dict:
    path = folder / SYNTHESIS_SETTINGS
    if not path.is_file():
        return {}
    return read_json_object(path, "restore it or remove it from the folder", ConfigError)


def _named_speech(folder: Path, settings: dict) -> Path | None:
    """The speech file settings.json of `folder` names (absolute, or relative to the folder, as
    older versions wrote it relative to where synthesize ran); None if it names none. AudioError
    if the file it names is missing, so beat consistency is never dropped without a word."""
    named = settings.get("speech")
    if not isinstance(named, str) or named == "audio samples":
        return None
    for candidate in (Path(named), folder / named):
        if candidate.is_file():
            return candidate
    raise AudioError(
        f"{folder / SYNTHESIS_SETTINGS}: names the speech {named}, which is not there (from {Path.cwd()} or "
        f"{folder}); give the takes' speech as `speech` (a WAV file or a folder of them)"
    )


def _speech_for(bvh: Path, speech: Path | None, settings: dict) -> Path | None:
    if speech is None:
        named = _named_speech(bvh.parent, settings)
        if named is not None:
            return named
        return bvh.with_suffix(".wav") if bvh.with_suffix(".wav").is_file() else None
    if speech.exists() and not speech.is_dir():  # a device or pipe too: load_wav says what it is
        return speech
    if not speech.is_dir():
        raise AudioError(f"`speech={speech}`: no such file or folder; check the path")
    if (speech / f"{bvh.stem}.wav").is_file():
        return speech / f"{bvh.stem}.wav"
    named = settings.get("speech")
    if isinstance(named, str) and (speech / Path(named).name).is_file():
        return speech / Path(named).name
    wavs = media_files(speech)[1]
    if len(wavs) == 1:
        return wavs[0]
    raise AudioError(
        f"`speech={speech}`: no {bvh.stem}.wav for {bvh} among {len(wavs)} WAV files; name the "
        "take's speech like its BVH, or give its WAV file as `speech`"
    )


def load_group(path: str | Path, role: str, speech: Path | None = None) -> Group:
    """The takes of a folder or BVH file (`role` names the option in messages)."""
    path = Path(path)
    settings = _settings(path) if path.is_dir() else {}
    takes = [Take(bvh, read_bvh(bvh), _speech_for(bvh, speech, settings)) for bvh in _bvh_files(path, role)]
    name = path.name if path.is_dir() else path.stem
    return Group(name, path, takes, settings)


def unique_names(groups: list[Group]) -> None:
    """Rename groups whose folder names repeat to parent/name (then to their full path)."""
    for pick in (lambda g: f"{g.path.parent.name}/{g.path.name}", lambda g: str(g.path)):
        names = [g.name for g in groups]
        for g in groups:
            if names.count(g.name) > 1:
                g.name = pick(g)


def check_takes(groups: list[Group], reference: list[Group], fps: float) -> None:
    """ConfigError/AudioError naming the file: another skeleton than the first reference take,
    a frame rate below `fps`, speech shorter than the motion."""
    first = reference[0].takes[0]
    names, parents = first.motion.skeleton.names, np.asarray(first.motion.skeleton.parents)
    for group in reference + groups:
        for take in group.takes:
            skeleton = take.motion.skeleton
            if skeleton.names != names or not np.array_equal(np.asarray(skeleton.parents), parents):
                raise ConfigError(
                    f"{take.path}: its skeleton ({skeleton.num_joints} joints: {', '.join(skeleton.names[:3])}, ...) is not "
                    f"the reference's ({first.path}: {len(names)} joints: {', '.join(names[:3])}, ...); compare takes of "
                    "one skeleton (moglow convert's `joints` keeps a joint selection)"
                )
            if take.motion.fps < fps * (1 - 1e-6):
                raise ConfigError(
                    f"{take.path}: at {take.motion.fps:g} fps, below the evaluation rate of {fps:g} fps (upsampling would "
                    f"invent motion); evaluate at `fps={take.motion.fps:g}` or give takes at {fps:g} fps or more"
                )
            if take.speech is not None:
                samples, rate = load_wav(take.speech)
                slack = SPEECH_SLACK_FRAMES / take.motion.fps
                if len(samples) / rate < take.motion.duration - slack:
                    raise AudioError(
                        f"{take.speech}: {len(samples) / rate:.2f} s of speech for {take.motion.duration:.2f} s of motion in "
                        f"{take.path}; give the take's whole speech (`speech`), or cut the BVH to the speech"
                    )
