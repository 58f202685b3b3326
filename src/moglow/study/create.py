"""`moglow study create`: the stimuli of a rating study and its manifest.

Every system's takes are matched to the speech WAVs by name (a BVH named like the WAV, or the
samples of a `moglow synthesize` folder whose settings.json names the WAV), cut into the same
clip_seconds segments of the speech shared by all systems, and rendered with the speech
(`moglow.render.render_video`, front view, no labels, every figure at one scale: the camera
at the distance that frames the widest take). Extra conditions:
- MM (`mismatched=SYSTEM`): that system's motion of each segment with the speech of another
  segment (mismatched speech);
- bottom lines, `NAME=CHECKPOINT.pt` (the paper's: the system's output from an early stage of
  training, synthesised for each speech and cut like the others; condition BL-NAME) or
  `frozen` (the first system's pose at the segment's start held still; condition BL-frozen)
  or `jittered` (the first system's take with fresh random joint rotations every frame,
  JITTER_RADIANS; BL-jittered), each on `bottom_line_count` segments.
Practice videos (`training`) are stimuli of their own, never rated ones: the systems' takes of
practice segments held out of the rated segments (those left over by `max_segments` first),
ceil(training / systems) segments, one video per (segment, system).
Rendering resumes: the stimuli are made in STUDY_DIR.partial/ (each video written atomically,
kept across runs of the same command), which becomes STUDY_DIR when complete.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import soundfile as sf
from tqdm import tqdm

from moglow.audio import load_wav
from moglow.errors import ConfigError
from moglow.formats.atomic import write_json
from moglow.formats.jsonfile import read_json, read_json_object
from moglow.formats.layout import SYNTHESIS_SETTINGS
from moglow.motion.bvh import read_bvh
from moglow.motion.rotations import expmap_to_quat, quat_multiply
from moglow.motion.skeleton import Motion
from moglow.render.video import framing_distance, render_video
from moglow.study.manifest import FORMAT_VERSION, MANIFEST, question
from moglow.synthesis.output import check_output_dir

JITTER_RADIANS = 0.1  # the jittered bottom line: per-frame noise, about 6 degrees per axis
SLACK_SECONDS = 0.05  # a last segment may end this much after the takes (frame rounding: 9.983 s takes give 2 x 5 s)


def speech_keyed_takes(takes_dir: Path) -> dict[str, Path]:
    """{speech file stem: BVH} of a system's takes folder (searched recursively; the first
    take, by path, of each speech)."""
    if not takes_dir.is_dir():
        raise ConfigError(f"`systems` ...={takes_dir}: no such folder; give a folder of BVH takes")
    takes: dict[str, Path] = {}
    for bvh in sorted(takes_dir.rglob("*.bvh")):
        settings = bvh.parent / SYNTHESIS_SETTINGS
        key = bvh.stem
        if settings.is_file():
            speech = read_json_object(
                settings, "give `moglow synthesize` output folders or BVH takes named like the WAVs", ConfigError
            ).get("speech")
            if not isinstance(speech, str):
                raise ConfigError(f"{settings}: no `speech` naming the WAV these samples were made for")
            key = Path(speech).stem
        takes.setdefault(key, bvh)
    return takes


def parse_systems(items: list[str]) -> dict[str, Path]:
    """{name: takes folder} from NAME=TAKES_DIR items."""
    systems: dict[str, Path] = {}
    for item in items:
        name, sep, folder = item.partition("=")
        if not sep or not name.strip() or not folder.strip() or name.strip() in systems:
            raise ConfigError(f"`systems={item}`: give NAME=TAKES_DIR, each name once (e.g. MG=samples/MG)")
        systems[name.strip()] = Path(folder.strip())
    return systems


def _segments(wavs: dict[str, Path], motions: dict[str, dict[str, Motion]], clip_seconds: float) -> list[dict]:
    """Consecutive clip_seconds segments of every speech, within every system's take of it
    (up to SLACK_SECONDS after its end)."""
    segments = []
    for key, wav in wavs.items():
        info = sf.info(str(wav))
        seconds = min([info.frames / info.samplerate] + [takes[key].duration for takes in motions.values()])
        for k in range(int((seconds + SLACK_SECONDS) // clip_seconds)):
            segments.append(
                {
                    "id": f"s{len(segments):02d}",
                    "speech": wav.name,
                    "start_seconds": k * clip_seconds,
                    "end_seconds": (k + 1) * clip_seconds,
                }
            )
    return segments


def _hold_out_practice(
    segments: list[dict], max_segments: int | None, count: int, rng: np.random.Generator
) -> tuple[list[dict], list[dict]]:
    """(rated segments, practice segments): at most `max_segments` rated (drawn with `rng`),
    `count` practice segments outside them, from those left over first, then taken out of the
    rated ones (the practice segments are never rated)."""
    rated = list(range(len(segments)))
    if max_segments is not None and max_segments < len(segments):
        rated = sorted(int(i) for i in rng.choice(len(segments), max_segments, replace=False))
    spare = [i for i in range(len(segments)) if i not in rated]
    practice = sorted(int(i) for i in rng.choice(spare, min(count, len(spare)), replace=False)) if count else []
    if len(practice) < count:
        taken = rng.choice(rated, min(count - len(practice), len(rated)), replace=False)
        practice = sorted(practice + [int(i) for i in taken])
        rated = [i for i in rated if i not in practice]
    return [segments[i] for i in rated], [segments[i] for i in practice]


def _cut(motion: Motion, segment: dict) -> Motion:
    return motion.slice(round(segment["start_seconds"] * motion.fps), round(segment["end_seconds"] * motion.fps))


def _frozen(motion: Motion) -> Motion:
    hold = np.zeros(motion.num_frames, dtype=np.int64)
    return Motion(motion.skeleton, motion.fps, motion.rotations[hold], motion.positions[hold])


def _jittered(motion: Motion, rng: np.random.Generator) -> Motion:
    """`motion` with every joint rotated by a fresh random rotation each frame (JITTER_RADIANS
    standard deviation per axis)."""
    noise = expmap_to_quat(rng.normal(0.0, JITTER_RADIANS, motion.rotations.shape[:2] + (3,)))
    return Motion(motion.skeleton, motion.fps, quat_multiply(motion.rotations, noise), motion.positions)


def _check_bottom_line(spec: str) -> None:
    """ConfigError unless `spec` is frozen, jittered or NAME=CHECKPOINT.pt naming a file."""
    name, sep, checkpoint = spec.partition("=")
    if spec not in ("frozen", "jittered") and not (sep and name and checkpoint.endswith(".pt")):
        raise ConfigError(
            f"`bottom_lines={spec}`: give NAME=EARLY_CHECKPOINT.pt (e.g. MG=run/step_000500.pt), frozen or jittered"
        )
    if sep and not Path(checkpoint).is_file():
        raise ConfigError(
            f"`bottom_lines={spec}`: no such checkpoint; give an early checkpoint of a run, e.g. run/step_000500.pt"
        )


def _early_takes(checkpoint: Path, wavs: dict[str, Path], seed: int) -> dict[str, Motion]:
    """{speech stem: motion} of a checkpoint, one sample per speech WAV."""
    from moglow.synthesis import Synthesizer

    synthesizer = Synthesizer(checkpoint)
    return {key: synthesizer.synthesize(wav, samples=1, seed=seed)[0] for key, wav in wavs.items()}


def create_study(
    study_dir: str | Path,
    systems: dict[str, Path],
    speech_dir: str | Path,
    question_name: str = "human-likeness",
    bottom_lines: list[str] = (),
    bottom_line_count: int = 2,
    mismatched: str | None = None,
    clip_seconds: float = 10.0,
    max_segments: int | None = None,
    training: int = 2,
    seed: int = 0,
    size: tuple[int, int] = (320, 400),
) -> Path:
    """Make the study in `study_dir` (new or empty); returns its study.json. systems: {name:
    takes folder}; speech_dir: the WAVs the takes were made for; max_segments: at most this
    many segments (chosen with `seed`); training: practice videos shown first (stimuli of their
    own, from segments held out of the rated ones; not analysed)."""
    study_dir, speech_dir = check_output_dir(study_dir), Path(speech_dir)
    wording = question(question_name)
    if not systems:
        raise ConfigError("`systems`: give at least one NAME=TAKES_DIR")
    if clip_seconds <= 0:
        raise ConfigError(f"`clip_seconds={clip_seconds:g}`: give a positive number of seconds, e.g. 10")
    if mismatched is not None and mismatched not in systems:
        raise ConfigError(f"`mismatched={mismatched}`: not one of the `systems` ({', '.join(systems)})")
    reserved = [n for n in systems if n == "MM" or n.startswith("BL-")]
    if reserved:
        raise ConfigError(
            f"`systems={reserved[0]}=...`: MM and BL-* name the conditions moglow adds; rename the system"
        )
    if bottom_line_count < 1 or (max_segments is not None and max_segments < 1) or training < 0:
        raise ConfigError(
            f"`bottom_line_count={bottom_line_count}`, `max_segments={max_segments}`, `training={training}`: "
            "give at least 1 for the first two and 0 or more practice videos"
        )
    for spec in bottom_lines:
        _check_bottom_line(spec)
    wavs = {p.stem: p for p in sorted(speech_dir.glob("*.wav"))}
    takes = {name: speech_keyed_takes(folder) for name, folder in systems.items()}
    shared = [key for key in wavs if all(key in t for t in takes.values())]
    if not shared:
        raise ConfigError(
            f"`speech_dir={speech_dir}`: none of its WAVs has a take in every system's folder; name the takes "
            "like the WAVs or give `moglow synthesize` output folders of these WAVs"
        )
    wavs = {key: wavs[key] for key in shared}
    motions = {name: {key: read_bvh(t[key]) for key in shared} for name, t in takes.items()}
    segments = _segments(wavs, motions, clip_seconds)
    if not segments:
        raise ConfigError(f"`clip_seconds={clip_seconds:g}`: longer than the shared takes; give a shorter clip length")
    rng = np.random.default_rng(seed)
    rated, practice_segments = _hold_out_practice(segments, max_segments, -(-training // len(systems)), rng)
    if len(rated) < 1 + (mismatched is not None):
        raise ConfigError(
            f"`training={training}`: the practice videos need {len(practice_segments)} segment(s) of their own, "
            f"leaving {len(rated)} of the {len(segments)} to rate{' (MM needs two)' if mismatched else ''}; "
            "give fewer practice videos, a shorter `clip_seconds` or more speech"
        )
    segments = rated
    if mismatched is not None and len(segments) < 2:
        raise ConfigError("`mismatched`: needs at least two segments to swap their speech; give more or longer speech")
    request = {
        "systems": {n: str(f) for n, f in systems.items()},
        "speech": str(speech_dir),
        "question": question_name,
        "bottom_lines": list(bottom_lines),
        "bottom_line_count": bottom_line_count,
        "mismatched": mismatched,
        "clip_seconds": clip_seconds,
        "segments": segments,
        "practice_segments": practice_segments,
        "training": training,
        "seed": seed,
        "size": list(size),
    }
    staging = study_dir.with_name(f"{study_dir.name}.partial")
    if (staging / "request.json").is_file() and read_json(
        staging / "request.json", ConfigError, f"remove {staging} and run the command again"
    ) != request:
        raise ConfigError(
            f"{staging}: holds an unfinished study made with other options; remove it or repeat that command"
        )
    (staging / "stimuli").mkdir(parents=True, exist_ok=True)
    (staging / "speech").mkdir(exist_ok=True)
    write_json(staging / "request.json", request)

    plan = []  # (condition, segment, motion, speech segment, bottom line, note)
    for seg in segments + practice_segments:
        wav = staging / "speech" / f"{seg['id']}.wav"
        if not wav.is_file():
            samples, rate = load_wav(wavs[Path(seg["speech"]).stem])
            sf.write(wav, samples[round(seg["start_seconds"] * rate) : round(seg["end_seconds"] * rate)], rate)
    for seg in segments:
        for name in systems:
            plan.append((name, seg, _cut(motions[name][Path(seg["speech"]).stem], seg), seg, False, "takes"))
    if mismatched is not None:
        for k, seg in enumerate(segments):
            other = segments[(k + max(1, len(segments) // 2)) % len(segments)]
            plan.append(
                (
                    "MM",
                    seg,
                    _cut(motions[mismatched][Path(seg["speech"]).stem], seg),
                    other,
                    False,
                    f"{mismatched}'s motion of {seg['id']} with the speech of {other['id']}",
                )
            )
    first = next(iter(systems))
    for spec in bottom_lines:
        picked = [
            segments[i] for i in sorted(rng.choice(len(segments), min(bottom_line_count, len(segments)), replace=False))
        ]
        name, sep, checkpoint = spec.partition("=")
        if spec == "frozen":
            condition, note = "BL-frozen", f"{first}'s pose at the segment's start held still"
            source = {seg["id"]: _frozen(_cut(motions[first][Path(seg["speech"]).stem], seg)) for seg in picked}
        elif spec == "jittered":
            condition, note = "BL-jittered", f"{first}'s take, each joint jittered by {JITTER_RADIANS} rad every frame"
            source = {seg["id"]: _jittered(_cut(motions[first][Path(seg["speech"]).stem], seg), rng) for seg in picked}
        else:
            condition, note = f"BL-{name}", f"an early checkpoint of {name}: {checkpoint}"
            early = _early_takes(
                Path(checkpoint), {Path(s["speech"]).stem: wavs[Path(s["speech"]).stem] for s in picked}, seed
            )
            source = {seg["id"]: _cut(early[Path(seg["speech"]).stem], seg) for seg in picked}
        plan += [(condition, seg, source[seg["id"]], seg, True, note) for seg in picked]

    ids = [f"v{k:03d}" for k in rng.permutation(len(plan))]
    names = list(systems)
    practice_plan = [  # one video per (practice segment, system), shown in a shuffled order
        (names[k % len(names)], seg, _cut(motions[names[k % len(names)]][Path(seg["speech"]).stem], seg), seg, False)
        for k, seg in ((k, practice_segments[k // len(names)]) for k in range(training))
    ]
    practice_ids = [f"p{k:02d}" for k in range(len(practice_plan))]
    training_order = [practice_ids[k] for k in rng.permutation(len(practice_plan))]
    plan += [(c, seg, m, sp, b, "practice only: not rated, not analysed") for c, seg, m, sp, b in practice_plan]
    ids += practice_ids
    distance = framing_distance([p[2] for p in plan], size=size)  # one camera distance: every figure at one scale
    stimuli, practice = [], []
    for sid, (condition, seg, motion, speech, bottom_line, note) in tqdm(
        list(zip(ids, plan)), desc="study stimuli", disable=None
    ):
        video = staging / "stimuli" / f"{sid}.mp4"
        if not video.is_file():
            render_video(
                [motion],
                video,
                wav=staging / "speech" / f"{speech['id']}.wav",
                size=size,
                progress=False,
                min_distance=distance,
            )
        (practice if sid in practice_ids else stimuli).append(
            {
                "id": sid,
                "condition": condition,
                "segment": seg["id"],
                "speech_segment": speech["id"],
                "video": f"stimuli/{sid}.mp4",
                "bottom_line": bottom_line,
                "source": note,
            }
        )
    stimuli.sort(key=lambda s: s["id"])
    conditions = (
        list(systems) + (["MM"] if mismatched else []) + sorted({s["condition"] for s in stimuli if s["bottom_line"]})
    )
    manifest = {
        "format_version": FORMAT_VERSION,
        "question": wording,
        "conditions": conditions,
        "bottom_line_conditions": sorted({s["condition"] for s in stimuli if s["bottom_line"]}),
        "segments": segments,
        "stimuli": stimuli,
        "practice_segments": practice_segments,
        "practice": practice,
        "training": training_order,
        "clip_seconds": clip_seconds,
        "seed": seed,
        "systems": request["systems"],
        "speech": str(speech_dir),
    }
    write_json(staging / MANIFEST, manifest)
    (staging / "request.json").unlink()
    if study_dir.is_dir():
        study_dir.rmdir()
    shutil.move(staging, study_dir)
    return study_dir / MANIFEST
