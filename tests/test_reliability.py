"""The fault probe's cases (issue 16, Reliability): locked folders, tampered corpora, killed runs,
full disks, crafted sizes, wrong successes and messages, durable logs, long speech."""

from __future__ import annotations

import csv
import errno
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from test_corpus import synthetic_corpus

from moglow.cli import main
from moglow.data.corpus import Corpus
from moglow.data.npz import save_npz
from moglow.errors import ConfigError, CorpusError, WriteError
from moglow.folderlock import acquire, folder_lock, lock_path, release, remove_leftovers
from moglow.safenames import is_plain_name, safe_stem
from moglow.training.train import train

QUIET = ["progress_bar=false"]
SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.fixture(scope="module")
def corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    return prepare_corpus(data_dir / "zeggs-9j", tmp_path_factory.mktemp("corpus") / "zeggs-9j", progress=False)


def _holder(folder: Path) -> subprocess.Popen:
    """Another process that takes the lock of `folder` and waits (until killed)."""
    code = (
        "import sys, time; from pathlib import Path; from moglow.folderlock import acquire; "
        "acquire(Path(sys.argv[1]), 'train'); print('held', flush=True); time.sleep(120)"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(folder)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": SRC},
    )
    assert proc.stdout.readline().strip() == "held"
    return proc


# --- 6. one writer per folder ------------------------------------------------------------------


def test_a_second_train_or_prepare_into_a_held_folder_exits_2_naming_it(corpus, data_dir, tmp_path, capsys):
    run = tmp_path / "run"
    holder = _holder(run)
    try:
        assert main(["train", str(corpus), "--out", str(run), "--preset", "tiny"]) == 2
        err = capsys.readouterr().err
        assert (
            f"moglow train: error: {run}: another `moglow train` (process {holder.pid}) is writing this folder" in err
        )
        assert "Traceback" not in err and not run.exists()
        with pytest.raises(ConfigError, match=rf"{run}: another `moglow train` \(process {holder.pid}\)"):
            acquire(run, "prepare")
    finally:
        holder.kill()
        holder.wait()
    # the holder was killed (kill -9): its lock is stale and the next writer takes it over
    assert lock_path(run).is_file()
    with folder_lock(run, "train"):
        assert json.loads(lock_path(run).read_text())["pid"] == os.getpid()
    assert not lock_path(run).exists()

    target = tmp_path / "corpus"
    holder = _holder(target)
    try:
        with pytest.raises(ConfigError, match=rf"{target}: another `moglow train` \(process {holder.pid}\)"):
            from moglow.data.prepare import prepare_corpus

            prepare_corpus(data_dir / "zeggs-9j", target, progress=False)
    finally:
        holder.kill()
        holder.wait()
    assert not target.exists()


def test_a_lock_is_taken_once_and_released_by_its_owner_only(tmp_path):
    folder = tmp_path / "f"
    path = acquire(folder, "train")
    with pytest.raises(ConfigError, match="another `moglow train`"):
        acquire(folder, "train")  # the same process twice: still one writer
    path.write_text(json.dumps({"pid": os.getpid() + 1_000_000, "host": "elsewhere", "command": "prepare"}))
    release(path)  # not ours: kept
    with pytest.raises(ConfigError, match=r"another `moglow prepare` \(process \d+ on elsewhere\)"):
        acquire(folder, "train")  # another machine's pid cannot be checked: held
    path.unlink()
    release(acquire(folder, "train"))
    assert not path.exists()


def test_the_next_owner_removes_what_killed_writers_left(tmp_path):
    folder = tmp_path / "run"
    (folder / "samples").mkdir(parents=True)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    orphans = [folder / f".last.pt.{pid}.tmp", folder / "samples" / f".step0000010_a_0s.bvh.{pid}.tmp"]
    for p in orphans:
        p.write_text("cut short")
    live = folder / f".config.json.{os.getpid()}.tmp"  # a live process's write in progress: kept
    live.write_text("{}")
    staging = tmp_path / ".run.partial-abc123"
    (staging / "arrays").mkdir(parents=True)
    other = tmp_path / ".runs.partial-abc123"  # another folder's staging: kept
    other.mkdir()
    assert sorted(remove_leftovers(folder)) == sorted(orphans + [staging])
    assert live.exists() and other.exists() and not staging.exists()


