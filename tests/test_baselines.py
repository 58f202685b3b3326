"""The paper's baselines (lstm, cvae, arp): trained by `moglow train --model`, sampled by
`moglow synthesize`, checkpoints, determinism, the refusals and the post-processing."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest
import soundfile as sf
import torch

from moglow.cli import main
from moglow.errors import ConfigError
from moglow.model.baselines import BASELINES, BaselineConfig, build_baseline
from moglow.model.baselines.smoothing import smooth_features
from moglow.motion.bvh import read_bvh
from moglow.synthesis import Synthesizer
from moglow.synthesis.checkpoint import describe_checkpoint, load_checkpoint
from moglow.training.config import TrainConfig
from moglow.training.overrides import apply_overrides
from moglow.training.presets import PRESETS
from moglow.training.train import train

QUIET = ["--set", "progress_bar=false"]
SPEECH_SECONDS = 3.3  # 66 frames at 20 fps


@pytest.fixture(scope="module")
def corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    return prepare_corpus(data_dir / "zeggs-9j", tmp_path_factory.mktemp("corpus") / "zeggs-9j", progress=False)


@pytest.fixture(scope="module")
def speech(data_dir, tmp_path_factory):
    samples, rate = sf.read(
        data_dir / "zeggs-9j" / "003_Neutral_2_x_1_0.wav", start=16000 * 95, frames=round(16000 * SPEECH_SECONDS)
    )
    path = tmp_path_factory.mktemp("speech") / "speech.wav"
    sf.write(path, samples, rate)
    return path


@pytest.fixture(scope="module")
def runs(corpus, tmp_path_factory):
    """A tiny run of each baseline, trained through the command line."""
    folder = tmp_path_factory.mktemp("runs")
    for kind in BASELINES:
        assert (
            main(["train", str(corpus), "--out", str(folder / kind), "--preset", "tiny", "--model", kind, *QUIET]) == 0
        )
    return folder


def _validation(run) -> list[dict]:
    with open(run / "logs" / "metrics.csv") as f:
        return [r for r in csv.DictReader(f) if r["val/mse"]]


@pytest.mark.parametrize("kind", BASELINES)
def test_each_baseline_trains_and_synthesizes_through_the_cli(kind, runs, speech, tmp_path, capsys):
    run = runs / kind
    saved = json.loads((run / "config.json").read_text())
    assert saved["train"]["model"] == kind and saved["model"]["kind"] == kind and saved["train"]["style"] == []
    rows = _validation(run)
    assert len(rows) == 2 and all(np.isfinite(float(r["val/mse"])) for r in rows)
    if kind == "cvae":
        assert all(float(r["val/elbo_frame"]) < 0 for r in rows)
    best = load_checkpoint(run / "best.pt")
    scored = [float(r["val/mse"]) for r in rows if kind != "arp" or int(r["step"]) + 1 > saved["train"]["dae_steps"]]
    assert best.metrics["val_mse"] == pytest.approx(min(scored))  # best.pt: the lowest held-out MSE
    out = tmp_path / "out"
    assert main(["synthesize", str(run / "best.pt"), str(speech), "--out", str(out), "--samples", "2"]) == 0
    motion = read_bvh(out / "sample_000.bvh")
    assert motion.num_frames == round(SPEECH_SECONDS * 20) and motion.skeleton.num_joints == 9
    assert np.isfinite(motion.rotations).all()
    settings = json.loads((out / "settings.json").read_text())
    assert settings["model_kind"] == kind and settings["model_frames"] == motion.num_frames
    main(["inspect", str(run)])
    assert f"baseline {kind}" in capsys.readouterr().out


def test_arp_trains_the_autoencoder_first(runs):
    run = runs / "arp"
    dae_steps = json.loads((run / "config.json").read_text())["train"]["dae_steps"]
    assert dae_steps == PRESETS["tiny"].max_steps // 3
    with open(run / "logs" / "metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["loss"]]
    # the loss is the DAE's until dae_steps, then the speech encoder's
    for r in rows:
        trained = "train/dae_mse" if int(r["step"]) < dae_steps else "train/code_mse"
        assert float(r["loss"]) == pytest.approx(float(r[trained]))
    assert load_checkpoint(run / "best.pt").step > dae_steps


def test_cvae_samples_differ_by_seed_and_repeat_with_it(runs, speech):
    synthesizer = Synthesizer(runs / "cvae" / "best.pt")
    a = synthesizer.generate(speech, samples=2, seed=4).motion
    b = synthesizer.generate(speech, samples=1, seed=4).motion
    c = synthesizer.generate(speech, samples=1, seed=5).motion
    np.testing.assert_array_equal(a[:1], b)
    np.testing.assert_allclose(a[1:], c, atol=1e-6)  # sample i of a batch is the run with seed + i
    assert np.abs(a[0] - a[1]).mean() > 1e-4
    zero = synthesizer.generate(speech, samples=2, seed=4, temperature=0).motion  # z = the prior mean
    np.testing.assert_array_equal(zero[0], zero[1])


def test_deterministic_baselines_ignore_the_seed(runs, speech):
    synthesizer = Synthesizer(runs / "lstm" / "best.pt")
    motions = synthesizer.generate(speech, samples=2, seed=1).motion
    np.testing.assert_array_equal(motions[0], motions[1])


def test_a_baseline_checkpoint_round_trips(runs):
    path = runs / "cvae" / "last.pt"
    raw = torch.load(path, weights_only=True)  # plain tensors and values only
    assert raw["model_kind"] == "cvae" and raw["format_version"] == 1
    ckpt = load_checkpoint(path)
    assert ckpt.kind == "cvae" and ckpt.step == PRESETS["tiny"].max_steps
    assert ckpt.model_config == BaselineConfig.from_dict(raw["model_config"]) and ckpt.model_config.latent_dim == 2
    assert ckpt.train_config["model"] == "cvae" and ckpt.style["names"] == []
    for name, value in raw["state_dict"].items():
        torch.testing.assert_close(ckpt.model.state_dict()[name], value, rtol=0, atol=0)
    text = describe_checkpoint(path)
    assert "baseline cvae" in text and "2 latent dimensions" in text and "Savitzky-Golay filter, 5 frames" in text


def test_training_is_deterministic_given_the_seed(corpus, runs, tmp_path):
    train(corpus, tmp_path / "again", preset="tiny", model="lstm", overrides=["progress_bar=false"])
    first = torch.load(runs / "lstm" / "last.pt", weights_only=True)["state_dict"]
    again = torch.load(tmp_path / "again" / "last.pt", weights_only=True)["state_dict"]
    for name in first:
        torch.testing.assert_close(again[name], first[name], rtol=0, atol=0)


def test_style_and_root_control_are_refused_before_anything_is_written(corpus, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["train", str(corpus), "--out", str(out), "--preset", "tiny", "--model", "cvae", "--style", "height"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "--style height: the cvae baseline takes speech only" in err and "omit --style" in err
    assert not out.exists()
    with pytest.raises(ConfigError, match="`root_control=True`: the lstm baseline"):
        train(corpus, out, preset="tiny", model="lstm", root_control=True)
    with pytest.raises(ConfigError, match="override 'model=lstm': model is an argument of its own: give `model=lstm`"):
        train(corpus, out, preset="tiny", overrides=["model=lstm"])
    assert not out.exists()


def test_resume_keeps_the_model(corpus, runs, tmp_path):
    with pytest.raises(ConfigError, match="trains 'lstm'; omit `model` when resuming"):
        train(corpus, runs / "lstm", resume=True, model="arp")
    with pytest.raises(ConfigError, match="already holds a training run"):
        train(corpus, runs / "lstm", preset="tiny", model="lstm")


def test_synthesis_refuses_what_a_baseline_cannot_do(runs, speech, tmp_path):
    from moglow.errors import StyleError

    synthesizer = Synthesizer(runs / "arp" / "best.pt")
    with pytest.raises(StyleError, match="no style input"):
        synthesizer.generate(speech, style={"height": "85%"})
    with pytest.raises(ConfigError, match="does not stream"):
        synthesizer.stream()
    with pytest.raises(ConfigError, match="omit `quantize`"):
        Synthesizer(runs / "arp" / "best.pt", quantize=True)


def test_baseline_config_checks():
    with pytest.raises(ConfigError, match="`model=rnn`: use one of moglow, lstm, cvae, arp"):
        TrainConfig(model="rnn")
    with pytest.raises(ConfigError, match="arp needs windows of at least speech_context = 61"):
        apply_overrides(replace(PRESETS["cpu-small"], model="arp"), ["window_frames=40"])
    with pytest.raises(ConfigError, match="dae_steps"):
        apply_overrides(replace(PRESETS["tiny"], model="arp"), ["dae_steps=20"])
    with pytest.raises(ConfigError, match="must be odd"):
        BaselineConfig("lstm", 24, 27, smoothing_window=8)
    with pytest.raises(ConfigError, match="unknown baseline config field"):
        BaselineConfig.from_dict({"kind": "lstm", "motion_dim": 3, "speech_dim": 2, "units": 5})
    paper = replace(PRESETS["paper"], model="cvae").baseline_config(45, 27)
    assert (paper.hidden, paper.latent_dim, paper.representation_dim, paper.speech_context) == (350, 2, 40, 61)
    assert paper.context == (0, 0) and replace(paper, kind="arp").context == (30, 30)
    assert BaselineConfig("lstm", 45, 27).context == (5, 20)


@pytest.mark.parametrize("kind", BASELINES)
def test_models_are_seeded_and_shape_their_outputs(kind):
    config = BaselineConfig(kind, 6, 4, hidden=8, tau=2, lookahead=3, speech_context=7, representation_dim=3)
    a, b = build_baseline(config, 3), build_baseline(config, 3)
    for (name, x), y in zip(a.state_dict().items(), b.state_dict().values()):
        torch.testing.assert_close(x, y, rtol=0, atol=0, msg=name)
    assert any(
        not torch.equal(x, y) for x, y in zip(a.state_dict().values(), build_baseline(config, 4).state_dict().values())
    )
    speech = torch.randn(2, 30, 4)
    before, after = config.context
    assert a.predict(speech).shape == (2, 30 - before - after, 6)
    assert a.sample(speech, generator=torch.Generator().manual_seed(0)).shape == (2, 30, 6)
    loss, logs = a.objective(torch.randn(2, 30, 6), speech, 0, torch.Generator().manual_seed(0))
    loss.backward()
    assert torch.isfinite(loss) and all(torch.isfinite(v) for v in logs.values())


def test_smoothing_keeps_cubics_and_damps_jitter():
    t = np.arange(40, dtype=np.float32)[:, None] / 40
    cubic = np.concatenate([t**3 - t, 2 * t**2], axis=1).astype(np.float32)
    np.testing.assert_allclose(smooth_features(cubic, 9, 3), cubic, atol=1e-5)
    noise = np.random.default_rng(0).normal(size=(200, 3)).astype(np.float32)
    smoothed = smooth_features(noise, 9, 3)
    assert (
        smoothed.dtype == np.float32
        and np.abs(np.diff(smoothed, axis=0)).mean() < 0.5 * np.abs(np.diff(noise, axis=0)).mean()
    )
    short = noise[:6]
    assert smooth_features(short, 9, 3).shape == short.shape  # the longest odd window that fits (5)
    np.testing.assert_array_equal(smooth_features(noise[:3], 9, 3), noise[:3])  # too short to fit a cubic


def test_smoothing_can_be_switched_off(runs, speech, corpus, tmp_path):
    ckpt = load_checkpoint(runs / "lstm" / "best.pt")
    raw = ckpt.model
    speech_t = torch.randn(1, 40, ckpt.model_config.speech_dim)
    raw.config.smoothing = "none"
    unsmoothed = raw.sample(speech_t)
    raw.config.smoothing = "savgol"
    smoothed = raw.sample(speech_t)
    expected = smooth_features(
        unsmoothed[0].numpy(), ckpt.model_config.smoothing_window, ckpt.model_config.smoothing_order
    )
    np.testing.assert_allclose(smoothed[0].numpy(), expected, atol=1e-6)
    train(
        corpus,
        tmp_path / "plain",
        preset="tiny",
        model="lstm",
        overrides=["progress_bar=false", "smoothing=none", "max_steps=10"],
    )
    assert load_checkpoint(tmp_path / "plain" / "best.pt").model_config.smoothing == "none"
