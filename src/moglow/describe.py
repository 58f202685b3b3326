"""`moglow inspect`: say what a BVH, WAV or checkpoint file holds, or a folder: a corpus, a
training run, a synthesis output or a folder of takes."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

from moglow.errors import MoglowError
from moglow.formats.jsonfile import read_json_object


def describe_path(path: Path) -> str:
    """A human-readable summary of `path`, chosen by what it is."""
    path = Path(path)
    if not path.exists():
        raise MoglowError(f"{path}: no such file or folder")
    if path.is_dir():
        return describe_folder(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from moglow.motion.bvh import read_bvh
        from moglow.motion.describe import describe_motion

        return describe_motion(read_bvh(path), source=path)
    if suffix in (".wav", ".flac", ".aif", ".aiff", ".mp3", ".m4a"):  # the last two get how to convert them
        from moglow.audio.describe import describe_wav

        return describe_wav(path)
    if suffix in (".pt", ".ckpt", ".pth"):
        from moglow.synthesis.checkpoint import describe_checkpoint

        return describe_checkpoint(path)
    raise MoglowError(
        f"{path}: cannot inspect a '{suffix}' file; give a .bvh, .wav or .pt checkpoint, or a corpus, "
        "training run, synthesis output or takes folder"
    )


def describe_folder(folder: Path) -> str:
    """A corpus, training run, synthesis output or folder of takes, described; MoglowError saying
    what the folder is otherwise."""
    from moglow.data.manifest import folder_kind, listing, not_a_corpus

    try:
        kind = folder_kind(folder)
    except OSError as e:
        raise MoglowError(f"{folder}: cannot be read ({e.strerror}); check its permissions") from None
    if kind == "corpus":
        from moglow.data.describe import describe_corpus

        return describe_corpus(folder)
    if kind == "run":
        return describe_run(folder)
    if kind == "synthesis":
        return describe_synthesis(folder)
    if kind == "takes":
        return describe_takes(folder)
    if kind == "other":
        held = listing(folder, [p.name for p in folder.iterdir()])
        raise MoglowError(
            f"{folder} is not a moglow corpus (no manifest.json), training run (config.json), synthesis output "
            f"(settings.json) or folder of BVH/WAV takes; it holds {held}; give one of those folders, or a .bvh, "
            ".wav or .pt file"
        )
    raise not_a_corpus(folder)  # empty, or an interrupted preparation


def _read_json(path: Path) -> dict:
    return read_json_object(path, "the folder is damaged")


def describe_run(run: Path) -> str:
    """A training run folder of `moglow train`: its config, checkpoints, resume state, log and samples."""
    from moglow.errors import CheckpointError
    from moglow.formats.checkpoint import read_checkpoint_dict
    from moglow.formats.layout import RUN_CHECKPOINTS, RUN_CONFIG
    from moglow.model.config import renamed

    config = _read_json(run / RUN_CONFIG) if (run / RUN_CONFIG).is_file() else {}
    t, m = config.get("train", {}), config.get("model", {})
    kind = t.get("model", "moglow")
    lines = [
        f"{run}: moglow training run, preset {t.get('preset', '?')}, style "
        f"{', '.join(t.get('style', [])) or 'none (speech only)'}" + (f", baseline {kind}" if kind != "moglow" else "")
    ]
    if config:
        network = (
            f"model K={m.get('num_steps', '?')}, {str(m.get('conditioner', '?')).upper()} "
            f"{renamed(m).get('conditioner_layers', '?')} x {m.get('hidden', '?')}"
            if kind == "moglow"
            else f"model {kind} baseline, {m.get('hidden', '?')} units, smoothing {m.get('smoothing', '?')}"
        )
        lines.append(
            f"  {RUN_CONFIG}: corpus {config.get('corpus', '?')}; max_steps {t.get('max_steps', '?')}, batch "
            f"{t.get('batch_size', '?')} x {t.get('window_frames', '?')} frames; {network}"
        )
    best, last, resume = (run / name for name in RUN_CHECKPOINTS)
    steps = {}
    for path in (best, last):
        if path.is_file():
            try:
                d = read_checkpoint_dict(path)
                steps[path] = d["step"]
                metrics = ", ".join(f"{k} {v:.4f}" for k, v in d["metrics"].items())
                lines.append(f"  {path.name}: step {d['step']}" + (f", {metrics}" if metrics else ""))
            except CheckpointError as e:
                lines.append(f"  {path.name}: unreadable: {e}")
    stopped = _early_stop(t, steps.get(best), steps.get(last))
    if resume.is_file() and stopped:
        lines.append(
            f"  {resume.name}: {stopped}; to train longer: `moglow train CORPUS --out {run} --resume "
            "--set patience=0` (or a larger patience)"
        )
    elif resume.is_file():
        lines.append(
            f"  {resume.name}: continue with `moglow train CORPUS --out {run} --resume` "
            "(e.g. --set max_steps=N to train longer)"
        )
    elif not best.is_file():
        lines.append(
            f"  no checkpoint yet: if the run has stopped, start it again with `moglow train CORPUS --out {run}`"
        )
    lines += _log_summary(run / "logs" / "metrics.csv")
    samples = sorted((run / "samples").glob("*.bvh"))
    if samples:
        lines.append(
            f"  samples/: {len(samples)} development sample{'s' * (len(samples) != 1)} (BVH), the last "
            f"{samples[-1].name}"
        )
    if best.is_file():
        lines.append(f"  use: `moglow inspect {best}`, `moglow synthesize {best} SPEECH.wav --out DIR`")
    return "\n".join(lines)


def _early_stop(train: dict, best_step, last_step) -> str:
    """'stopped early at step S ...' if last.pt ended the run before max_steps because `patience`
    validations had not improved on best.pt (as RunMonitor stops), else ''."""
    patience, val_every, max_steps = (train.get(k) for k in ("patience", "val_every", "max_steps"))
    numbers = (patience, val_every, max_steps, best_step, last_step)
    if not all(isinstance(v, int) for v in numbers) or not patience or last_step >= max_steps:
        return ""
    if last_step - best_step < patience * val_every:
        return ""
    score = "NLL" if train.get("model", "moglow") == "moglow" else "MSE"
    return (
        f"stopped early at step {last_step}: the validation {score} has not improved since step {best_step} "
        f"(patience {patience})"
    )


def _log_summary(path: Path) -> list[str]:
    """The line about a run's metrics.csv: its step range and last validation NLL."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        steps = [int(r["step"]) + 1 for r in rows if r.get("loss")]  # the file counts from 0
        val = [(int(r["step"]) + 1, float(r["val/nll_frame"])) for r in rows if r.get("val/nll_frame")]
        mse = [(int(r["step"]) + 1, float(r["val/mse"])) for r in rows if r.get("val/mse")]  # baselines
    except OSError:
        return []
    except (KeyError, ValueError, csv.Error) as e:
        return [f"  logs/{path.name}: unreadable ({e!r})"]
    if not steps:
        return [f"  logs/{path.name}: no steps logged"]
    last = f", validation NLL {val[-1][1]:.4f} nats/frame at step {val[-1][0]}" if val else ""
    if mse:
        last = f", validation MSE {mse[-1][1]:.4f} per standardised channel at step {mse[-1][0]}"
    return [f"  logs/{path.name}: loss logged at steps {min(steps)}-{max(steps)}{last}"]