# --- 7. tampered corpora -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("files", "arrays/../../../x.npz"),
        ("files", "/etc/x.npz"),
        ("files", "x.npz"),
        ("take", "../../escape"),
        ("take", ".hidden"),
    ],
)
def test_a_manifest_reaching_outside_its_corpus_is_refused(tmp_path, field, value):
    _, manifest = synthetic_corpus(tmp_path, {"a": (10, "train")})
    if field == "files":
        manifest["files"] = {value: manifest["files"]["arrays/a.npz"]}
        manifest["segments"][0]["file"] = value
    else:
        manifest["segments"][0]["take"] = value
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    kind = "files entry" if field == "files" else "segment take"
    with pytest.raises(
        CorpusError,
        match=rf"manifest\.json: {kind} '{value}' is not a plain file name inside the "
        r"corpus .*re-run `moglow prepare`",
    ):
        Corpus.load(tmp_path)


def test_output_names_from_take_names_stay_in_their_folder():
    assert (
        safe_stem("../../x y_3s") == "_.._x_y_3s" and safe_stem("001_Neutral_0_x_1_0_12s") == "001_Neutral_0_x_1_0_12s"
    )
    assert safe_stem("..") == "_" and is_plain_name(safe_stem("a/b\\c:d"))
    assert not any(is_plain_name(n) for n in ("", ".", "..", "a/b", "..\\x", ".x", " x"))


# --- 12. messages that name the right thing ------------------------------------------------------


def test_nan_in_a_corpus_array_names_the_array_file(tmp_path):
    _, manifest = synthetic_corpus(tmp_path, {"a": (10, "train")})
    data = {k: np.zeros((10, len(manifest["features"][k])), np.float32) for k in manifest["features"]}
    data["speech"][4, 1] = np.nan
    save_npz(tmp_path / "arrays" / "a.npz", data)
    with pytest.raises(
        CorpusError,
        match=r"arrays/a\.npz: its speech array holds 1 NaN or infinite values \(the "
        r"first at frame 4\); the corpus is damaged",
    ):
        Corpus.load(tmp_path)


# --- 9. full disks ------------------------------------------------------------------------------


