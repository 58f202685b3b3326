"""The moglow checkpoint format: a dict of plain tensors and JSON-able values, nothing else.

Keys: format_version, moglow_version, model_config, state_dict (name -> tensor), pipeline
(MotionPipeline.to_dict()), speech_config (SpeechFeatureConfig.to_dict()), style (names,
channel definitions, percentiles, window_seconds), train_config, step, metrics, model_kind
("moglow", or a baseline: "lstm", "cvae", "arp", whose model_config is a BaselineConfig; a
checkpoint without it is a MoGlow's) and sampling_scale (the prior's scale at temperature 1,
calibrated on the validation motion; without it 1). It loads with
torch.load(weights_only=True), so a checkpoint from a stranger cannot run code. Writes are
atomic (`moglow.formats.atomic`). The loaded form, with the model built, is
`moglow.synthesis.checkpoint.load_checkpoint`'s.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import torch

import moglow
from moglow.errors import CheckpointError
from moglow.formats.atomic import atomic_path, writing

FORMAT_VERSION = 1
KEYS = (
    "format_version",
    "moglow_version",
    "model_config",
    "state_dict",
    "pipeline",
    "speech_config",
    "style",
    "train_config",
    "step",
    "metrics",
)


def model_kind(model) -> str:
    """ "moglow" or the baseline's name (a baseline's `kind`)."""
    return getattr(model, "kind", "moglow")


def atomic_save(obj, path: str | os.PathLike) -> None:
    """torch.save `obj` to `path` atomically (WriteError if it cannot be written, e.g. on a full
    disk; the file then as it was before)."""
    path = Path(path)
    with writing(path, f"; {path.name} is as it was before"), atomic_path(path) as tmp:
        torch.save(obj, tmp)


NOT_READABLE = (
    "not a readable checkpoint: the file is not a moglow checkpoint, or it is truncated or corrupt; "
    "give a run's best.pt or last.pt"
)


def checkpoint_dict(
    model, pipeline: dict, speech_config: dict, style: dict, train_config: dict, step: int, metrics: dict | None = None
) -> dict:
    """The checkpoint of `model` (weights copied to CPU) with its JSON-able companions."""
    plain = {
        "pipeline": pipeline,
        "speech_config": speech_config,
        "style": style,
        "train_config": train_config,
        "metrics": metrics or {},
    }
    plain = json.loads(json.dumps(plain))  # fails early on anything that is not plain data
    return {
        "format_version": FORMAT_VERSION,
        "moglow_version": moglow.__version__,
        "model_kind": model_kind(model),
        "model_config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "step": int(step),
        "sampling_scale": float(getattr(model, "sampling_scale", 1.0)),
        **plain,
    }


def save_checkpoint(
    path: str | os.PathLike,
    model,
    pipeline: dict,
    speech_config: dict,
    style: dict,
    train_config: dict,
    step: int,
    metrics: dict | None = None,
) -> Path:
    """Write a checkpoint atomically; returns its path."""
    atomic_save(checkpoint_dict(model, pipeline, speech_config, style, train_config, step, metrics), path)
    return Path(path)


def read_checkpoint_dict(path: str | os.PathLike) -> dict:
    """The raw checkpoint dict, loaded with weights_only=True and checked for format and keys."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file; give the best.pt or last.pt of a training run")
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        if "Unsupported global" not in str(e):  # not a pickle of plain data at all
            raise CheckpointError(f"{path}: {NOT_READABLE}") from None
        raise CheckpointError(
            f"{path}: holds objects other than tensors and plain values, which moglow checkpoints never do; "
            "it was not written by moglow and is not loaded for safety"
        ) from None
    except Exception:  # torch's loader fails in many ways on files that are not checkpoints
        raise CheckpointError(f"{path}: {NOT_READABLE}") from None
    if isinstance(d, dict) and "pytorch-lightning_version" in d:
        raise CheckpointError(
            f"{path}: a run's resume state (for resuming training, `resume=True`), not a model checkpoint; "
            "give the run's best.pt or last.pt"
        )
    if not isinstance(d, dict) or "format_version" not in d:
        raise CheckpointError(f"{path}: not a moglow checkpoint (no format_version); give a run's best.pt or last.pt")
    if d["format_version"] != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format_version {d['format_version']!r}, but this moglow reads checkpoint format "
            f"{FORMAT_VERSION}; use the moglow version that wrote it ({d.get('moglow_version', 'unknown')}) or retrain"
        )
    missing = [k for k in KEYS if k not in d]
    if missing:
        raise CheckpointError(
            f"{path}: checkpoint lacks {', '.join(missing)}; the file is damaged: retrain or use another"
        )
    return d