def describe_synthesis(folder: Path) -> str:
    """A synthesis output folder of `moglow synthesize`: its samples and the settings they were made with."""
    from moglow.formats.layout import SYNTHESIS_SETTINGS, sample_files

    s = _read_json(folder / SYNTHESIS_SETTINGS)
    samples = [p.name for p in sample_files(folder)]
    shown = ", ".join(samples) if len(samples) <= 4 else f"{samples[0]} ... {samples[-1]}"
    duration = s.get("duration_seconds")
    lines = [
        f"{folder}: moglow synthesis output, {len(samples)} sample{'s' * (len(samples) != 1)} ({shown})"
        + (f", {duration:.1f} s at {_g(s.get('fps'))} fps" if isinstance(duration, (int, float)) else "")
    ]
    lines.append(
        f"  checkpoint {s.get('checkpoint', '?')} (step {s.get('checkpoint_step', '?')}); speech {s.get('speech', '?')}"
    )
    seeds = ", ".join(str(seed) for seed in s.get("sample_seeds", [])) or str(s.get("seed", "?"))
    style = [f"{k}={v}" for k, v in s.get("style", {}).items()]
    style += [f"{k}={v} (default)" for k, v in s.get("style_defaults", {}).items()]
    lines.append(
        f"  seeds {seeds}; temperature {_g(s.get('temperature'))}"
        + (f" (prior scale {_g(s['sampling_scale'])} at temperature 1)" if s.get("sampling_scale", 1) != 1 else "")
        + f"; style {', '.join(style) or 'none'}"
        + (f"; root {s['root']}" if s.get("root") else "")
    )
    if samples:
        first = folder / samples[0]
        lines.append(
            f"  use: `moglow inspect {first}`, `moglow render {first} --wav {s.get('speech', 'SPEECH.wav')} "
            "--out CLIP.mp4`"
        )
    return "\n".join(lines)


def _g(value) -> str:
    """A number of settings.json in %g form ('?' if it is not one)."""
    return f"{value:g}" if isinstance(value, (int, float)) else "?"


def describe_takes(folder: Path) -> str:
    """A folder of BVH and WAV files: the takes `moglow prepare` would pair and the files it would skip."""
    from moglow.data.takes import find_takes, media_files
    from moglow.errors import CorpusError

    bvhs, wavs = media_files(folder)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the unpaired files are listed below
            takes = find_takes(folder)
    except CorpusError:
        takes = []
    paired = {p for t in takes for p in (t.bvh, t.wav)}
    unpaired = [p for p in bvhs + wavs if p not in paired]
    where = ", in motion/ and audio/" if (folder / "motion").is_dir() or (folder / "audio").is_dir() else ""
    lines = [
        f"{folder}: a folder of takes, not yet a corpus: {len(takes)} take{'s' * (len(takes) != 1)} "
        f"({len(bvhs)} BVH and {len(wavs)} WAV files{where})"
    ]
    for t in takes:
        style = f" + {t.csv.relative_to(folder)} (style CSV)" if t.csv else ""
        lines.append(f"    {t.name}  {t.bvh.relative_to(folder)} + {t.wav.relative_to(folder)}{style}")
    if unpaired:
        lines.append(f"  unpaired, skipped by prepare: {', '.join(str(p.relative_to(folder)) for p in unpaired)}")
    if takes:
        lines.append(f"  make a corpus: `moglow prepare {folder} --out CORPUS`")
    else:
        lines.append("  no take: a take is NAME.bvh with NAME.wav, in one folder or in motion/ and audio/ subfolders")
    return "\n".join(lines)
