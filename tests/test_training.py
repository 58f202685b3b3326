"""Training: presets and overrides, the Noam schedule, tiny runs, checkpoints, resume, NaN stop."""

import csv
import json
import math

import numpy as np
import pytest
import torch

from moglow.describe import describe_path
from moglow.errors import CheckpointError, ConfigError
from moglow.formats.checkpoint import FORMAT_VERSION
from moglow.model.moglow import MoGlow
from moglow.motion.bvh import read_bvh
from moglow.synthesis.checkpoint import describe_checkpoint, load_checkpoint
from moglow.synthesis.rollout import sample
from moglow.training.config import TrainConfig
from moglow.training.module import StepBatchSampler, TrainingDiverged
from moglow.training.overrides import apply_overrides, parse_style
from moglow.training.presets import PRESETS, preset_config
from moglow.training.schedule import NoamFactor
from moglow.training.train import train

# --- configs -----------------------------------------------------------------------------------


def test_presets_match_the_paper_sizes():
    paper, preferred = PRESETS["paper"], PRESETS["preferred"]
    m = paper.moglow
    assert (m.num_steps, m.hidden, m.conditioner_layers, paper.tau, paper.lookahead) == (16, 800, 2, 5, 20)
    assert (m.data_dropout, paper.lr, paper.lr_floor, paper.batch_size, paper.max_steps) == (
        0.4,
        1.5e-3,
        1.5e-4,
        60,
        160_000,
    )
    assert (preferred.moglow.hidden, preferred.batch_size, preferred.max_steps, preferred.moglow.num_steps) == (
        512,
        80,
        80_000,
        16,
    )
    assert all(p.window_frames == 95 for name, p in PRESETS.items() if name != "tiny")
    with pytest.raises(ConfigError, match="cpu-small"):
        preset_config("huge")


def test_overrides_are_typed_and_checked():
    cfg = apply_overrides(
        PRESETS["tiny"],
        ["batch_size=7", "lr=1e-3", "progress_bar=false", "root_control=true", "accelerator=cpu", "max_steps=1e3"],
    )
    assert (cfg.batch_size, cfg.lr, cfg.progress_bar, cfg.root_control, cfg.accelerator, cfg.max_steps) == (
        7,
        1e-3,
        False,
        True,
        "cpu",
        1000,
    )
    with pytest.raises(ConfigError, match="valid: .*batch_size"):
        apply_overrides(cfg, ["batchsize=3"])
    with pytest.raises(ConfigError, match="whole number"):
        apply_overrides(cfg, ["batch_size=2.5"])
    with pytest.raises(ConfigError, match="true or false"):
        apply_overrides(cfg, ["progress_bar=maybe"])
    with pytest.raises(ConfigError, match="key=value"):
        apply_overrides(cfg, ["batch_size"])
    with pytest.raises(ConfigError, match="window_frames"):
        apply_overrides(cfg, ["window_frames=4"])
    with pytest.raises(ConfigError, match=r"'seed' = -3: must be >= 0"):
        apply_overrides(cfg, ["seed=-3"])
    with pytest.raises(ConfigError, match=r"'preset=paper': preset is an argument of its own: give `preset=paper`"):
        apply_overrides(cfg, ["preset=paper"])
    with pytest.raises(ConfigError, match=r"style is an argument of its own: give `style=height,speed` instead"):
        apply_overrides(cfg, ["style=height,speed"])
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    # lstm_layers, the old name of conditioner_layers (it sizes GRU and MLP conditioners too), still works
    assert apply_overrides(cfg, ["lstm_layers=3"]).moglow.conditioner_layers == 3
    old = {**cfg.to_dict(), "moglow": {**cfg.moglow.choices(), "lstm_layers": 4}}
    del old["moglow"]["conditioner_layers"]
    assert TrainConfig.from_dict(old).moglow.conditioner_layers == 4
    assert TrainConfig.from_dict({"preset": "x", "lstm_layers": 5}).moglow.conditioner_layers == 5
    # The model's fields are flat keys too, student_t_dof included; the model config gets them.
    student = apply_overrides(cfg, ["prior=student-t", "student_t_dof=3", "hidden=24", "tau=3"])
    model = student.model_config(motion_dim=10, speech_dim=4, style_dim=1, root_dim=3)
    assert (model.prior, model.student_t_dof, model.hidden, model.tau, model.given_dim) == ("student-t", 3.0, 24, 3, 3)
    assert student.tau == 3 and student.to_dict()["moglow"]["student_t_dof"] == 3.0
    with pytest.raises(ConfigError, match=r"'student_t_dof' = -1.0: must be > 0"):
        apply_overrides(cfg, ["student_t_dof=-1"])
    assert parse_style(" height, speed ") == ("height", "speed") and parse_style(None) == ()
    with pytest.raises(ConfigError, match="twice"):
        parse_style("height,height")


def test_lightning_options_are_checked_as_lightning_takes_them():
    import typing

    from lightning.fabric import connector
    from lightning.pytorch.accelerators import AcceleratorRegistry

    from moglow.training.config import ACCELERATORS, PRECISIONS

    assert set(ACCELERATORS) == set(AcceleratorRegistry.available_accelerators()) | {"auto", "gpu"}
    assert set(PRECISIONS) == {
        "auto",
        *typing.get_args(connector._PRECISION_INPUT_STR),
        *typing.get_args(connector._PRECISION_INPUT_STR_ALIAS),
    }
    for field, values in {
        "accelerator": ACCELERATORS,
        "precision": PRECISIONS,
        "devices": ("auto", "1", "4", "-1", "0,1", "1,", "0, 1"),
    }.items():
        for value in values:
            assert getattr(apply_overrides(PRESETS["tiny"], [f"{field}={value}"]), field) == value.strip()
    with pytest.raises(ConfigError, match=r"'accelerator' = 'foo': use one of auto, cpu, gpu, cuda, mps, tpu"):
        apply_overrides(PRESETS["tiny"], ["accelerator=foo"])
    with pytest.raises(ConfigError, match=r"'precision' = 'fp16': use one of auto, 32-true, .*bf16-mixed"):
        apply_overrides(PRESETS["tiny"], ["precision=fp16"])
    for devices in ("0", "two", "1.5", "-2", ""):
        with pytest.raises(ConfigError, match=r"'devices' = .*: use auto, a number of devices .* or GPU ids"):
            apply_overrides(PRESETS["tiny"], [f"devices={devices}"])
    # A checkpoint's config names the machine it was trained on: it loads anywhere.
    assert TrainConfig.from_dict(TrainConfig(accelerator="gpu", devices="0,1").to_dict()).accelerator == "gpu"


