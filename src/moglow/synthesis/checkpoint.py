"""A checkpoint loaded for use: the model built with its weights and what synthesis needs with
it (the format itself is `moglow.formats.checkpoint`'s)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from moglow.audio.features import SpeechFeatureConfig
from moglow.errors import CheckpointError, MoglowError
from moglow.formats.checkpoint import FORMAT_VERSION, read_checkpoint_dict
from moglow.model.baselines import Baseline, BaselineConfig, build_baseline
from moglow.model.config import MoGlowConfig
from moglow.model.moglow import MoGlow
from moglow.model.size import min_parameters, sizes
from moglow.motion.pipeline import MotionPipeline


@dataclass
class Checkpoint:
    """A loaded checkpoint: `model` (MoGlow with its weights, eval mode, on CPU) and what
    synthesis needs with it. style: {'names', 'channels', 'percentiles', 'window_seconds'};
    train_config: the run's training settings as saved (a dict; `moglow.training.config.
    TrainConfig.from_dict` reads it); metrics: validation figures at `step` (e.g.
    'val_nll_frame', nats); kind: "moglow", or the baseline's name ("lstm", "cvae", "arp"),
    whose model is a `Baseline` with a BaselineConfig."""

    model: MoGlow | Baseline
    model_config: MoGlowConfig | BaselineConfig
    pipeline: MotionPipeline
    speech_config: SpeechFeatureConfig
    style: dict
    train_config: dict
    step: int
    metrics: dict
    kind: str = "moglow"


def check_weights(path, model_config: MoGlowConfig, state_dict) -> None:
    """CheckpointError, before the model is built, if the sizes in model_config need more
    weights than the file holds (a crafted or damaged file), or if a weight is NaN or infinite."""
    if not isinstance(state_dict, dict) or not all(isinstance(v, torch.Tensor) for v in state_dict.values()):
        raise CheckpointError(
            f"{path}: its state_dict is not a table of tensors; the file is damaged: retrain or use another"
        )
    held, needed = sum(v.numel() for v in state_dict.values()), min_parameters(model_config)
    if needed > held:
        raise CheckpointError(
            f"{path}: model_config asks for {sizes(model_config)}, at least {needed:,} weights, but the file holds "
            f"{held:,}; the file was edited or damaged: use the run's own best.pt or retrain"
        )
    bad = [k for k, v in state_dict.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise CheckpointError(
            f"{path}: {len(bad)} weight tensor(s) hold NaN or infinite values (the first: {bad[0]}); the training "
            "that saved it diverged: use an earlier checkpoint of the run (best.pt) or retrain with a lower `lr`"
        )


def _sampling_scale(path, value) -> float:
    """A checkpoint's sampling_scale, checked: a positive finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
        raise CheckpointError(f"{path}: sampling_scale {value!r} is not a positive number; the file is damaged")
    return float(value)


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Load a checkpoint written by `save_checkpoint` (CheckpointError if it is missing,
    corrupt, unsafe or of another format version)."""
    d = read_checkpoint_dict(path)
    kind = d.get("model_kind", "moglow")
    try:
        speech_config = SpeechFeatureConfig.from_dict(d["speech_config"])
        if kind == "moglow":
            model_config = MoGlowConfig.from_dict(d["model_config"], source=f"{path}: model_config")
            check_weights(path, model_config, d["state_dict"])
            model = MoGlow(model_config)
        else:
            model_config = BaselineConfig.from_dict(d["model_config"], source=f"{path}: model_config")
            model = build_baseline(model_config)
        model.load_state_dict(d["state_dict"])
        model.sampling_scale = _sampling_scale(path, d.get("sampling_scale", 1.0))
        pipeline = MotionPipeline.from_dict(d["pipeline"])
        if speech_config.num_features != model_config.speech_dim:
            raise CheckpointError(
                f"{path}: inconsistent checkpoint (the model takes {model_config.speech_dim} speech features, its "
                f"speech_config makes {speech_config.num_features}); retrain or use another"
            )
        if model_config.motion_dim != pipeline.num_features or model_config.given_dim not in (
            0,
            pipeline.num_root_features,
        ):
            raise CheckpointError(
                f"{path}: inconsistent checkpoint (the model takes {model_config.motion_dim} motion features, "
                f"{model_config.given_dim} of them given; the pipeline makes {pipeline.num_features}, "
                f"{pipeline.num_root_features} of root motion); retrain or use another"
            )
        return Checkpoint(
            model=model.eval(),
            model_config=model_config,
            pipeline=pipeline,
            speech_config=speech_config,
            style=d["style"],
            train_config=dict(d["train_config"]),
            step=int(d["step"]),
            metrics=dict(d["metrics"]),
            kind=kind,
        )
    except (MoglowError, RuntimeError, KeyError, TypeError, ValueError) as e:
        if isinstance(e, CheckpointError):
            raise
        raise CheckpointError(
            f"{path}: inconsistent checkpoint ({str(e).splitlines()[0]}); retrain or use another"
        ) from None


def describe_checkpoint(path: str | os.PathLike) -> str:
    """A summary for `moglow inspect CHECKPOINT`: training, model, motion, speech and style."""
    ckpt = load_checkpoint(path)
    m, t = ckpt.model_config, ckpt.train_config
    parameters = sum(p.numel() for p in ckpt.model.parameters())
    pipe, speech, style = ckpt.pipeline, ckpt.speech_config, ckpt.style
    metrics = ", ".join(f"{k} {v:.4f}" for k, v in sorted(ckpt.metrics.items())) or "none"
    training = (
        f"  training: preset {t['preset']}, step {ckpt.step} of {t['max_steps']}, batch {t['batch_size']} x "
        f"{t['window_frames']} frames, peak lr {t['lr']:g}"
    )
    if ckpt.kind != "moglow":
        from moglow.model.baselines.describe import describe_baseline

        return "\n".join(
            [
                f"{path}: moglow checkpoint (format {FORMAT_VERSION}), baseline {ckpt.kind}",
                training,
                f"  validation: {metrics}",
                *describe_baseline(m, parameters),
                f"  motion: {m.motion_dim} features at {pipe.config.fps:g} fps, root {pipe.config.root}",
                f"  speech: {speech.num_features} features at {speech.fps:g} fps; style: none (the baselines "
                "take speech only)",
            ]
        )
    given = f", root motion t-{m.tau}..t+{m.lookahead} given" if m.given_dim else ""
    root = ""
    if m.given_dim:
        root = " (FB-C: it follows a given path, synthesize --root)"
    elif pipe.num_root_features:
        root = " (FB-U: the model moves it)"
    lines = [
        f"{path}: moglow checkpoint (format {FORMAT_VERSION})",
        training,
        f"  validation: {metrics}",
        f"  model: MoGlow, K={m.num_steps} flow steps, {m.conditioner.upper()} {m.conditioner_layers} x {m.hidden}, "
        f"{m.linear} linear, {m.prior} prior, {parameters:,} parameters",
        f"  sampling: prior scale {ckpt.model.sampling_scale:.3g} at temperature 1"
        + (" (calibrated on the validation motion)" if ckpt.model.sampling_scale != 1 else ""),
        f"  control: tau={m.tau} past poses (data dropout {m.data_dropout:g}), speech t-{m.tau}..t+{m.lookahead}, "
        f"{m.style_dim} style channel(s){given}; {m.control_dim} channels",
        f"  motion: {m.motion_dim} features at {pipe.config.fps:g} fps: {len(pipe.selected)} of the skeleton's "
        f"{pipe.skeleton.num_joints} joints ({pipe.config.joints if isinstance(pipe.config.joints, str) else 'listed'}), "
        f"root {pipe.config.root}{root}",
        f"  speech: {speech.num_features} features ({speech.num_mels} log-mel bands, {speech.fmin:g}-{speech.fmax:g} Hz, "
        f"mfcc {speech.mfcc}, prosody {'on' if speech.prosody else 'off'}) at {speech.fps:g} fps",
    ]
    if style["names"]:
        for name in style["names"]:
            qs = style["percentiles"].get(name, {})
            listed = ", ".join(f"{q}%={v:.3g}" for q, v in sorted(qs.items(), key=lambda kv: float(kv[0])))
            lines.append(f"  style {name}: {listed or 'no percentiles'}")
    else:
        lines.append("  style: none (speech only, MG)")
    return "\n".join(lines)