def _full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_during_train_names_the_file_and_keeps_the_run(corpus, tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    train(corpus, run, preset="tiny", overrides=QUIET + ["max_steps=10"])
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    monkeypatch.setattr(torch, "save", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("unexpected pos 704 vs 598")))
    assert (
        main(
            [
                "train",
                str(corpus),
                "--out",
                str(run),
                "--resume",
                "--set",
                "max_steps=20",
                "--set",
                "progress_bar=false",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert f"moglow train: error: {run / 'best.pt'}: cannot be written (the write failed with " in err
    assert (
        f"MiB free on its disk: is the disk full?); best.pt is as it was before. The run's other files in "
        f"{run} are intact: free some space, then continue it (--resume)" in err
    )
    after = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    assert after.keys() == before.keys() | {"config.json"} and after["best.pt"] == before["best.pt"]
    assert after["resume.pt"] == before["resume.pt"] and after["last.pt"] == before["last.pt"]
    monkeypatch.undo()
    monkeypatch.setattr("moglow.training.train.Path.write_text", _full_disk)
    with pytest.raises(
        WriteError,
        match=rf"{run / 'config.json'}: cannot be written \(No space left on device\); "
        r"config\.json is as it was before",
    ):
        train(corpus, run, resume=True, overrides=["max_steps=20"])
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]


def test_a_full_disk_during_prepare_leaves_nothing(data_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("moglow.data.prepare.save_npz", _full_disk)
    out = tmp_path / "corpus"
    assert main(["prepare", str(data_dir / "zeggs-9j"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert (
        "cannot be written (No space left on device). The partial corpus was removed and "
        f"{out} is not created: free some space and run `moglow prepare` again" in err
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# --- 9, 10. sizes that cannot fit, sizes a file does not hold ----------------------------------------


def test_sizes_that_cannot_fit_are_refused_before_allocating(corpus, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", str(corpus), "--out", str(run), "--preset", "tiny", "--set", "hidden=10000000"]) == 2
    err = capsys.readouterr().err
    assert (
        "moglow train: error: --preset / --set: num_steps=2, hidden=10000000, conditioner_layers=1 make a model of at least"
        in err
        and "GiB to train (weights, gradients, Adam), more than this machine's" in err
    )
    assert not run.exists()
    # the same sizes edited into a run's config.json
    train(corpus, run, preset="tiny", overrides=QUIET + ["max_steps=10"])
    saved = json.loads((run / "config.json").read_text())
    saved["train"]["lstm_layers"] = 1_000_000  # the old name of conditioner_layers, as older runs saved it
    (run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(
        ConfigError,
        match=rf"{run / 'config.json'} \(edited\?\): num_steps=2, hidden=16, "
        r"conditioner_layers=1000000 make 2,000,000 conditioner layers, more than the "
        r"10,000 moglow builds",
    ):
        train(corpus, run, resume=True, overrides=["max_steps=20"])
    saved["train"].update(lstm_layers=1, hidden=2_000_000)
    (run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(
        ConfigError,
        match=rf"{run / 'config.json'} \(edited\?\): num_steps=2, hidden=2000000, "
        r"conditioner_layers=1 make a model of at least",
    ):
        train(corpus, run, resume=True, overrides=["max_steps=20"])


@pytest.fixture
def saved_checkpoint(tmp_path):
    from synthesis_checkpoints import tiny_checkpoint

    from moglow.formats.checkpoint import checkpoint_dict

    ckpt = tiny_checkpoint("upper")
    d = checkpoint_dict(
        ckpt.model, ckpt.pipeline.to_dict(), ckpt.speech_config.to_dict(), ckpt.style, ckpt.train_config, step=0
    )
    return tmp_path / "model.pt", d


@pytest.mark.parametrize(
    "field, value", [("conditioner_layers", 1_000_000), ("num_steps", 10_000_000), ("hidden", 100_000)]
)
def test_a_checkpoint_asking_for_more_weights_than_it_holds_is_refused_at_once(saved_checkpoint, capsys, field, value):
    path, d = saved_checkpoint
    d["model_config"][field] = value
    torch.save(d, path)
    for command in (["inspect", str(path)], ["synthesize", str(path), str(path), "--out", str(path.parent / "o")]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert f"{path}: model_config asks for " in err and f"{field}={value}" in err
        assert "weights, but the file holds" in err and "the file was edited or damaged" in err


def test_nan_weights_are_refused_naming_the_checkpoint(saved_checkpoint, data_dir, capsys):
    path, d = saved_checkpoint
    name = next(k for k in d["state_dict"] if k.endswith("out.weight"))
    d["state_dict"][name][0, 0] = float("nan")
    torch.save(d, path)
    wav = data_dir / "zeggs-9j" / "001_Neutral_0_x_1_0.wav"
    for command in (["inspect", str(path)], ["synthesize", str(path), str(wav), "--out", str(path.parent / "o")]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert (
            f"{path}: 1 weight tensor(s) hold NaN or infinite values (the first: {name}); the training that "
            "saved it diverged" in err
        )
    assert not (path.parent / "o").exists()


# --- 12. messages that name the right thing (continued) -------------------------------------------


def test_a_negative_lr_is_named_as_lr(corpus, tmp_path):
    with pytest.raises(
        ConfigError,
        match=r"train config field 'lr' = -1\.0: must be > 0 \(a learning rate, e\.g\. "
        r"`lr=2e-3`\)",
    ):
        train(corpus, tmp_path / "run", preset="tiny", overrides=["lr=-1"])
    with pytest.raises(ConfigError, match=r"lr_floor = 0\.5 \(the floor of the decay\) must not exceed lr = 0\.1"):
        train(corpus, tmp_path / "run", preset="tiny", overrides=["lr=0.1", "lr_floor=0.5"])


class _Stranger:  # what a crafted file pickles
    pass


def test_refused_pickles_never_suggest_weights_only_false(saved_checkpoint, tmp_path, capsys):
    from moglow.training.resume import load_resume_state

    path, d = saved_checkpoint
    torch.save({**d, "extra": _Stranger()}, path)
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    assert "is not loaded for safety" in err and "weights_only" not in err
    with pytest.raises(Exception) as info:
        load_resume_state(path)
    assert "is not loaded, for safety" in str(info.value) and "weights_only" not in str(info.value)
    assert "trust" not in str(info.value)
    _, manifest = synthetic_corpus(tmp_path / "c", {"a": (10, "train")})
    array = tmp_path / "c" / "arrays" / "a.npz"
    np.savez(
        array,
        motion=np.array([_Stranger()] * 10, dtype=object),
        speech=np.zeros((10, 2), np.float32),
        style=np.zeros((10, 1), np.float32),
    )
    manifest["files"]["arrays/a.npz"]["bytes"] = array.stat().st_size
    (tmp_path / "c" / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(
        CorpusError,
        match=r"a\.npz: holds Python objects, which moglow corpora never do, and is not "
        r"loaded, for safety",
    ) as info:
        Corpus.load(tmp_path / "c")
    assert "allow_pickle" not in str(info.value)


@pytest.mark.parametrize("conditioner", ["lstm", "gru", "mlp"])
@pytest.mark.parametrize("layers", [1, 3])
def test_the_size_bound_never_exceeds_a_real_model(conditioner, layers):
    from moglow.model.config import MoGlowConfig
    from moglow.model.moglow import MoGlow
    from moglow.model.size import min_parameters

    config = MoGlowConfig(
        motion_dim=12,
        speech_dim=5,
        style_dim=1,
        tau=2,
        lookahead=3,
        num_steps=3,
        hidden=24,
        conditioner_layers=layers,
        conditioner=conditioner,
    )
    actual = sum(p.numel() for p in MoGlow(config).parameters())
    assert 0.1 * actual <= min_parameters(config) <= actual  # a lower bound, within a factor of 10


# --- 13. a durable training log ------------------------------------------------------------------


def _log_rows(run: Path) -> list[dict]:
    with open(run / "logs" / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


class _Killed(BaseException):
    """Stands for a kill -9 at one exact point."""


def test_a_run_killed_after_its_checkpoint_resumes_without_gaps_or_duplicates(corpus, tmp_path, monkeypatch):
    from moglow.training.csvlog import RunCSVLogger

    common = QUIET + ["checkpoint_every=10", "val_every=10", "log_every=1"]
    straight = train(corpus, tmp_path / "straight", preset="tiny", overrides=common + ["max_steps=20"]).parent
    run = tmp_path / "run"
    real = RunCSVLogger.log_metrics

    def killed_at_step_9(self, metrics, step=None):  # after resume.pt of step 10, before its training row
        if step == 9 and "loss" in metrics:
            raise _Killed
        real(self, metrics, step)

    monkeypatch.setattr(RunCSVLogger, "log_metrics", killed_at_step_9)
    with pytest.raises(_Killed):
        train(corpus, run, preset="tiny", overrides=common + ["max_steps=20"])
    monkeypatch.undo()
    assert [int(r["step"]) for r in _log_rows(run) if r["loss"]] == list(range(9))
    with open(run / "logs" / "metrics.csv", "a") as f:
        f.write("9,0.12")  # and a row cut short by the kill
    train(corpus, run, resume=True)
    rows, expected = _log_rows(run), _log_rows(straight)
    assert [(r["step"], bool(r["loss"])) for r in rows] == [(r["step"], bool(r["loss"])) for r in expected]
    for got, want in zip(rows, expected):
        for key in ("loss", "val/nll_frame"):
            if want[key]:
                assert float(got[key]) == pytest.approx(float(want[key]), rel=1e-5), (got["step"], key)


# --- 11. wrong successes -------------------------------------------------------------------------


def test_converting_a_bvh_without_frames_is_refused(data_dir, tmp_path, capsys):
    from moglow.motion.bvh import read_bvh, write_bvh

    motion = read_bvh(data_dir / "zeggs-9j" / "001_Neutral_0_x_1_0.bvh")
    empty = tmp_path / "empty.bvh"
    write_bvh(motion.slice(0, 0), empty)
    assert main(["convert", str(empty), str(tmp_path / "out.bvh"), "--fps", "20"]) == 2
    assert (
        f"{empty}: holds no frames (Frames: 0), so there is nothing to convert and no file was written"
        in capsys.readouterr().err
    )
    assert not (tmp_path / "out.bvh").exists()


def test_a_style_csv_shorter_than_its_take_warns_naming_the_file(tmp_path):
    from moglow.style.channels import read_style_csv

    path = tmp_path / "take.csv"
    path.write_text("time,energy\n0,1\n1,2\n2,3\n")
    table = read_style_csv(path)
    times = np.arange(400) / 20.0  # a 20 s take
    with pytest.warns(
        UserWarning,
        match=rf"{path}: its rows cover 0\.00-2\.00 s but the take runs 0\.00-19\.95 s; "
        r"'energy' is held flat at its first or last value for 90% of the take",
    ):
        values = table.at("energy", times)
    assert values[-1] == 3.0
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table.at("energy", np.arange(41) / 20.0)  # covered (to half a frame): no warning


def test_a_root_path_far_beyond_any_take_is_refused(tmp_path):
    from moglow.synthesis.root_path import read_root_csv

    path = tmp_path / "path.csv"
    path.write_text("time,x,z,heading\n0,0,0,0\n1,1e30,0,0\n")
    with pytest.raises(ConfigError, match=rf"{path}: column x holds 1e\+30 \(data row 2\), beyond \+-1e\+06"):
        read_root_csv(path, 20.0)
    path.write_text("time,x,z,heading\n0,0,0,0\n1,150,-20,1e9\n")
    with pytest.raises(ConfigError, match=r"column heading holds 1e\+09"):
        read_root_csv(path, 20.0)
    path.write_text("time,x,z,heading\n0,0,0,0\n1,150,-20,720\n")
    assert read_root_csv(path, 20.0).num_frames == 21


def _limit_file_size(limit_bytes: int):
    """A preexec_fn: files of the child (and its ffmpeg) cannot grow past `limit_bytes`, as on a
    full disk (writes fail with EFBIG instead of the process being killed)."""
    import resource

    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return apply


def test_a_full_disk_during_render_names_the_video_and_leaves_nothing(data_dir, tmp_path):
    from moglow.motion.bvh import read_bvh, write_bvh

    clip = tmp_path / "clip.bvh"
    write_bvh(read_bvh(data_dir / "zeggs-9j" / "001_Neutral_0_x_1_0.bvh").slice(0, 120), clip)
    out = tmp_path / "videos" / "clip.mp4"
    r = subprocess.run(
        [sys.executable, "-m", "moglow.cli", "render", str(clip), "--out", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": SRC},
        preexec_fn=_limit_file_size(20_000),
        timeout=300,
    )
    assert r.returncode == 2, r.stderr
    assert f"moglow render: error: {out}: cannot be written (ffmpeg: " in r.stderr and "Traceback" not in r.stderr
    assert "; the partial file was removed and clip.mp4 was not changed" in r.stderr
    assert list(out.parent.iterdir()) == []


# --- 14. long speech, absurd requests ------------------------------------------------------------


def _long_wav(path: Path, seconds: float, rate: int) -> Path:
    import soundfile as sf

    t = np.arange(int(seconds * rate)) / rate
    audio = 0.2 * np.sin(2 * np.pi * 180 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 0.3 * t))
    sf.write(path, audio.astype(np.float32), rate, subtype="PCM_16")
    return path


def test_long_speech_streams_from_its_file_in_bounded_memory_and_equals_the_offline_result(tmp_path, capsys):
    import tracemalloc

    from synthesis_checkpoints import tiny_checkpoint

    from moglow.audio import load_wav
    from moglow.synthesis import Synthesizer

    synthesizer = Synthesizer(tiny_checkpoint("upper", style=False))
    wav = _long_wav(tmp_path / "long.wav", 300.0, 48000)  # 5 min: 58 MB as float32 samples
    tracemalloc.start()
    try:
        streamed = synthesizer.generate(wav, samples=1, seed=3)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert streamed.motion.shape[1] == 6000 and peak < 25e6, peak  # blocks, features and poses only
    assert "synthesize 5:00 min x 1 sample" in capsys.readouterr().err  # the bar with the time left
    offline = synthesizer.generate(load_wav(wav), samples=1, seed=3)
    np.testing.assert_allclose(streamed.speech, offline.speech, atol=1e-4)
    np.testing.assert_allclose(streamed.motion, offline.motion, atol=1e-3)
    capsys.readouterr()
    synthesizer.generate(_long_wav(tmp_path / "short.wav", 3.0, 16000))
    assert "synthesize" not in capsys.readouterr().err  # short speech: no bar


def test_long_speech_at_relative_levels_takes_the_whole_files_level(tmp_path):
    """A long file streamed block by block takes the level of the whole file (a first pass),
    so its features equal those of the file featurised in one piece."""
    from synthesis_checkpoints import tiny_checkpoint

    from moglow.audio import SpeechFeatureConfig, load_wav
    from moglow.audio.features import DEFAULT_LEVEL_RANGE
    from moglow.synthesis import Synthesizer

    relative = SpeechFeatureConfig(level_range=DEFAULT_LEVEL_RANGE)
    synthesizer = Synthesizer(tiny_checkpoint("upper", style=False, speech=relative))
    wav = _long_wav(tmp_path / "long.wav", 75.0, 16000)
    streamed = synthesizer.generate(wav, samples=1, seed=3)
    offline = synthesizer.generate(load_wav(wav), samples=1, seed=3)
    assert streamed.speech_level == pytest.approx(offline.speech_level, abs=1e-5)
    np.testing.assert_allclose(streamed.speech, offline.speech, atol=1e-4)
    np.testing.assert_allclose(streamed.motion, offline.motion, atol=1e-3)


def test_absurd_sample_counts_are_refused_with_the_limit_and_why(tmp_path, monkeypatch, capsys, saved_checkpoint):
    path, d = saved_checkpoint
    torch.save(d, path)
    wav = _long_wav(tmp_path / "speech.wav", 2.0, 16000)
    assert main(["synthesize", str(path), str(wav), "--out", str(tmp_path / "o"), "--samples", "100000"]) == 2
    err = capsys.readouterr().err
    assert "--samples 100000: at most 1000 per call, since each sample is a sequence of the batch" in err
    assert "run several calls with other --seed values" in err and not (tmp_path / "o").exists()
    monkeypatch.setattr("moglow.synthesis.long_speech.memory_bytes", lambda: 2**20)
    assert main(["synthesize", str(path), str(wav), "--out", str(tmp_path / "o"), "--samples", "50"]) == 2
    assert "--samples 50: 50 samples of 40 frames need about" in capsys.readouterr().err


def test_the_other_ranks_of_a_multi_process_run_work_under_rank_0s_lock(tmp_path, monkeypatch):
    folder = tmp_path / "run"
    with folder_lock(folder, "train") as held:
        monkeypatch.setenv("LOCAL_RANK", "1")  # what Lightning sets in the processes it launches
        with folder_lock(folder, "train") as other:
            assert other is None and held.is_file()
        monkeypatch.setenv("LOCAL_RANK", "0")
        with pytest.raises(ConfigError, match="another `moglow train`"):
            acquire(folder, "train")


# --- kill -9 at the two exact points the probe found (real SIGKILL, in a child process) -----------

_KILL_AT = """
import os, signal, sys
from pathlib import Path
import lightning.pytorch as pl
from moglow.training.csvlog import RunCSVLogger
from moglow.training.train import train

point = sys.argv[3]
if point == "before-resume":  # after the first last.pt, before the first resume.pt
    pl.Trainer.save_checkpoint = lambda self, *a, **k: os.kill(os.getpid(), signal.SIGKILL)
else:  # after resume.pt of step 10, before Lightning logs that step's training row
    real = RunCSVLogger.log_metrics
    def log_metrics(self, metrics, step=None):
        if step == 9 and "loss" in metrics:
            os.kill(os.getpid(), signal.SIGKILL)
        real(self, metrics, step)
    RunCSVLogger.log_metrics = log_metrics
train(sys.argv[1], Path(sys.argv[2]), preset="tiny", overrides=sys.argv[4:])
"""


def _killed_run(corpus: Path, run: Path, point: str, overrides: list[str]) -> None:
    r = subprocess.run(
        [sys.executable, "-c", _KILL_AT, str(corpus), str(run), point, *overrides],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": SRC},
        timeout=600,
    )
    assert r.returncode == -signal.SIGKILL, r.stderr[-2000:]


@pytest.mark.slow
def test_runs_killed_9_at_a_checkpoint_restart_or_resume_as_if_never_killed(corpus, tmp_path, capsys):
    from moglow.errors import CheckpointError

    common = QUIET + ["checkpoint_every=10", "val_every=10", "log_every=1", "max_steps=20"]
    straight = train(corpus, tmp_path / "straight", preset="tiny", overrides=common).parent
    first = tmp_path / "first"
    _killed_run(corpus, first, "before-resume", common)
    assert (first / "last.pt").is_file() and not (first / "resume.pt").exists() and lock_path(first).is_file()
    with pytest.raises(CheckpointError, match="the run stopped while saving its first checkpoint"):
        train(corpus, first, resume=True)
    train(corpus, first, preset="tiny", overrides=common)
    gap = tmp_path / "gap"
    _killed_run(corpus, gap, "after-resume", common)
    train(corpus, gap, resume=True)
    for run in (first, gap):
        assert [(r["step"], r["loss"] != "") for r in _log_rows(run)] == [
            (r["step"], r["loss"] != "") for r in _log_rows(straight)
        ]
        assert not lock_path(run).exists() and not list(run.rglob(".*.tmp"))
