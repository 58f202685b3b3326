"""Tiny checkpoints for the synthesis tests: a motion pipeline fitted on a few seconds of the
sample data and a small random MoGlow whose conditioners are not the identity (their zero-
initialised output layers are perturbed), so speech, style, state and noise all matter."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import ZEGGS_067, ZEGGS_9J

from moglow.audio import SpeechFeatureConfig, load_wav, speech_features
from moglow.model.config import MoGlowConfig
from moglow.model.moglow import MoGlow
from moglow.motion.bvh import read_bvh
from moglow.motion.pipeline import MotionPipeline, PipelineConfig
from moglow.synthesis.checkpoint import Checkpoint
from moglow.training.presets import PRESETS

TAKE_9J = ZEGGS_9J / "001_Neutral_0_x_1_0"
TAKE_067 = ZEGGS_067 / "067_Speech_2_x_1_0"
FIT_SECONDS = 8.0
PERCENTILES = {"height": {"5": -10.0, "15": -5.0, "50": 0.0, "85": 5.0, "95": 10.0}}
STYLE = {
    "names": ["height"],
    "channels": [{"name": "height", "source": "height"}],
    "percentiles": PERCENTILES,
    "window_seconds": 4.0,
}


def take(kind: str):
    """The sample take (path stem) of a kind: 'upper' (zeggs-9j) or 'full' (zeggs-067)."""
    stem = TAKE_9J if kind == "upper" else TAKE_067
    if not stem.with_suffix(".bvh").is_file():
        pytest.skip(f"sample data not found at {stem}")
    return stem


def fitted_pipeline(kind: str) -> MotionPipeline:
    """An upper-body (hip-centric) or full-body pipeline fitted on FIT_SECONDS of a take."""
    motion = read_bvh(take(kind).with_suffix(".bvh"))
    motion = motion.slice(0, int(FIT_SECONDS * motion.fps))
    config = PipelineConfig(
        fps=20.0,
        joints="upper-body" if kind == "upper" else "full-body",
        root="hip-centric" if kind == "upper" else "deltas",
    )
    pipeline = MotionPipeline(config, motion.skeleton)
    return pipeline.fit(pipeline.to_target_rate(motion))


def tiny_checkpoint(
    kind: str = "upper",
    lookahead: int = 3,
    style: bool = True,
    seed: int = 0,
    root_control: bool = False,
    speech_dynamics: bool = False,
    speech: SpeechFeatureConfig | None = None,
) -> Checkpoint:
    """A Checkpoint (not saved) of a tiny random model on a fitted pipeline; root_control: a
    full-body model given its root motion (FB-C); speech_dynamics: linear dynamics driven by
    the speech (centred speech windows, a random gate, the speech levels of the fitted clip);
    speech: its speech features (default: absolute log-mel)."""
    pipeline = fitted_pipeline(kind)
    speech = speech or SpeechFeatureConfig()
    config = MoGlowConfig(
        motion_dim=pipeline.num_features,
        speech_dim=speech.num_features,
        style_dim=1 if style else 0,
        given_dim=pipeline.num_root_features if root_control else 0,
        tau=2,
        lookahead=lookahead,
        num_steps=2,
        hidden=16,
        conditioner_layers=1,
        linear_dynamics=speech_dynamics,
        speech_dynamics=speech_dynamics,
        speech_window_centred=speech_dynamics,
        speech_level_matched=not speech.relative,
    )
    model = MoGlow(config, generator=seed)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for step in model.flow.steps:
            out = step.coupling.conditioner.out
            out.weight.copy_(0.3 * torch.randn(out.weight.shape, generator=generator))
        samples, rate = load_wav(take(kind).with_suffix(".wav"))
        features = speech_features(samples[: int(FIT_SECONDS * rate)], rate, speech)
        model.set_normalisation(
            features.mean(0), features.std(0) + 1e-3, [0.0] * config.style_dim, [5.0] * config.style_dim
        )
        if speech_dynamics:
            standardised = model.standardised_speech(torch.from_numpy(features))
            frames = standardised.unfold(0, 4, 1).transpose(-1, -2)  # every frame's t-2 .. t+1
            model.dynamics.fit_drive(standardised, frames)
            model.dynamics.gate.copy_(0.3 * torch.randn(model.dynamics.gate.shape, generator=generator))
    names = STYLE if style else {"names": [], "channels": [], "percentiles": {}, "window_seconds": 4.0}
    return Checkpoint(
        model=model.eval(),
        model_config=config,
        pipeline=pipeline,
        speech_config=speech,
        style=names,
        train_config=PRESETS["tiny"].to_dict(),
        step=0,
        metrics={},
    )


def speech_clip(kind: str = "upper", start: float = 10.0, seconds: float = 2.0) -> tuple[np.ndarray, int]:
    """(samples, sample_rate) of a few seconds of the take's speech."""
    samples, rate = load_wav(take(kind).with_suffix(".wav"))
    return samples[int(start * rate) : int((start + seconds) * rate)], rate
