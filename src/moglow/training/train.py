"""`moglow train`: fit a MoGlow on a prepared corpus; the run folder holds everything.

Run folder: config.json (the final train and model configs; the corpus and its fingerprint, which
--resume checks), best.pt (lowest validation NLL) and last.pt (moglow checkpoints, see
`checkpoint.py`), resume.pt (the full training state), logs/metrics.csv (and logs/tensorboard
when tensorboard is installed), samples/*.bvh; docs/training.md describes them. A folder holding
only what a run writes before its first checkpoint (config.json, logs) is a start that failed:
a new run starts there again, replacing it.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import shutil
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from lightning.pytorch.accelerators import MPSAccelerator
from lightning.pytorch.loggers import TensorBoardLogger
from lightning.pytorch.utilities.exceptions import MisconfigurationException
from torch.utils.data import Subset, default_collate

from moglow.audio import SpeechFeatureConfig
from moglow.data.corpus import Corpus
from moglow.data.fingerprint import corpus_fingerprint
from moglow.data.manifest import PIPELINE
from moglow.data.windows import OrderedWindowDataset, WindowDataset
from moglow.errors import CheckpointError, ConfigError, CorpusError, MoglowError, WriteError
from moglow.folderlock import folder_lock, secondary_rank
from moglow.formats.atomic import write_json
from moglow.formats.jsonfile import read_json_object
from moglow.formats.layout import BEST, LAST, LOGS, METRICS, RESUME, RUN_FILES
from moglow.formats.layout import RUN_CONFIG as CONFIG
from moglow.limits import cpu_count, fits_in_memory, memory_bytes
from moglow.model.config import MoGlowConfig
from moglow.model.moglow import MoGlow
from moglow.model.size import MAX_LAYERS, TRAIN_BYTES_PER_PARAMETER, min_parameters, sizes
from moglow.safenames import safe_stem
from moglow.training import baselines
from moglow.training.callbacks import RunMonitor, StepProgressBar
from moglow.training.config import TrainConfig
from moglow.training.csvlog import COLUMNS, RunCSVLogger
from moglow.training.module import EpochIndexed, MoGlowModule
from moglow.training.motion_check import LEVELS, MotionCheck
from moglow.training.overrides import apply_overrides, parse_style
from moglow.training.precision import check_precision, resolve_precision
from moglow.training.presets import preset_config
from moglow.training.resume import SafeCheckpointIO, load_resume_state

DEFAULT_PRESET = "cpu-small"
FINGERPRINT = "corpus_sha256"  # config.json's fingerprint of the corpus (corpus_fingerprint)
STARTED = {CONFIG, LOGS}  # what a run holds before its first checkpoint
FIELD_SOURCES = {
    "given_dim": "given_dim (`root_control`)",
    "style_dim": "style_dim (`style`)",
    "motion_dim": "motion_dim (the corpus)",
    "speech_dim": "speech_dim (the corpus)",
}

RUN_FIX = "start a new run with another `out`"  # the fix of an unreadable run config


def train(
    corpus_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    preset: str | None = None,
    style: str | list[str] | None = None,
    overrides: list[str] = (),
    resume: bool = False,
    root_control: bool = False,
    model: str | None = None,
) -> Path:
    """Train on the corpus at `corpus_dir` into the run folder `out_dir`; returns best.pt.

    preset: tiny, cpu-small (default), preferred or paper; style: style channel names of the
    corpus ('height,speed' or a list; None: speech only); overrides: 'key=value' TrainConfig
    changes; resume: continue the run in `out_dir` from its resume.pt, exactly (its saved
    config, then `overrides`, e.g. a larger max_steps); root_control: on a full-body corpus,
    the root motion is a model input (FB-C) rather than sampled (FB-U); model: "moglow" (the
    default for a new run) or a baseline, "lstm", "cvae" or "arp" (speech only: no style, no
    root control); None when resuming keeps the run's own.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"`out={out}`: is a file; give a folder for the run")
    with folder_lock(out, "train"):
        try:
            return _train(corpus_dir, out, preset, style, overrides, resume, root_control, model)
        except WriteError as e:
            raise WriteError(
                f"{e}. The run's other files in {out} are intact: free some space, then "
                + ("continue it (`resume=True`)" if (out / RESUME).is_file() else "start the run again")
            ) from None