def test_noam_schedule():
    f = NoamFactor(warmup_steps=100, floor_ratio=0.1)
    assert f(0) == pytest.approx(0.01) and f(49) == pytest.approx(0.5) and f(99) == pytest.approx(1.0)
    assert f(399) == pytest.approx(0.5)  # sqrt(100 / 400)
    assert f(10**6) == pytest.approx(0.1)  # the floor
    rises = [f(s) for s in range(100)]
    assert rises == sorted(rises)


# --- tiny runs ---------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    return prepare_corpus(data_dir / "zeggs-9j", tmp_path_factory.mktemp("corpus") / "zeggs-9j", progress=False)


QUIET = ["progress_bar=false"]


def _losses(run):
    with open(run / "logs" / "metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["loss"]]
    return [(int(r["step"]), float(r["loss"])) for r in rows]


def _state(path):
    return torch.load(path, weights_only=True)["state_dict"]


@pytest.fixture(scope="session")
def tiny_run(corpus, tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "tiny"
    best = train(corpus, run, preset="tiny", style="height,speed", overrides=QUIET + ["max_steps=40"])
    return run, best


def test_tiny_run_writes_a_run_folder_and_learns(tiny_run):
    run, best = tiny_run
    assert best == run / "best.pt" and best.is_file() and (run / "last.pt").is_file()
    saved = json.loads((run / "config.json").read_text())
    assert saved["train"]["style"] == ["height", "speed"] and saved["train"]["max_steps"] == 40
    assert saved["model"]["style_dim"] == 2
    with open(run / "logs" / "metrics.csv") as f:
        val = [float(r["val/nll_frame"]) for r in csv.DictReader(f) if r["val/nll_frame"]]
    assert len(set(val)) >= 3 and val[-1] < val[0], val
    samples = sorted((run / "samples").glob("*.bvh"))
    assert len(samples) == 4  # one development sample per validation (steps 10, 20, 30, 40)
    motion = read_bvh(samples[-1])
    assert motion.num_frames == 20 and motion.skeleton.num_joints == 9


def test_checkpoint_round_trip(tiny_run, corpus):
    run, best = tiny_run
    for name in ("best.pt", "last.pt", "resume.pt"):
        torch.load(run / name, weights_only=True)  # no pickled objects anywhere
    ckpt = load_checkpoint(run / "last.pt")
    assert ckpt.step == 40 and ckpt.train_config["preset"] == "tiny"
    assert ckpt.style["names"] == ["height", "speed"] and set(ckpt.style["percentiles"]) == {"height", "speed"}
    assert ckpt.model_config.motion_dim == ckpt.pipeline.num_features == 24
    assert ckpt.speech_config.num_features == ckpt.model_config.speech_dim
    for k, v in _state(run / "last.pt").items():
        torch.testing.assert_close(ckpt.model.state_dict()[k], v, rtol=0, atol=0)
    assert math.isfinite(ckpt.metrics["val_nll_frame"])
    text = describe_checkpoint(best)
    assert "K=2" in text and "style height" in text and "step" in text
    # The loaded model samples.
    speech = torch.zeros(1, 12, ckpt.model_config.speech_dim)
    style = torch.zeros(1, 12, 2)
    out = sample(ckpt.model, speech[0], style[0], torch.zeros(24), [0])
    assert out.shape == (1, 12, 24) and torch.isfinite(out).all()


def test_dev_samples_equal_synthesize(tiny_run, corpus, tmp_path):
    """A training preview is what the Synthesizer gives for the same checkpoint, speech, style
    and seed: the same rollout, start pose (the mean pose) and noise."""
    from moglow.data.corpus import Corpus
    from moglow.synthesis import Synthesizer
    from moglow.training.callbacks import dev_sample_seed
    from moglow.training.train import _dev_inputs

    run, _ = tiny_run
    corpus, ckpt = Corpus.load(corpus), load_checkpoint(run / "last.pt")
    ((name, speech, style, _),) = _dev_inputs(corpus, TrainConfig.from_dict(ckpt.train_config))
    curves = {n: style[:, corpus.style_names.index(n)] for n in ckpt.style["names"]}
    synthesizer = Synthesizer(ckpt)
    seed = dev_sample_seed(ckpt.train_config["seed"], 0)
    generation = synthesizer.generate_from_features(speech, len(speech) / corpus.fps, seed=seed, style=curves)
    expected = synthesizer.motions(generation)[0]
    dev = read_bvh(run / "samples" / f"step{ckpt.step:07d}_{name}.bvh")
    assert dev.num_frames == expected.num_frames == len(speech)
    np.testing.assert_allclose(dev.rotations, expected.rotations, rtol=0, atol=1e-3)
    other = synthesizer.motions(synthesizer.generate_from_features(speech, 1.0, seed=seed + 1, style=curves))[0]
    assert np.abs(other.rotations - dev.rotations).max() > 1e-2  # the seed matters


def test_bad_checkpoints_raise_checkpoint_error(tiny_run, tmp_path):
    run, _ = tiny_run
    d = torch.load(run / "best.pt", weights_only=True)
    torch.save({**d, "format_version": FORMAT_VERSION + 1}, tmp_path / "future.pt")
    with pytest.raises(CheckpointError, match="format_version"):
        load_checkpoint(tmp_path / "future.pt")
    (tmp_path / "cut.pt").write_bytes((run / "best.pt").read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path / "cut.pt")
    torch.save({"format_version": FORMAT_VERSION, "evil": MoGlow}, tmp_path / "pickled.pt")
    with pytest.raises(CheckpointError, match="not loaded for safety"):
        load_checkpoint(tmp_path / "pickled.pt")
    with pytest.raises(CheckpointError, match="no such"):
        load_checkpoint(tmp_path / "missing.pt")


def test_inspect_a_run_folder_and_a_synthesis_output(tiny_run, corpus, data_dir, tmp_path):
    import soundfile as sf

    from moglow.describe import describe_path
    from moglow.synthesis import Synthesizer

    run, best = tiny_run
    text = describe_path(run)
    assert text.startswith(f"{run}: moglow training run, preset tiny, style height, speed")
    assert f"corpus {corpus.resolve()}" in text and "max_steps 40" in text
    assert "best.pt: step" in text and "last.pt: step 40, val_nll_frame" in text
    assert f"moglow train CORPUS --out {run} --resume" in text and f"moglow synthesize {best} SPEECH.wav" in text
    assert "4 development samples" in text and "metrics.csv: loss logged at steps 5-40, validation NLL" in text
    samples, rate = sf.read(data_dir / "zeggs-9j" / "001_Neutral_0_x_1_0.wav", frames=32000)
    sf.write(tmp_path / "speech.wav", samples, rate)
    out = tmp_path / "out"
    Synthesizer(best).synthesize_to_dir(tmp_path / "speech.wav", out, samples=2, seed=5, style={"height": "85%"})
    text = describe_path(out)
    assert text.startswith(f"{out}: moglow synthesis output, 2 samples (sample_000.bvh, sample_001.bvh)")
    assert f"checkpoint {best} (step 40)" in text and "seeds 5, 6" in text and "temperature 1" in text
    assert "style height=85%, speed=50% (default)" in text and f"moglow render {out / 'sample_000.bvh'}" in text


def test_run_errors(tiny_run, corpus, tmp_path):
    run, _ = tiny_run
    with pytest.raises(ConfigError, match="already holds a training run"):
        train(corpus, run, preset="tiny")
    with pytest.raises(ConfigError, match="height, speed, radius, symmetry"):
        train(corpus, tmp_path / "r", preset="tiny", style="hieght")
    with pytest.raises(ConfigError, match="preset 'tiny'"):
        train(corpus, run, preset="paper", resume=True)
    with pytest.raises(ConfigError, match="no run to resume"):
        train(corpus, tmp_path / "none", preset="tiny", resume=True)
    for resume in (False, True):
        with pytest.raises(ConfigError, match=rf"`out={run / 'best.pt'}`: is a file; give a folder for the run"):
            train(corpus, run / "best.pt", preset="tiny", resume=resume)


def test_resume_refuses_a_corpus_prepared_again(tiny_run, corpus, tmp_path):
    import shutil

    from moglow.data.fingerprint import corpus_fingerprint

    run = shutil.copytree(tiny_run[0], tmp_path / "run")
    assert json.loads((run / "config.json").read_text())["corpus_sha256"] == corpus_fingerprint(corpus)
    again = shutil.copytree(corpus, tmp_path / "again")  # as if prepared again with another split
    manifest = json.loads((again / "manifest.json").read_text())
    manifest["source"]["split"] = "val=001_Neutral_0_x_1_0:0-10"
    (again / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(
        ConfigError,
        match=rf"the corpus at {again} changed since the run in {run} started "
        r"\(re-prepared\?\); resume on the corpus it was trained on, or start a new run",
    ):
        train(again, run, overrides=["max_steps=42"], resume=True)


def _poison_after(monkeypatch, steps: int) -> None:
    """The training loss becomes NaN after `steps` training passes."""
    real = MoGlow.log_likelihood
    calls = {"n": 0}

    def poisoned(self, *args, **kwargs):
        ll = real(self, *args, **kwargs)
        calls["n"] += 1 if self.training else 0
        return ll * float("nan") if calls["n"] > steps else ll

    monkeypatch.setattr(MoGlow, "log_likelihood", poisoned)


def test_a_run_without_an_available_accelerator_writes_nothing(corpus, tmp_path, monkeypatch):
    from lightning.pytorch.accelerators import MPSAccelerator

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(MPSAccelerator, "is_available", staticmethod(lambda: False))
    out = tmp_path / "ra"
    for accelerator in ("gpu", "cuda"):
        with pytest.raises(
            ConfigError,
            match=rf"`accelerator={accelerator}`: no CUDA GPU is available .*"
            r"use `accelerator=cpu` or `accelerator=auto`",
        ):
            train(corpus, out, preset="tiny", overrides=[f"accelerator={accelerator}"])
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    for devices in ("2", "0,1"):
        with pytest.raises(ConfigError, match=rf"`devices={devices}`: this machine has 1 CUDA GPU \(id 0\)"):
            train(corpus, out, preset="tiny", overrides=["accelerator=gpu", f"devices={devices}"])
    assert not out.exists()


def test_a_run_that_saved_no_checkpoint_starts_again(corpus, tmp_path, monkeypatch, capsys):
    """A start that failed before its first checkpoint (config.json and logs only) is started
    again in place, its CSV log replaced; a run with checkpoints but no resume state says so."""
    run = tmp_path / "ra"
    _poison_after(monkeypatch, 3)
    with pytest.raises(TrainingDiverged):
        train(corpus, run, preset="tiny", overrides=QUIET + ["log_every=1"])
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "logs"] and _losses(run)
    with pytest.raises(
        CheckpointError,
        match=r"resume\.pt is missing: the run stopped before its first checkpoint; "
        "start it again without `resume`",
    ):
        train(corpus, run, resume=True)
    monkeypatch.undo()
    again = QUIET + ["log_every=1", "max_steps=10", "seed=1"]
    train(corpus, run, preset="tiny", overrides=again)
    assert f"{run} holds a run that stopped before its first checkpoint" in capsys.readouterr().err
    fresh = train(corpus, tmp_path / "fresh", preset="tiny", overrides=again).parent
    assert (run / "logs" / "metrics.csv").read_text() == (fresh / "logs" / "metrics.csv").read_text()
    assert [step for step, _ in _losses(run)] == list(range(10))
    assert json.loads((run / "config.json").read_text())["train"]["seed"] == 1
    # killed between the first best.pt / last.pt and the first resume.pt: --resume says to start it
    # again, and a fresh start does, replacing them
    (run / "resume.pt").unlink()
    with pytest.raises(
        CheckpointError,
        match=r"resume\.pt is missing: the run stopped while saving its first "
        r"checkpoint \(best\.pt, last\.pt\); start it again without `resume`",
    ):
        train(corpus, run, resume=True)
    (run / ".last.pt.999999999.tmp").write_bytes(b"cut short")  # what the killed save left
    train(corpus, run, preset="tiny", overrides=again)
    assert (
        "was stopped while saving its first checkpoint (best.pt, last.pt, no resume.pt); starting it again"
        in capsys.readouterr().err
    )
    assert (run / "logs" / "metrics.csv").read_text() == (fresh / "logs" / "metrics.csv").read_text()
    assert not (run / ".last.pt.999999999.tmp").exists() and (run / "resume.pt").is_file()
    # a later checkpoint without resume.pt (deleted by hand) is not thrown away
    (run / "resume.pt").unlink()
    (run / "last.pt").unlink()
    saved = json.loads((run / "config.json").read_text())
    saved["train"]["checkpoint_every"] = 5  # best.pt's step 10 is past the first checkpoint
    (run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(
        ConfigError,
        match=rf"{run} holds best\.pt of a run that saved no resume\.pt, so it cannot be "
        rf"resumed: synthesize from {run / 'best.pt'}, or start a new run with "
        "another `out`",
    ):
        train(corpus, run, preset="tiny")
    with pytest.raises(
        CheckpointError,
        match=r"resume\.pt is missing: the run saved best\.pt but no resume state, so "
        rf"it cannot be resumed: synthesize from {run / 'best.pt'}",
    ):
        train(corpus, run, resume=True)


def test_resume_continues_exactly(corpus, tmp_path):
    """20 steps in one go == 10 steps, resume, 10 more: same losses and weights (with batches
    of 4 accumulated from micro-batches of 2)."""
    common = QUIET + ["checkpoint_every=10", "val_every=10", "log_every=1", "micro_batch=2"]
    straight = train(corpus, tmp_path / "straight", preset="tiny", overrides=common + ["max_steps=20"]).parent
    split = tmp_path / "split"
    train(corpus, split, preset="tiny", overrides=common + ["max_steps=10"])
    train(corpus, split, overrides=["max_steps=20"], resume=True)
    a, b = dict(_losses(straight)), dict(_losses(split))
    assert sorted(a) == sorted(b) == list(range(0, 20))
    for step in a:
        assert a[step] == pytest.approx(b[step], rel=1e-5, abs=1e-6), step
    for k, v in _state(straight / "last.pt").items():
        torch.testing.assert_close(_state(split / "last.pt")[k], v, rtol=1e-5, atol=1e-6)
    assert load_checkpoint(split / "best.pt").step == load_checkpoint(straight / "best.pt").step


def test_resume_a_run_saved_before_root_control(tiny_run, corpus, tmp_path):
    """A config.json of the old shape (written before given_dim existed, its model fields flat
    beside the others, without student_t_dof, conditioner_layers named lstm_layers) still resumes."""
    import shutil

    run = shutil.copytree(tiny_run[0], tmp_path / "old")
    saved = json.loads((run / "config.json").read_text())
    del saved["model"]["given_dim"], saved["train"]["root_control"], saved["corpus_sha256"]
    model = saved["train"].pop("moglow")
    del model["student_t_dof"]
    model["lstm_layers"] = model.pop("conditioner_layers")
    saved["model"]["lstm_layers"] = saved["model"].pop("conditioner_layers")
    saved["train"].update(model)  # the old flat form: hidden, tau, ... beside batch_size
    (run / "config.json").write_text(json.dumps(saved))
    assert TrainConfig.from_dict(saved["train"]).moglow.hidden == 16
    assert "model K=2, LSTM 1 x 16" in describe_path(run)  # moglow inspect reads the old name too
    train(corpus, run, overrides=["max_steps=42"], resume=True)
    assert load_checkpoint(run / "last.pt").step == 42
    resumed = json.loads((run / "config.json").read_text())["train"]
    assert resumed["moglow"]["hidden"] == 16 and "hidden" not in resumed  # saved again in the nested form
    assert "corpus_sha256" not in json.loads((run / "config.json").read_text())  # not made up on resume
    with pytest.raises(ConfigError, match="differs from the saved one in hidden;"):
        train(corpus, run, overrides=["hidden=32", "max_steps=44"], resume=True)


def test_step_batches_split_into_micro_batches_and_ranks():
    def batches(micro, rank=0, world=2, start=0, count=6):
        it = iter(StepBatchSampler(6, micro, start, rank, world))
        return [next(it) for _ in range(count)]

    whole = batches(6, count=2)
    assert whole == [list(range(0, 6)), list(range(12, 18))]  # rank 1 takes 6..11, 18..23
    assert batches(2, count=6) == [whole[0][:2], whole[0][2:4], whole[0][4:], whole[1][:2], whole[1][2:4], whole[1][4:]]
    assert not set(sum(batches(3, rank=0), [])) & set(sum(batches(3, rank=1), []))
    assert batches(3, start=1, count=2) == batches(3, count=4)[2:]  # resuming at step 1


def test_nan_loss_stops_and_keeps_the_last_checkpoint(corpus, tmp_path, monkeypatch):
    _poison_after(monkeypatch, 13)
    with pytest.raises(TrainingDiverged, match="step 13.*NaN"):
        train(corpus, tmp_path / "nan", preset="tiny", overrides=QUIET)
    ckpt = load_checkpoint(tmp_path / "nan" / "last.pt")
    assert ckpt.step == 10
    assert all(torch.isfinite(p).all() for p in ckpt.model.parameters())


# --- full body with the root as an input (FB-C) ------------------------------------------------


@pytest.fixture(scope="session")
def full_body_corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    return prepare_corpus(
        data_dir / "zeggs-067",
        tmp_path_factory.mktemp("corpus") / "zeggs-067",
        preset="full-body",
        split="val=067_Speech_2_x_1_0:50-69",
        progress=False,
    )


def test_root_control_run_follows_a_given_root(full_body_corpus, corpus, data_dir, tmp_path):
    from moglow.data.corpus import Corpus
    from moglow.motion.root import integrate_root
    from moglow.synthesis import Synthesizer

    run = tmp_path / "fbc"
    best = train(
        full_body_corpus,
        run,
        preset="tiny",
        overrides=QUIET + ["max_steps=10", "dev_sample_seconds=19"],
        root_control=True,
    )
    ckpt = load_checkpoint(best)
    assert ckpt.train_config["root_control"] and ckpt.model_config.given_dim == 3
    assert ckpt.model_config.pose_dim == ckpt.pipeline.num_features - 3
    assert "FB-C" in describe_checkpoint(best)
    dev = read_bvh(next((run / "samples").glob("*.bvh")))  # a dev sample along the true root
    fb = Corpus.load(full_body_corpus)
    true_root = fb.window(fb.segments("val")[0], 0, dev.num_frames)["motion"][:, :3]
    true_xz, _ = integrate_root(true_root * ckpt.pipeline.feature_std[:3] + ckpt.pipeline.feature_mean[:3])
    hips = dev.positions[:, 0, [0, 2]]
    assert np.ptp(true_xz, axis=0).max() > 5.0 and np.abs(hips - true_xz).max() < 40.0
    take = data_dir / "zeggs-067" / "067_Speech_2_x_1_0"
    synth = Synthesizer(best)
    generation = synth.generate(str(take.with_suffix(".wav")), seed=0, root=take.with_suffix(".bvh"))
    motion = synth.motions(generation)[0]
    xz, _ = generation.root.trajectory(motion.num_frames)
    hips = motion.positions[:, 0, [0, 2]]
    assert np.ptp(xz, axis=0).max() > 10.0 and np.abs(hips - xz).max() < 60.0  # cm: the hips follow the path
    with pytest.raises(ConfigError, match="hip-centric"):
        train(corpus, tmp_path / "upper", preset="tiny", root_control=True)
    train(full_body_corpus, tmp_path / "fbu", preset="tiny", overrides=QUIET + ["max_steps=10"])
    with pytest.raises(ConfigError, match="FB-U"):
        train(full_body_corpus, tmp_path / "fbu", resume=True, root_control=True)
    with pytest.raises(ConfigError, match=r"differs from the saved one in given_dim \(`root_control`\)"):
        train(full_body_corpus, tmp_path / "fbu", resume=True, overrides=["root_control=true", "max_steps=20"])


def test_training_stops_early_when_validation_stops_improving(corpus, tmp_path, monkeypatch, capsys):
    from moglow.describe import describe_path
    from moglow.training.callbacks import RunMonitor

    def worsening(self, trainer, pl_module):  # the best is the first validation, at step 10
        return {"nll_frame": float(trainer.global_step), "nll_dim": 0.0}

    monkeypatch.setattr(RunMonitor, "validate", worsening)
    run = tmp_path / "early"
    train(corpus, run, preset="tiny", overrides=QUIET + ["max_steps=100", "patience=2", "checkpoint_every=50"])
    assert load_checkpoint(run / "best.pt").step == 10
    assert load_checkpoint(run / "last.pt").step == 30  # two validations (20, 30) without improvement
    assert "stopping early at step 30: the validation NLL has not improved since step 10 (2 validations)" in (
        capsys.readouterr().err
    )
    assert max(step for step, _ in _losses(run)) == 29
    text = describe_path(run)
    assert "resume.pt: stopped early at step 30: the validation NLL has not improved since step 10 (patience 2)" in text
    assert f"`moglow train CORPUS --out {run} --resume --set patience=0` (or a larger patience)" in text
    # Resumed with less patience: the message counts the validations since the best, not patience.
    train(corpus, run, overrides=["patience=1"], resume=True)
    assert "stopping early at step 40: the validation NLL has not improved since step 10 (3 validations)" in (
        capsys.readouterr().err
    )
    assert load_checkpoint(run / "last.pt").step == 40


def test_the_progress_bar_counts_steps_of_the_run(corpus, tmp_path, capsys):
    train(corpus, tmp_path / "bar", preset="tiny", overrides=["max_steps=12"])
    out = capsys.readouterr().out.replace("\r", "\n")
    assert "train: 100%" in out and "12/12" in out
    assert "Epoch" not in out and "Training" not in out  # no per-epoch bars of Lightning's own


# --- precision ---------------------------------------------------------------------------------


def test_auto_precision_is_bf16_mixed_only_on_cpus_with_bf16_instructions(tmp_path, monkeypatch):
    from moglow.training import precision

    amx, avx2 = tmp_path / "amx", tmp_path / "avx2"
    amx.write_text("processor\t: 0\nflags\t\t: fpu sse avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n\n")
    avx2.write_text("processor\t: 0\nflags\t\t: fpu sse avx2 fma\n\nprocessor\t: 1\nflags\t\t: fpu sse avx2 fma\n")
    assert precision.fast_cpu_bf16(amx) and not precision.fast_cpu_bf16(avx2)
    assert not precision.fast_cpu_bf16(tmp_path / "missing")
    for fast, expected in ((True, "bf16-mixed"), (False, "32-true")):
        monkeypatch.setattr(precision, "fast_cpu_bf16", lambda fast=fast: fast)
        assert precision.resolve_precision("auto", gpu=False) == expected
        assert precision.resolve_precision("16-mixed", gpu=False) == "16-mixed"  # as given
    with pytest.raises(ConfigError, match="`precision=bf16-mixed`: this CPU has no bfloat16 instructions"):
        precision.check_precision("bf16-mixed", gpu=False)
    monkeypatch.setattr(precision, "fast_cpu_bf16", lambda: True)
    precision.check_precision("bf16-mixed", gpu=False)  # an AMX CPU runs it
    precision.check_precision("32-true", gpu=False)


def test_under_autocast_the_linear_dynamics_and_likelihood_stay_float32():
    from moglow.model.config import MoGlowConfig

    config = MoGlowConfig(num_steps=2, hidden=8, conditioner_layers=1, tau=2, lookahead=2, conditioner="mlp")
    model = MoGlow(replace_sized(config, linear_dynamics=True), generator=0)
    generator = torch.Generator().manual_seed(1)
    for parameter in [model.dynamics.weight] + [
        step.coupling.conditioner.output_layer().weight for step in model.flow.steps
    ]:
        torch.nn.init.normal_(parameter, std=0.3, generator=generator)
    motion, speech = torch.randn(3, 12, 6), torch.randn(3, 12, 4)
    full = model.log_likelihood(motion, speech, None)
    control, x = model.window_control(motion, speech, None)
    residual = model.dynamics(x, control.dynamics)[0]
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert torch.equal(model.dynamics(x, control.dynamics)[0], residual)  # exact: float32 with autocast off
        mixed = model.log_likelihood(motion, speech, None)
    assert mixed.dtype == torch.float32
    torch.testing.assert_close(mixed, full, rtol=0.02, atol=0.5)  # only the conditioners ran in bf16
    assert not torch.equal(mixed, full)


def replace_sized(config, **changes):
    from dataclasses import replace

    return replace(config, **changes).sized(6, 4, 0, 0)


@pytest.mark.parametrize(
    "setting, says",
    [("devices=0,1", "should be an int > 0"), ("precision=transformer-engine", "transformer_engine")],
)
def test_hardware_settings_lightning_refuses_are_a_config_error_naming_them(corpus, tmp_path, setting, says):
    from moglow.cli import error_message

    with pytest.raises(ConfigError, match=says) as refused:
        train(corpus, tmp_path / "run", preset="tiny", overrides=QUIET + ["accelerator=cpu", setting])
    assert f"--set {setting}" in error_message(refused.value)


def test_train_dynamics_false_keeps_the_least_squares_fit(corpus, tmp_path):
    """train_dynamics=false: the fitted linear dynamics (prediction and gate) keep their values
    however long the flow trains; trained, they move."""
    model = ["linear_dynamics=true", "speech_dynamics=true", "checkpoint_every=100"]
    states = {}
    for name, steps, trained in (("short", 10, "false"), ("frozen", 20, "false"), ("trained", 20, "true")):
        overrides = QUIET + model + [f"max_steps={steps}", f"train_dynamics={trained}"]
        train(corpus, tmp_path / name, preset="tiny", overrides=overrides)
        states[name] = _state(tmp_path / name / "last.pt")
    dynamics = [
        k for k in states["frozen"] if k.startswith("dynamics.") and k.split(".")[1] in ("weight", "bias", "gate")
    ]
    assert len(dynamics) == 3 and states["frozen"]["dynamics.weight"].abs().sum() > 0  # fitted, not zeros
    for k in dynamics:
        torch.testing.assert_close(states["frozen"][k], states["short"][k], rtol=0, atol=0)
        assert not torch.equal(states["frozen"][k], states["trained"][k])
    flow = [k for k in states["frozen"] if k.startswith("flow.") and states["frozen"][k].is_floating_point()]
    assert any(not torch.equal(states["frozen"][k], states["short"][k]) for k in flow)  # the flow learns
    with pytest.raises(ConfigError, match="train_dynamics.*linear_dynamics=true"):
        TrainConfig(train_dynamics=False)  # nothing to keep fixed


def test_selection_by_motion_prefers_the_checkpoint_whose_motion_passes(corpus, tmp_path, monkeypatch):
    """select_by=motion: best.pt is the lowest-NLL validation among those whose samples pass the
    free-running check, not the lowest NLL; the check's figures are saved with the checkpoint."""
    from moglow.training.callbacks import RunMonitor
    from moglow.training.motion_check import MotionCheck, Validation

    real = train(corpus, tmp_path / "real", preset="tiny", style="height", overrides=QUIET + ["select_by=motion"])
    metrics = load_checkpoint(real).metrics
    assert metrics["val_motion_worst_ratio"] >= 1.0 and metrics["val_motion_ordered"] in (0.0, 1.0)

    def improving(self, trainer, pl_module):  # by NLL alone the last validation (step 40) is the best
        return {"nll_frame": -float(trainer.global_step), "nll_dim": 0.0}

    def passing_at_20_and_30(self, model, nll):  # the motion passes at steps 20 and 30 only
        return Validation(nll, 1.2 if nll in (-20.0, -30.0) else 3.0, True)

    monkeypatch.setattr(RunMonitor, "validate", improving)
    monkeypatch.setattr(MotionCheck, "score", passing_at_20_and_30)
    for select_by, step in (("motion", 30), ("nll", 40)):
        run = tmp_path / select_by
        train(corpus, run, preset="tiny", overrides=QUIET + ["max_steps=40", f"select_by={select_by}"])
        assert load_checkpoint(run / "best.pt").step == step
    from moglow.data.corpus import Corpus
    from moglow.training.train import _motion_check

    for model, root_control in (("lstm", False), ("moglow", True)):  # they select by their own score
        config = TrainConfig(model=model, root_control=root_control, select_by="motion")
        assert _motion_check(Corpus.load(corpus), config) is None


def test_validation_order_of_selection_by_motion():
    from moglow.training.motion_check import Validation

    passing, better_nll_failing = Validation(1.0, 1.4, True), Validation(0.5, 1.6, True)
    assert passing.passes and not better_nll_failing.passes
    assert passing.better_than(better_nll_failing) and not better_nll_failing.better_than(passing)
    assert Validation(0.9, 1.1, True).better_than(passing)  # both pass: the lower NLL
    assert Validation(2.0, 2.0, True).better_than(Validation(1.0, 1.2, False))  # both fail: ordered first
    assert Validation(2.0, 1.55, True).better_than(better_nll_failing)  # then the smaller worst ratio
    assert passing.better_than(None)
    narrow = Validation(1.2, 1.3, True, iqr_narrower=True)
    wide = Validation(0.8, 1.1, True, iqr_narrower=False)
    assert (narrow.grade, wide.grade, better_nll_failing.grade) == (2, 1, 0)
    assert narrow.better_than(wide) and not wide.better_than(narrow)  # passing: narrow IQRs before NLL
    assert not Validation(0.1, 1.6, True, iqr_narrower=True).better_than(wide)  # failing stays failing
    assert Validation(0.7, 1.4, True, iqr_narrower=False).better_than(wide)  # same grade: the lower NLL
    assert Validation(1.0, **narrow.figures()) == Validation(1.0, 1.3, True, True)


def test_motion_check_scores_the_style_iqr_against_the_gaps_between_requests(corpus):
    """The check's style verdicts come from the realised signal: ordered medians, and IQRs
    narrower than the gaps between the requested levels (Figure 4's criterion), for the channels
    it is asked to check: requests packed closer than the signal's spread fail the IQR test."""
    from moglow.data.corpus import Corpus
    from moglow.model.config import MoGlowConfig
    from moglow.model.moglow import MoGlow
    from moglow.training.motion_check import MotionCheck

    data = Corpus.load(corpus)
    segment = data.segments("val")[0]
    window = data.window(segment, 0, segment.length)
    dims = data.dims()
    model = MoGlow(
        MoGlowConfig(
            motion_dim=dims["motion"], speech_dim=dims["speech"], style_dim=1, num_steps=2, hidden=8, tau=2, lookahead=2
        ),
        generator=0,
    ).eval()
    percentiles = data.manifest["style"]["percentiles"]["height"]
    packed = [percentiles["50"] - 1e-3, percentiles["50"], percentiles["50"] + 1e-3]
    close = MotionCheck(data.pipeline, window["speech"], window["motion"], {"height": packed}, (0, 1), ["height"])
    scored = close.score(model, -1.0)
    assert not scored.iqr_narrower and scored.nll == -1.0 and scored.grade < 2
    unchecked = MotionCheck(data.pipeline, window["speech"], window["motion"], {"height": packed}, (0, 1), [])
    assert unchecked.score(model, -1.0).iqr_narrower  # a channel held to its order only


def test_motion_check_repeats_the_speech_and_the_worst_pass_counts(corpus, monkeypatch):
    """motion_check_seconds: the speech is repeated back to back until the samples are that long,
    and each pass is scored against the truth: motion that is the truth for 20 s and jitters
    after passes a single pass and fails the long check."""
    import moglow.training.motion_check as motion_check
    from moglow.data.corpus import Corpus

    data = Corpus.load(corpus)
    segment = data.segments("val")[0]
    window = data.window(segment, 0, segment.length)
    truth, frames = np.asarray(window["motion"], dtype=np.float32), segment.length
    asked = []

    def truth_then_jitter(model, speech, style, start, seeds, frames=None):
        asked.append(len(speech))
        passes = len(speech) // len(truth)
        jitter = np.random.default_rng(0).normal(0.0, 0.5, truth.shape).astype(np.float32)
        take = np.concatenate([truth] + [truth + jitter] * (passes - 1))
        return torch.from_numpy(take).expand(len(seeds), -1, -1)  # (B, T, Dm), as sample returns

    monkeypatch.setattr(motion_check, "sample", truth_then_jitter)
    model = type("Stub", (), {"frame_flow": lambda self: None})()
    seconds = 2.5 * frames / data.fps  # three passes
    once = motion_check.MotionCheck(data.pipeline, window["speech"], truth, {}, (0,))
    long = motion_check.MotionCheck(data.pipeline, window["speech"], truth, {}, (0,), seconds=seconds)
    single = once.score(model, -1.0)
    assert single.worst_ratio == pytest.approx(1.0) and single.passes
    scored = long.score(model, -1.0)
    assert asked[-1] == 3 * frames and not scored.passes and scored.worst_ratio > motion_check.RATIO_LIMIT
    with pytest.raises(ConfigError, match="motion_check_seconds"):
        TrainConfig(motion_check_seconds=-1.0)


def _small_model_and_validation(corpus):
    """An untrained small MG-H, the corpus and its validation window."""
    from moglow.data.corpus import Corpus
    from moglow.model.config import MoGlowConfig

    data = Corpus.load(corpus)
    segment = data.segments("val")[0]
    window = data.window(segment, 0, segment.length)
    dims = data.dims()
    config = MoGlowConfig(
        motion_dim=dims["motion"], speech_dim=dims["speech"], style_dim=1, num_steps=2, hidden=8, tau=2, lookahead=2
    )
    return MoGlow(config, generator=0).eval(), data, window


def test_temperatures_per_sample_and_the_sampling_scale(corpus):
    """A rollout takes one temperature per sample (each sample as if sampled alone at its own),
    and a model's sampling_scale multiplies every temperature."""
    model, data, window = _small_model_and_validation(corpus)
    speech, start = torch.from_numpy(window["speech"][:60]), torch.zeros(model.config.motion_dim)
    style = torch.zeros(60, 1)
    both = sample(model, speech, style, start, [0, 1], temperature=[0.5, 1.0])
    torch.testing.assert_close(both[0], sample(model, speech, style, start, [0], temperature=0.5)[0])
    torch.testing.assert_close(both[1], sample(model, speech, style, start, [1], temperature=1.0)[0])
    model.sampling_scale = 0.5  # scale 0.5 at temperature 1 is temperature 0.5 at scale 1
    torch.testing.assert_close(sample(model, speech, style, start, [0])[0], both[0])
    torch.testing.assert_close(sample(model, speech, style, start, [1], temperature=2.0)[0], both[1])


def test_calibration_finds_the_scale_at_which_the_samples_move_like_the_truth(corpus):
    """A truth sampled by the model itself at prior scale 0.7 (another seed): the calibration
    recovers 0.7 from the kinematics, whatever the model's sampling_scale was before."""
    from moglow.training.motion_check import SCALES, MotionCheck

    model, data, window = _small_model_and_validation(corpus)
    speech = torch.from_numpy(window["speech"])
    height = data.manifest["style"]["percentiles"]["height"]
    levels = [height[q] for q in ("15", "50", "85")]
    start = torch.from_numpy(data.pipeline.transform(data.pipeline.mean_pose())[0])
    style = torch.full((len(speech), 1), float(levels[1]))
    truth = sample(model, speech, style, start, [99], temperature=0.7)[0].numpy()
    check = MotionCheck(data.pipeline, window["speech"], truth, {"height": levels}, (0, 1))
    scale, ratios = check.calibrate(model)
    assert list(ratios) == list(SCALES) and ratios[0.4] < 1 < ratios[1.2]
    assert scale == pytest.approx(0.7, abs=0.06)
    model.sampling_scale = 2.0
    assert check.calibrate(model)[0] == pytest.approx(scale, abs=1e-6)  # absolute scales


def test_a_calibrated_run_writes_its_sampling_scale_into_best_pt(corpus, tmp_path):
    run = tmp_path / "calibrated"
    settings = ["max_steps=20", "select_by=motion", "calibrate_temperature=true", "dev_samples=0"]
    best = train(corpus, run, preset="tiny", style="height", overrides=QUIET + settings)
    scale = load_checkpoint(best).model.sampling_scale
    assert 0.4 <= scale <= 1.2 and scale != 1.0
    assert load_checkpoint(run / "last.pt").model.sampling_scale == 1.0  # only best.pt is calibrated
    assert f"prior scale {scale:.3g} at temperature 1 (calibrated" in describe_checkpoint(best)
    d = torch.load(best, weights_only=True)
    d["sampling_scale"] = -1.0
    torch.save(d, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="sampling_scale -1.0 is not a positive number"):
        load_checkpoint(tmp_path / "bad.pt")
    del d["sampling_scale"]  # a checkpoint from before calibration
    torch.save(d, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt").model.sampling_scale == 1.0
    import soundfile as sf

    from moglow.synthesis import synthesize_to_dir

    rng = np.random.default_rng(0)
    sf.write(tmp_path / "speech.wav", 0.1 * rng.standard_normal(32000) * (np.arange(32000) % 8000 < 5000), 16000)
    calibrated = synthesize_to_dir(best, tmp_path / "speech.wav", tmp_path / "a", samples=1, seed=2)
    as_before = synthesize_to_dir(
        tmp_path / "old.pt", tmp_path / "speech.wav", tmp_path / "b", samples=1, seed=2, temperature=scale
    )
    assert calibrated[0].read_bytes() == as_before[0].read_bytes()  # temperature 1 samples at the scale, once
    assert json.loads(calibrated[-1].read_text())["sampling_scale"] == pytest.approx(scale)
    assert f"temperature 1 (prior scale {scale:g} at temperature 1)" in describe_path(tmp_path / "a")
    assert load_checkpoint(best).metrics["val_sampling_scale"] == pytest.approx(scale)
    from moglow.data.corpus import Corpus
    from moglow.training.train import _motion_check

    by_nll = TrainConfig(select_by="nll", calibrate_temperature=True)
    assert _motion_check(Corpus.load(corpus), by_nll) is not None  # calibrated whatever selects best.pt
    assert _motion_check(Corpus.load(corpus), TrainConfig(model="lstm", calibrate_temperature=True)) is None


def test_style_overrides_set_the_model_of_the_runs_with_that_channel():
    from dataclasses import replace

    config = apply_overrides(preset_config("cpu-small"), ["style.radius.dynamics_style_interaction=true"])
    assert config.style_overrides["radius"] == {"speech_dynamics": False, "dynamics_style_interaction": True}
    for style, expected in ((("symmetry",), True), (("radius",), True), (("speed",), False), ((), False)):
        assert replace(config, style=style).model_config(45, 27, len(style)).dynamics_style_interaction is expected
    paper = replace(preset_config("paper"), style=("symmetry",), style_overrides=config.style_overrides)
    assert not paper.model_config(45, 27, 1).dynamics_style_interaction  # no linear dynamics: no interaction


def test_a_style_scale_needs_the_speech_drive():
    from dataclasses import replace

    config = preset_config("cpu-small")
    for style, expected in ((("speed",), True), (("height",), False), ((), False), (("speed", "radius"), False)):
        assert replace(config, style=style).model_config(45, 27, len(style)).dynamics_style_scale is expected
    plain = apply_overrides(replace(config, style=("speed",)), ["speech_dynamics=false"])
    assert not plain.model_config(45, 27, 1).dynamics_style_scale  # no speech drive: no scale gate
    back = apply_overrides(replace(config, style=("radius",)), ["style.radius.speech_dynamics=true"])
    assert back.model_config(45, 27, 1).speech_dynamics


def test_style_overrides_are_checked():
    from dataclasses import replace

    with pytest.raises(ConfigError, match="style.CHANNEL.FIELD"):
        apply_overrides(preset_config("cpu-small"), ["style.radius.batch_size=3"])
    with pytest.raises(ConfigError, match="style.radius.speech_dynamics=false"):
        apply_overrides(preset_config("cpu-small"), ["no_speech_dynamics_styles=radius"])
    clash = apply_overrides(
        replace(preset_config("cpu-small"), style=("radius", "height")), ["style.height.speech_dynamics=true"]
    )
    with pytest.raises(ConfigError, match="'radius' sets speech_dynamics = False and 'height' sets True"):
        clash.model_config(45, 27, 2)