def _train(
    corpus_dir, out: Path, preset, style, overrides, resume: bool, root_control: bool, model: str | None
) -> Path:
    """`train` with the run folder locked."""
    config = _run_config(out, preset, style, list(overrides), resume, model)
    if config.model != "moglow":
        baselines.check_baseline_run(config, root_control)
    if root_control:
        if resume and not config.root_control:
            raise ConfigError(
                f"`root_control=True`: the run in {out} samples its root (FB-U); omit `root_control` "
                "when resuming, or start a new run"
            )
        config = replace(config, root_control=True)
    _check_hardware(config)
    _check_batch(config)
    check_precision(config.precision, _uses_cuda(config))
    corpus = Corpus.load(corpus_dir)
    style_columns = _style_columns(config.style, corpus)
    threads = torch.get_num_threads()
    torch.set_num_threads(config.threads or threads)
    # Saturated gates make denormal gradients, which run 3-5x slower on x86 CPUs: flush them.
    torch.set_flush_denormal(True)
    try:
        return _fit(corpus, Path(corpus_dir), out, config, style_columns, resume)
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(threads)


def _fit(
    corpus: Corpus, corpus_dir: Path, out: Path, config: TrainConfig, style_columns: list[int], resume: bool
) -> Path:
    """Build the model, data and trainer of a run and fit; returns best.pt."""
    dims = corpus.dims()
    roots = corpus.pipeline.num_root_features
    if config.root_control and not roots:
        raise ConfigError(
            f"`root_control=True`: the corpus {corpus_dir} is upper-body (hip-centric) and has no root motion to "
            "give the model; prepare a full-body corpus (moglow prepare's `preset=full-body`)"
        )
    norm = corpus.manifest["normalisation"]
    baseline = config.model != "moglow"
    if baseline:
        model_config = config.baseline_config(dims["motion"], dims["speech"])
        model = baselines.new_baseline(config, model_config, norm["speech"]["mean"], norm["speech"]["std"])
    else:
        relative = SpeechFeatureConfig.from_dict(corpus.manifest["speech"]).relative
        model_config = config.model_config(dims["motion"], dims["speech"], len(style_columns), roots, relative)
        _check_fits(model_config, out, resume)
        model = MoGlow(model_config, generator=config.seed)
        model.set_normalisation(
            norm["speech"]["mean"],
            norm["speech"]["std"],
            np.asarray(norm["style"]["mean"])[style_columns],
            np.asarray(norm["style"]["std"])[style_columns],
        )
    gap = config.tau + config.lookahead
    train_windows = WindowDataset(corpus, "train", config.window_frames, config.seed, gap_frames=gap)
    val_windows = _validation_windows(corpus, config)

    start_step = 0
    fingerprint = corpus_fingerprint(corpus_dir)
    if resume:
        fingerprint, start_step = _check_resumable(out, corpus_dir, fingerprint, model_config)
    elif not secondary_rank():
        _restart_failed_start(out)
    if not secondary_rank():
        out.mkdir(parents=True, exist_ok=True)
        saved = {"train": config.to_dict(), "model": model_config.to_dict(), "corpus": str(corpus_dir.resolve())}
        write_json(out / CONFIG, saved | ({FINGERPRINT: fingerprint} if fingerprint else {}))

    payload = {
        "pipeline": read_json_object(
            corpus.directory / PIPELINE, "prepare the corpus again with `moglow prepare`", CorpusError
        ),
        "speech_config": corpus.manifest["speech"],
        "style": _style_entry(corpus, config.style),
        "train_config": config.to_dict(),
    }
    check = _motion_check(corpus, config)
    monitor = (baselines.BaselineMonitor if baseline else RunMonitor)(
        out,
        payload,
        val_windows,
        _dev_inputs(corpus, config),
        corpus.pipeline,
        check if config.select_by == "motion" else None,
    )
    gpu = _uses_cuda(config)
    module = (baselines.BaselineModule if baseline else MoGlowModule)(
        model, config, train_windows, style_columns, config.micro_batch_size(gpu), start_step
    )
    columns = baselines.COLUMNS if baseline else COLUMNS
    trainer = _trainer(out, config, monitor, start_step, gpu, module.accumulate, columns)
    if not config.threads and not gpu and trainer.num_devices > 1:  # CPU processes share the cores
        torch.set_num_threads(max(1, torch.get_num_threads() // trainer.num_devices))
    if not resume and not baseline:  # every rank alike, on the first step's batches of all ranks
        _data_init(
            model, corpus, train_windows, config.batch_size * trainer.num_devices * trainer.num_nodes, style_columns
        )
    trainer.fit(module, ckpt_path=out / RESUME if resume else None, weights_only=True)
    if config.calibrate_temperature and check is not None and not secondary_rank():
        calibrate_checkpoint(out / BEST, check)
    return out / BEST


def calibrate_checkpoint(path: Path, check: MotionCheck) -> float:
    """Set the checkpoint at `path`'s sampling_scale to the prior scale at which its samples of
    the check's validation speech move like the truth (`MotionCheck.calibrate`); returns it."""
    from moglow.formats.checkpoint import atomic_save, read_checkpoint_dict
    from moglow.synthesis.checkpoint import load_checkpoint

    scale, ratios = check.calibrate(load_checkpoint(path).model)
    d = read_checkpoint_dict(path)
    d["sampling_scale"] = scale = float(scale)
    d["metrics"]["val_sampling_scale"] = scale
    atomic_save(d, path)
    tried = ", ".join(f"{s:g}: {r:.2f}x" for s, r in ratios.items())
    edge = scale in (min(ratios), max(ratios))
    print(
        f"{path.name}: sampling scale {scale:.3g}, "
        + (
            "the end of the range tried: no scale tried moves like the validation truth"
            if edge
            else "at which free-running samples of the validation speech move like its truth"
        )
        + f" (hand and forearm kinematics against the truth's, by scale: {tried})",
        file=sys.stderr,
    )
    return scale


def _uses_cuda(config: TrainConfig) -> bool:
    """Whether the run trains on CUDA GPUs (accelerator auto, gpu or cuda, and one is there)."""
    return config.accelerator in ("auto", "gpu", "cuda") and torch.cuda.is_available()


def _restart_failed_start(out: Path) -> None:
    """Clear what a start that saved no checkpoint left in `out` (`_check_new_run` allowed it)."""
    if not (out / CONFIG).exists():
        return
    saved = [name for name in (BEST, LAST) if (out / name).exists()]
    state = (
        f"was stopped while saving its first checkpoint ({', '.join(saved)}, no {RESUME})"
        if saved
        else f"stopped before its first checkpoint ({CONFIG}, logs)"
    )
    print(f"note: {out} holds a run that {state}; starting it again", file=sys.stderr)
    for name in saved:
        (out / name).unlink()
    shutil.rmtree(out / "logs" / "tensorboard", ignore_errors=True)  # metrics.csv is rewritten


def _data_init(model: MoGlow, corpus: Corpus, train_windows, windows: int, style_columns: list[int]) -> None:
    """MoGlow's data-dependent initialisation: the linear dynamics by least squares on the whole
    training split (when the model has them), then ActNorm on the residuals of the first
    `windows` training windows (the first step's batches of all processes, so that one process
    with batch 2B starts where two with batch B do)."""
    model.fit_dynamics(_train_sequences(corpus, style_columns, train_windows.gap_frames))
    batch = default_collate([EpochIndexed(train_windows)[g] for g in range(windows)])
    style_t = batch["style"][..., style_columns] if style_columns else None
    model.data_init(batch["motion"], batch["speech"], style_t)


def _train_sequences(corpus: Corpus, style_columns: list[int], gap_frames: int):
    """(motion (T, Dm), speech (T, Da), style (T, S) or None) tensors of every training segment
    (cut `gap_frames` frames away from held-out intervals, as the training windows are)."""
    for segment in corpus.segments("train", gap_frames):
        arrays = corpus.window(segment, 0, segment.length)
        style = torch.from_numpy(arrays["style"][:, style_columns]) if style_columns else None
        yield torch.from_numpy(arrays["motion"]), torch.from_numpy(arrays["speech"]), style


def _check_fits(model_config: MoGlowConfig, out: Path, resume: bool) -> None:
    """ConfigError, before anything is allocated, if training a model of these sizes needs more
    memory than this machine has."""
    memory, needed = memory_bytes(), min_parameters(model_config) * TRAIN_BYTES_PER_PARAMETER
    where = f"{out / CONFIG} (edited?)" if resume else "`preset` / `overrides`"
    layers = model_config.num_steps * model_config.conditioner_layers
    if layers > MAX_LAYERS:
        raise ConfigError(
            f"{where}: {sizes(model_config)} make {layers:,} conditioner layers, more than the "
            f"{MAX_LAYERS:,} moglow builds (the paper: 16 x 2); use smaller num_steps or conditioner_layers"
        )
    if memory and needed > memory:
        raise ConfigError(
            f"{where}: {sizes(model_config)} make a model of at least {needed / TRAIN_BYTES_PER_PARAMETER:.3g} "
            f"parameters, which needs at least {needed / 2**30:.3g} GiB to train (weights, gradients, Adam), more "
            f"than this machine's {memory / 2**30:.3g} GiB; use smaller sizes (cpu-small: num_steps=8, hidden=256, "
            "conditioner_layers=1)"
        )


def _run_config(
    out: Path, preset: str | None, style, overrides: list[str], resume: bool, model: str | None = None
) -> TrainConfig:
    """The new run's config (preset, style, model, overrides), or the resumed run's saved one."""
    if not resume:
        if not secondary_rank():  # the other ranks start once rank 0 has checked and written the folder
            _check_new_run(out)
        config = preset_config(preset or DEFAULT_PRESET)
        config = replace(config, style=parse_style(style), model=model or "moglow")
        return baselines.resolved(apply_overrides(config, overrides))
    path = out / CONFIG
    if not path.is_file():
        raise ConfigError(f"{path} is missing: {out} holds no run to resume; start it without `resume`")
    if not (out / RESUME).is_file():
        raise _no_resume_state(out)
    try:
        saved = TrainConfig.from_dict(read_json_object(path, RUN_FIX, ConfigError)["train"], source=str(path))
    except (KeyError, TypeError) as e:
        raise ConfigError(f"{path}: unreadable run config ({e}); start a new run with another `out`") from None
    if preset is not None and preset != saved.preset:
        raise ConfigError(
            f"`preset={preset}`: the run in {out} was trained with preset {saved.preset!r}; omit `preset` when resuming"
        )
    if model is not None and model != saved.model:
        raise ConfigError(f"`model={model}`: the run in {out} trains {saved.model!r}; omit `model` when resuming")
    asked = parse_style(style)
    if asked and asked != saved.style:  # empty: not given
        raise ConfigError(
            f"`style={','.join(asked)}`: the run in {out} was trained with style "
            f"{','.join(saved.style) or '(none)'}; omit `style` when resuming"
        )
    return apply_overrides(saved, overrides)


def _check_new_run(out: Path) -> None:
    """ConfigError unless `out` holds no run, or only a start that saved no checkpoint (STARTED)."""
    if (out / RESUME).exists():
        existing = [name for name in RUN_FILES if (out / name).exists()]
        raise ConfigError(
            f"`out={out}`: already holds a training run ({', '.join(existing)}); continue it with `resume=True`, "
            "or choose another `out` folder"
        )
    saved = [name for name in (BEST, LAST) if (out / name).exists()]
    if saved and not _first_checkpoint(out):
        raise ConfigError(
            f"{out} holds {', '.join(saved)} of a run that saved no {RESUME}, so it cannot be resumed: "
            f"synthesize from {out / saved[0]}, or start a new run with another `out`"
        )
    if (out / CONFIG).exists():
        others = sorted(
            p.name
            for p in out.iterdir()
            if p.name not in STARTED | set(saved) | {"samples"} and not p.name.startswith(".")
        )
        if others:
            raise ConfigError(
                f"{out} holds the {CONFIG} of a run that saved no checkpoint, and {', '.join(others)}; "
                "choose another `out`, or remove the folder"
            )


def _first_checkpoint(out: Path) -> bool:
    """Whether the best.pt / last.pt in `out` (without resume.pt) are those of the run's first
    checkpoint (step <= checkpoint_every): a run killed while saving it, which starts again.
    An unreadable one was cut short while being written, so it counts too."""
    try:
        every = int(read_json_object(out / CONFIG, RUN_FIX, ConfigError)["train"]["checkpoint_every"])
    except (MoglowError, ValueError, KeyError, TypeError):
        return False
    for name in (BEST, LAST):
        try:
            step = torch.load(out / name, map_location="cpu", weights_only=True, mmap=True)["step"]
        except Exception:  # missing, or cut short by the kill
            continue
        if not isinstance(step, int) or step > every:
            return False
    return True


def _no_resume_state(out: Path) -> CheckpointError:
    """The error for resuming a run in `out` that has no resume.pt."""
    saved = [name for name in (BEST, LAST) if (out / name).exists()]
    if saved and _first_checkpoint(out):
        return CheckpointError(
            f"{out / RESUME} is missing: the run stopped while saving its first checkpoint "
            f"({', '.join(saved)}); start it again without `resume`"
        )
    if saved:
        return CheckpointError(
            f"{out / RESUME} is missing: the run saved {', '.join(saved)} but no resume state, so it cannot be "
            f"resumed: synthesize from {out / saved[0]}, or start a new run with another `out`"
        )
    return CheckpointError(
        f"{out / RESUME} is missing: the run stopped before its first checkpoint; start it again without `resume`"
    )


def _check_batch(config: TrainConfig) -> None:
    """ConfigError, before any window is made, for a batch whose conditioner activations alone
    (batch_size x window_frames x num_steps x hidden float32) cannot fit in this machine's memory."""
    m = config.moglow
    activations = 4.0 * config.batch_size * config.window_frames * m.num_steps * m.hidden
    fits_in_memory(
        activations,
        f"`batch_size={config.batch_size}` windows of `window_frames={config.window_frames}` frames",
        "use a smaller batch_size (the paper: 80)",
        share=1.0,
    )


def _check_hardware(config: TrainConfig) -> None:
    """ConfigError, before anything is written, for CUDA GPUs this machine does not have: a GPU
    asked of a machine without one, or more GPUs than it has. Lightning checks the rest itself
    (other accelerators, devices on CPU, precision plugins) when the Trainer is made."""
    cuda, devices = torch.cuda.is_available(), config.devices.strip()
    on_cpu = config.accelerator == "cpu" or (config.accelerator == "auto" and not cuda)
    if on_cpu and devices.isdigit() and int(devices) > cpu_count():
        raise ConfigError(
            f"`devices={devices}`: on the CPU each device is a process, and this machine has {cpu_count()} "
            "cores; ask for at most that many, or auto"
        )
    if (
        config.accelerator in ("gpu", "cuda")
        and not cuda
        and not (config.accelerator == "gpu" and MPSAccelerator.is_available())
    ):
        raise ConfigError(
            f"`accelerator={config.accelerator}`: no CUDA GPU is available (torch.cuda.is_available() is False); "
            "use `accelerator=cpu` or `accelerator=auto`"
        )
    if cuda and config.accelerator in ("auto", "gpu", "cuda") and devices not in ("auto", "-1"):
        count = torch.cuda.device_count()
        ids = [int(i) for i in devices.split(",") if i.strip()]
        if (max(ids) >= count) if "," in devices else ids[0] > count:
            have = "id 0" if count == 1 else f"ids 0-{count - 1}"
            raise ConfigError(
                f"`devices={devices}`: this machine has {count} CUDA GPU{'s' * (count != 1)} ({have}); "
                "ask for fewer, or auto"
            )


def _check_resumable(out: Path, corpus_dir: Path, fingerprint: str, model_config) -> tuple[str | None, int]:
    """(The saved corpus fingerprint, None for a run started before fingerprints, and the step
    resume.pt holds), after checking the corpus is the one the run started on and gives the saved
    model's sizes."""
    path = out / RESUME
    config = read_json_object(out / CONFIG, RUN_FIX, ConfigError)
    if config.get(FINGERPRINT, fingerprint) != fingerprint:
        raise ConfigError(
            f"the corpus at {corpus_dir} changed since the run in {out} started (re-prepared?); resume on the "
            "corpus it was trained on, or start a new run with another `out`"
        )
    saved = type(model_config).from_dict(config["model"], source=str(out / CONFIG))
    if saved != model_config:
        new, old = model_config.to_dict(), saved.to_dict()
        changed = [FIELD_SOURCES.get(k, k) for k in sorted(old) if old[k] != new[k]]
        raise ConfigError(
            f"{out / CONFIG}: the resumed model differs from the saved one in {', '.join(changed)}; "
            "resume on the same corpus and without `overrides` of the model"
        )
    return config.get(FINGERPRINT), int(load_resume_state(path, mmap=True)["global_step"])


def _style_columns(names: tuple[str, ...], corpus: Corpus) -> list[int]:
    channels = corpus.style_names
    unknown = [n for n in names if n not in channels]
    if unknown:
        raise ConfigError(
            f"`style={','.join(names)}`: {', '.join(unknown)} not in the corpus {corpus.directory}; "
            f"its style channels are: {', '.join(channels) or 'none'}"
        )
    return [channels.index(n) for n in names]


def _style_entry(corpus: Corpus, names: tuple[str, ...]) -> dict:
    """The checkpoint's style record: the model's channels, their definitions and percentiles."""
    info = corpus.manifest["style"]
    return {
        "names": list(names),
        "channels": [c for c in info["channels"] if c["name"] in names],
        "percentiles": {n: info["percentiles"][n] for n in names if n in info["percentiles"]},
        "window_seconds": info.get("window_seconds"),
    }


def _validation_windows(corpus: Corpus, config: TrainConfig):
    """At most config.val_windows fixed validation windows, spread evenly over the split."""
    windows = OrderedWindowDataset(corpus, "val", config.window_frames)
    picks = np.unique(np.linspace(0, len(windows) - 1, min(len(windows), config.val_windows)).round().astype(int))
    return Subset(windows, picks.tolist())


def _motion_check(corpus: Corpus, config: TrainConfig) -> MotionCheck | None:
    """The free-running check on the first validation segment (its whole speech and truth, the
    speech repeated to motion_check_seconds), at the corpus's 15/50/85 % levels of the run's
    style channels, for select_by=motion and calibrate_temperature; None without either, and
    for baselines and root_control runs (their own score picks best.pt; they are not calibrated)."""
    if (
        config.model != "moglow"
        or config.root_control
        or not (config.select_by == "motion" or config.calibrate_temperature)
    ):
        return None
    segment = corpus.segments("val")[0]
    window = corpus.window(segment, 0, segment.length)
    percentiles = corpus.manifest["style"]["percentiles"]
    levels = {name: [percentiles[name][p] for p in LEVELS] for name in config.style}
    return MotionCheck(
        corpus.pipeline,
        window["speech"],
        window["motion"],
        levels,
        range(config.motion_samples),
        config.iqr_styles,
        config.motion_check_seconds,
    )


def _dev_inputs(corpus: Corpus, config: TrainConfig) -> list:
    """(name, speech, style, motion) of up to dev_samples validation excerpts from distinct
    places (the motion gives an FB-C model its root)."""
    frames = max(1, round(config.dev_sample_seconds * corpus.fps))
    picked, seen = [], set()
    for segment in corpus.segments("val"):
        key = (segment.take, segment.start_seconds)
        if key in seen or segment.length <= config.tau + config.lookahead or len(picked) >= config.dev_samples:
            continue
        seen.add(key)
        window = corpus.window(segment, 0, min(frames, segment.length))
        picked.append(
            (
                safe_stem(f"{segment.take}_{segment.start_seconds:.0f}s"),
                window["speech"],
                window["style"],
                window["motion"],
            )
        )
    return picked


def _quiet_lightning() -> None:
    """Keep Lightning's banners (accelerator lines, tips) and its own deprecation notices off
    the console: our progress bar and CSV log say what matters."""
    for name in ("lightning.pytorch", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", message=r".*LeafSpec.*is deprecated")


def _trainer(
    out: Path,
    config: TrainConfig,
    monitor: RunMonitor,
    start_step: int,
    gpu: bool,
    accumulate: int,
    columns: tuple[str, ...] = COLUMNS,
) -> pl.Trainer:
    """The run's Trainer; ConfigError naming the hardware settings where Lightning refuses them."""
    _quiet_lightning()
    loggers = [RunCSVLogger(out / LOGS / METRICS, start_step, columns)]
    if importlib.util.find_spec("tensorboard") is not None:
        loggers.append(TensorBoardLogger(out / LOGS, name="", version="tensorboard"))
    callbacks = [monitor] + ([StepProgressBar()] if config.progress_bar else [])
    try:
        return pl.Trainer(
            accelerator=config.accelerator,
            devices=config.devices,
            num_nodes=config.num_nodes,
            precision=resolve_precision(config.precision, gpu),
            max_steps=config.max_steps,
            max_epochs=-1,
            accumulate_grad_batches=accumulate,
            limit_val_batches=0,
            num_sanity_val_steps=0,
            logger=loggers,
            callbacks=callbacks,
            enable_progress_bar=config.progress_bar,
            enable_checkpointing=False,
            enable_model_summary=False,
            log_every_n_steps=config.log_every,
            use_distributed_sampler=False,
            plugins=[SafeCheckpointIO()],
            default_root_dir=out,
        )
    except (MisconfigurationException, TypeError, ValueError, ModuleNotFoundError) as e:  # Lightning's own checks
        raise ConfigError(
            f"`accelerator={config.accelerator}`, `devices={config.devices}`, `num_nodes={config.num_nodes}`, "
            f"`precision={config.precision}`: {e}"
        ) from None
