"""The second fault probe (issue 24): bad inputs give one clear message and exit 2, every read is
bounded before it allocates, bad data never gives a wrong success, locks and full disks."""

from __future__ import annotations

import errno
import json
import os
import shutil
import struct
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from moglow.cli import main
from moglow.errors import ConfigError, MoglowError, WriteError
from moglow.folderlock import folder_lock, lock_path
from moglow.formats.jsonfile import loads, nesting_depth, read_json

TAKE = "001_Neutral_0_x_1_0"


@pytest.fixture(scope="module")
def corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    return prepare_corpus(data_dir / "zeggs-9j", tmp_path_factory.mktemp("corpus") / "c", progress=False)


@pytest.fixture
def checkpoint(tmp_path):
    from synthesis_checkpoints import tiny_checkpoint

    from moglow.formats.checkpoint import checkpoint_dict

    ckpt = tiny_checkpoint("upper")
    d = checkpoint_dict(
        ckpt.model, ckpt.pipeline.to_dict(), ckpt.speech_config.to_dict(), ckpt.style, ckpt.train_config, step=0
    )
    return tmp_path / "model.pt", d


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _deep_bvh(path: Path, depth: int) -> Path:
    lines = [
        "HIERARCHY",
        "ROOT Hips",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
    ]
    for i in range(1, depth):
        lines += [f"JOINT J{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Yrotation Xrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * depth + ["MOTION", "Frames: 2", "Frame Time: 0.05"]
    row = " ".join(["0"] * (6 + 3 * (depth - 1)))
    path.write_text("\n".join(lines + [row, row]) + "\n")
    return path


def _edited_bvh(data_dir, tmp_path, old: str, new: str, name: str = "edited.bvh") -> Path:
    text = (data_dir / "zeggs-9j" / f"{TAKE}.bvh").read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


# --- tracebacks: each one clear message, exit 2 -------------------------------------------------


def test_bad_frame_times_and_deep_hierarchies_are_one_clear_message(data_dir, tmp_path, capsys):
    bvh = data_dir / "zeggs-9j" / f"{TAKE}.bvh"
    frame_time = next(line for line in bvh.read_text().splitlines() if line.startswith("Frame Time"))
    for value in ("1e30", "1e-30"):
        edited = _edited_bvh(data_dir, tmp_path, frame_time, f"Frame Time: {value}")
        assert main(["convert", str(edited), str(tmp_path / "o.bvh"), "--fps", "20"]) == 2
        assert f"Frame Time must be 0.0001 to 10 seconds (0.1 to 10000 frames per second), got '{value}'" in _err(
            capsys
        )
    assert not (tmp_path / "o.bvh").exists()
    deep = _deep_bvh(tmp_path / "deep.bvh", 3000)
    assert main(["render", str(deep), "--out", str(tmp_path / "d.mp4")]) == 2
    assert "none of its 3000 joints has a bone long enough to draw" in _err(capsys)
    assert main(["inspect", str(deep)]) == 0
    out = capsys.readouterr().out
    assert len(out) < 40_000 and "... and 2700 more joints (the deepest at level 2999)" in out


def test_numeric_arguments_are_checked_for_finiteness_and_size(data_dir, tmp_path, checkpoint, capsys):
    path, d = checkpoint
    torch.save(d, path)
    wav = str(data_dir / "zeggs-9j" / f"{TAKE}.wav")
    takes, out = str(data_dir / "zeggs-9j"), str(tmp_path / "out")
    cases = [
        (["prepare", takes, "--out", out, "--fps", "1e-9"], "--fps 1e-09: give a finite number at least 1"),
        (["prepare", takes, "--out", out, "--split", f"val={TAKE}:nan-5"], "need 0 <= START < END"),
        (["prepare", takes, "--out", out, "--speech", "num_mels=1000000000"], "num_mels=1000000000 is invalid"),
        (["prepare", takes, "--out", out, "--metadata", str(tmp_path / "missing.json")], "missing.json: no such file"),
        (["synthesize", str(path), wav, "--out", out, "--seed", str(2**70)], "give a whole number from 0 to"),
        (["synthesize", str(path), wav, "--out", out, "--fps", "1e9"], "--fps 1e+09: give a finite number"),
        (["synthesize", str(path), wav, "--out", out, "--fps", "inf"], "--fps inf: give a finite number"),
        (["synthesize", str(path), wav, "--out", out, "--temperature", "1e9"], "--temperature 1e+09: give a finite"),
        (["synthesize", str(path), wav, "--out", out, "--style", "height=1e308"], "is beyond +-1e+12"),
    ]
    for command, message in cases:
        assert main(command) == 2, command
        assert message in _err(capsys), command
    assert not Path(out).exists()


def test_json_nested_past_the_depth_bound_is_refused_everywhere(data_dir, tmp_path, capsys):
    deep = "[" * 100_000 + "]" * 100_000
    assert nesting_depth(deep) == 100_000 and nesting_depth('{"a": "[[[\\"[", "b": [{}]}') == 3
    with pytest.raises(ValueError, match="nested 100000 levels deep"):
        loads(deep)
    (tmp_path / "deep.json").write_text(deep)
    with pytest.raises(MoglowError, match="deep.json: not valid JSON"):
        read_json(tmp_path / "deep.json")
    command = [
        "prepare",
        str(data_dir / "zeggs-9j"),
        "--out",
        str(tmp_path / "c"),
        "--metadata",
        str(tmp_path / "deep.json"),
    ]
    assert main(command) == 2 and "nested 100000 levels deep" in _err(capsys)


def _sparse(path: Path, mib: int) -> Path:
    """`path` holding `mib` MiB of zeros, made in no time (a sparse file), never to be read."""
    with open(path, "wb") as f:
        f.truncate(mib * 2**20)
    return path


def test_moglows_own_files_tampered_deep_or_oversized_are_one_clear_message(corpus, data_dir, tmp_path, capsys):
    """A run's config.json, an experiment's experiment.json, the studio's records and a lock,
    nested 100000 deep or oversized, are refused naming the file (exit 2; a lock is stale)."""
    deep = "[" * 100_000 + "]" * 100_000
    run = tmp_path / "run"
    run.mkdir()
    (run / "resume.pt").write_bytes(b"")
    for content in (deep, None):
        if content is None:
            _sparse(run / "config.json", 300)
        else:
            (run / "config.json").write_text(content)
        assert main(["train", str(corpus), "--out", str(run), "--resume"]) == 2
        err = _err(capsys)
        assert str(run / "config.json") in err
        assert ("nested 100000 levels deep" if content else "300.0 MiB, more than the 256 MiB") in err
    exp = tmp_path / "exp"
    exp.mkdir()
    (exp / "experiment.json").write_text('{"corpus_sha256": ' + deep + "}")
    assert main(["experiment", str(corpus), "--data", str(data_dir / "zeggs-9j"), "--out", str(exp)]) == 2
    err = _err(capsys)
    assert str(exp / "experiment.json") in err and "nested 100001 levels deep" in err

    from moglow.studio.store import read_store_file

    (tmp_path / "info.json").write_text(deep)
    with pytest.raises(MoglowError, match=r"info\.json: not valid JSON \(nested 100000 levels deep"):
        read_store_file(tmp_path / "info.json")
    with pytest.raises(MoglowError, match=r"info\.json: holds 20\.0 MiB, more than the 16 MiB"):
        read_store_file(_sparse(tmp_path / "info.json", 20))
    folder = tmp_path / "held"
    old = time.time() - 60
    for content in (deep, None):  # a lock that is not moglow's small record is stale
        lock = lock_path(folder)
        if content is None:
            _sparse(lock, 1)
        else:
            lock.write_text(content)
        os.utime(lock, (old, old))
        with folder_lock(folder, "train"):
            assert json.loads(lock.read_text())["pid"] == os.getpid()


def test_request_bodies_of_the_studio_and_study_are_bounded_in_size_and_depth(tmp_path):
    pytest.importorskip("starlette")
    from starlette.testclient import TestClient
    from studio_app import BASE, saved_checkpoint, studio_app, wav_bytes

    client = TestClient(
        studio_app(saved_checkpoint(tmp_path / "m.pt"), tmp_path / "w", start_worker=False), base_url=BASE
    )
    deep, big = "[" * 100_000 + "]" * 100_000, '{"model": "' + "x" * (3 * 2**20) + '"}'
    for body, status, message in ((deep, 400, "not JSON"), (big, 413, "over 1024 KiB")):
        r = client.post("/api/generate", content=body, headers={"content-type": "application/json"})
        assert r.status_code == status and message in r.text
    speech = client.post("/api/speech", content=wav_bytes(0.5)).json()["id"]
    for style in ({"height": {"kind": "constant", "value": 1e308}}, {"height": 1e308}):
        r = client.post("/api/generate", json={"model": "m0", "speech": speech, "style": style})
        assert r.status_code == 400 and "height" in r.json()["error"], (style, r.text)


# --- memory: every read bounded before it allocates ----------------------------------------------


def test_devices_and_pipes_are_refused_before_any_byte_is_read(data_dir, tmp_path, checkpoint, capsys):
    zero = tmp_path / "zero.bvh"
    zero.symlink_to("/dev/zero")
    (tmp_path / "noise.wav").symlink_to("/dev/urandom")
    ref = str(data_dir / "zeggs-9j" / f"{TAKE}.bvh")
    path, d = checkpoint
    torch.save(d, path)
    commands = [
        ["inspect", str(zero)],
        ["convert", str(zero), str(tmp_path / "o.bvh")],
        ["render", str(zero), "--out", str(tmp_path / "o.mp4")],
        ["evaluate", str(zero), "--reference", ref, "--out", str(tmp_path / "r")],
        ["evaluate", ref, "--reference", ref, "--speech", str(tmp_path / "noise.wav"), "--out", str(tmp_path / "r")],
        ["inspect", str(tmp_path / "noise.wav")],
    ]
    for command in commands:
        assert main(command) == 2, command
        assert "is a device, not a regular file" in _err(capsys), command
    from synthesis_checkpoints import tiny_checkpoint

    from moglow.errors import MoglowError
    from moglow.synthesis.root_path import read_root_path

    for suffix in (".bvh", ".csv"):  # `synthesize --root` of an FB-C model reads it so
        root = tmp_path / f"root{suffix}"
        root.symlink_to("/dev/zero")
        with pytest.raises(MoglowError, match="is a device, not a regular file"):
            read_root_path(root, tiny_checkpoint("full", root_control=True).pipeline)


def test_sizes_from_files_and_options_are_bounded_against_the_machine(corpus, checkpoint, tmp_path, capsys):
    path, d = checkpoint
    d["speech_config"]["num_mels"] = 10**9
    torch.save(d, path)
    assert main(["inspect", str(path)]) == 2 and "num_mels=1000000000 is invalid" in _err(capsys)
    run = str(tmp_path / "run")
    assert main(["train", str(corpus), "--out", run, "--preset", "tiny", "--set", "batch_size=1000000000"]) == 2
    assert "--set batch_size=1000000000 windows of --set window_frames=" in _err(capsys)
    assert (
        main(
            [
                "train",
                str(corpus),
                "--out",
                run,
                "--preset",
                "tiny",
                "--set",
                "devices=1000",
                "--set",
                "accelerator=cpu",
            ]
        )
        == 2
    )
    assert "--set devices=1000: on the CPU each device is a process" in _err(capsys)
    assert not Path(run).exists()


# --- wrong successes ----------------------------------------------------------------------------


def _copy(corpus: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(corpus, tmp_path / "copy"))


def _edit_manifest(folder: Path, edit) -> None:
    m = json.loads((folder / "manifest.json").read_text())
    edit(m)
    (folder / "manifest.json").write_text(json.dumps(m))


def test_a_corpus_is_read_from_inside_itself_only(corpus, tmp_path, capsys):
    outside = tmp_path / "outside"
    outside.mkdir()
    c = _copy(corpus, tmp_path)
    victim = sorted((c / "arrays").iterdir())[0]
    shutil.move(victim, outside / victim.name)
    victim.symlink_to(outside / victim.name)
    for command in (["inspect", str(c)], ["train", str(c), "--out", str(tmp_path / "run"), "--preset", "tiny"]):
        assert main(command) == 2
        assert "a symbolic link (or under one) that may lead outside the corpus" in _err(capsys)
    victim.unlink()
    shutil.move(outside / victim.name, victim)
    shutil.move(c / "arrays", outside / "arrays")
    (c / "arrays").symlink_to(outside / "arrays")
    assert main(["inspect", str(c)]) == 2 and "a symbolic link" in _err(capsys)


@pytest.mark.parametrize(
    "case, message",
    [
        ("fps 0", "fps = 0 is not a frame rate"),
        ("nan percentile", "style percentiles of"),
        ("speech std 0", "normalisation of speech holds a NaN or infinite mean, or a std that is not a positive"),
        ("nan array", "NaN or infinite values (the first at frame"),
        ("pickled array", "holds Python objects"),
        ("truncated array", "missing or of another size"),
        ("wrong shape", "its arrays do not match the manifest"),
        ("deleted array", "missing or of another size"),
        ("passwd", "a symbolic link"),
        ("bad segment", "lies outside its"),
        ("no pipeline", "pipeline.json: no such file"),
    ],
)
def test_inspect_of_a_corpus_checks_what_training_would_load(corpus, tmp_path, capsys, case, message):
    c = _copy(corpus, tmp_path)
    m = json.loads((c / "manifest.json").read_text())
    name = sorted(m["files"])[0]
    array, info = c / name, m["files"][name]
    if case == "fps 0":
        _edit_manifest(c, lambda m: m.update(fps=0))
    elif case == "nan percentile":
        _edit_manifest(c, lambda m: next(iter(m["style"]["percentiles"].values())).update({"50": float("nan")}))
    elif case == "speech std 0":
        _edit_manifest(c, lambda m: m["normalisation"]["speech"]["std"].__setitem__(0, 0.0))
    elif case in ("nan array", "pickled array", "wrong shape"):
        from moglow.data.npz import save_npz

        with np.load(array) as npz:
            data = {k: npz[k] for k in npz.files}
        if case == "nan array":
            data["speech"][3, 0] = np.nan
            save_npz(array, data)
        elif case == "wrong shape":
            data["speech"] = data["speech"][:, :-1].copy()
            save_npz(array, data)
        else:
            np.savez(array, **{**data, "speech": np.array([{"a": 1}], dtype=object)})
        _edit_manifest(c, lambda m: m["files"][name].update(bytes=array.stat().st_size))
    elif case == "truncated array":
        array.write_bytes(array.read_bytes()[: info["bytes"] // 3])
    elif case == "deleted array":
        array.unlink()
    elif case == "passwd":
        array.unlink()
        array.symlink_to("/etc/passwd")
    elif case == "bad segment":
        _edit_manifest(c, lambda m: m["segments"][0].update(stop=10**9))
    else:
        (c / "pipeline.json").unlink()
    assert main(["inspect", str(c)]) == 2
    assert message in _err(capsys)
    if case in ("fps 0", "nan percentile", "speech std 0"):  # train refuses it too, before building a model
        assert main(["train", str(c), "--out", str(tmp_path / "run"), "--preset", "tiny"]) == 2
        assert message in _err(capsys)


def test_bvh_values_beyond_any_take_are_refused_and_a_byte_order_mark_is_read(data_dir, tmp_path, capsys):
    text = (data_dir / "zeggs-9j" / f"{TAKE}.bvh").read_text()
    offset = next(line for line in text.splitlines() if "OFFSET" in line)
    big = _edited_bvh(data_dir, tmp_path, offset, "OFFSET 1e308 0 0", "big.bvh")
    assert main(["inspect", str(big)]) == 2 and "'1e308' is not a finite number within +-1e+06" in _err(capsys)
    rows = text.splitlines()
    last = rows[-1].split()
    channel = _edited_bvh(data_dir, tmp_path, rows[-1], " ".join(["1e308", *last[1:]]), "channel.bvh")
    assert main(["convert", str(channel), str(tmp_path / "o.bvh")]) == 2
    assert "every channel value must be a finite number within +-1e+06" in _err(capsys)
    bom = tmp_path / "bom.bvh"
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert main(["convert", str(bom), str(tmp_path / "o.bvh")]) == 0


def _wav(path: Path, data_bytes: int, declared: int) -> Path:
    """A 16 kHz mono 16-bit WAV holding `data_bytes` of samples whose header announces `declared`."""
    header = b"RIFF" + struct.pack("<I", 36 + data_bytes) + b"WAVE"
    fmt = b"fmt " + struct.pack("<IHHIIHH", 16, 1, 1, 16000, 32000, 2, 16)
    samples = (1000 * np.sin(np.arange(data_bytes // 2) / 5)).astype("<i2").tobytes()
    path.write_bytes(header + fmt + b"data" + struct.pack("<I", declared) + samples)
    return path


def test_a_truncated_wav_is_said_to_be_truncated(data_dir, tmp_path, checkpoint, capsys):
    from moglow.audio import load_wav
    from moglow.errors import AudioError

    whole = _wav(tmp_path / "whole.wav", 64000, 64000)
    assert len(load_wav(whole)[0]) == 32000
    path, d = checkpoint
    torch.save(d, path)
    bvh = str(data_dir / "zeggs-9j" / f"{TAKE}.bvh")
    for declared in (3 * 64000, 0xFFFFFFFF):
        cut = _wav(tmp_path / "cut.wav", 64000, declared)
        with pytest.raises(AudioError, match=f"cut.wav: is truncated: its header announces {declared} bytes"):
            load_wav(cut)
        for command in (
            ["inspect", str(cut)],
            ["synthesize", str(path), str(cut), "--out", str(tmp_path / "s")],
            ["render", bvh, "--wav", str(cut), "--out", str(tmp_path / "v.mp4")],
            ["evaluate", bvh, "--reference", bvh, "--speech", str(cut), "--out", str(tmp_path / "r")],
        ):
            assert main(command) == 2, command
            assert "is truncated" in _err(capsys), command
    takes = tmp_path / "takes"
    takes.mkdir()
    (takes / "cut.bvh").symlink_to(data_dir / "zeggs-9j" / f"{TAKE}.bvh")
    (takes / "cut.wav").write_bytes(cut.read_bytes())
    assert main(["prepare", str(takes), "--out", str(tmp_path / "corpus")]) == 2
    assert "cut.wav: is truncated" in _err(capsys) and not (tmp_path / "corpus").exists()


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda p: p["feature_mean"].__setitem__(0, float("nan")), "feature_mean holds NaN or infinite values"),
        (lambda p: p.update(feature_std=[1.0]), "feature_std has shape (1,), not (24,)"),
    ],
)
def test_a_checkpoint_with_bad_pipeline_statistics_is_refused(data_dir, checkpoint, capsys, edit, message):
    path, d = checkpoint
    edit(d["pipeline"])
    torch.save(d, path)
    wav = str(data_dir / "zeggs-9j" / f"{TAKE}.wav")
    for command in (["inspect", str(path)], ["synthesize", str(path), wav, "--out", str(path.parent / "o")]):
        assert main(command) == 2
        assert message in _err(capsys)


def test_evaluate_finds_speech_named_relative_to_where_synthesize_ran_or_says_it_is_missing(
    data_dir, tmp_path, checkpoint, capsys, monkeypatch
):
    path, d = checkpoint
    torch.save(d, path)
    shutil.copy(data_dir / "zeggs-9j" / f"{TAKE}.wav", tmp_path / "speech.wav")
    monkeypatch.chdir(tmp_path)
    assert main(["synthesize", str(path), "speech.wav", "--out", "gen"]) == 0
    settings = json.loads((tmp_path / "gen" / "settings.json").read_text())
    assert settings["speech"] == str(tmp_path / "speech.wav")  # absolute, whoever reads it later
    settings["speech"] = "speech.wav"  # as older versions wrote it
    (tmp_path / "gen" / "settings.json").write_text(json.dumps(settings))
    ref = str(data_dir / "zeggs-9j" / f"{TAKE}.bvh")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["evaluate", str(tmp_path / "gen"), "--reference", ref, "--out", "r"]) == 2
    assert "names the speech speech.wav, which is not there" in _err(capsys)


def test_an_fgd_encoder_that_is_a_pickle_or_text_is_refused_not_ignored(corpus, data_dir, tmp_path, capsys):
    ref = str(data_dir / "zeggs-9j" / f"{TAKE}.bvh")
    (tmp_path / "enc.txt").write_text("not an encoder")
    command = [
        "evaluate",
        ref,
        "--reference",
        ref,
        "--out",
        str(tmp_path / "r"),
        "--fgd-encoder",
        str(tmp_path / "enc.txt"),
    ]
    assert main(command) == 2 and "the FGD is computed with the takes' corpus; give --corpus" in _err(capsys)
    torch.save({"x": 1}, tmp_path / "enc.pt")
    (tmp_path / "pickle.pt").write_bytes(__import__("pickle").dumps({"format_version": 1}))
    for encoder in ("enc.txt", "pickle.pt"):
        command[-1] = str(tmp_path / encoder)
        assert main([*command, "--corpus", str(corpus)]) == 2
        assert "not a moglow FGD encoder" in _err(capsys)
    assert not (tmp_path / "r").exists()


# --- faults -------------------------------------------------------------------------------------


def test_an_empty_or_unreadable_lock_is_stale_and_a_lock_that_cannot_be_written_is_not_left(tmp_path, monkeypatch):
    folder = tmp_path / "run"
    lock = lock_path(folder)
    lock.write_text("")
    with pytest.raises(ConfigError, match="another moglow process is taking its lock"):
        with folder_lock(folder, "train"):
            pass
    old = time.time() - 60
    os.utime(lock, (old, old))
    with folder_lock(folder, "train"):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()

    real_fdopen = os.fdopen

    def full(fd, *args, **kwargs):
        f = real_fdopen(fd, *args, **kwargs)

        def write(data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        f.write = write
        return f

    monkeypatch.setattr("moglow.folderlock.os.fdopen", full)
    with pytest.raises(WriteError, match=r"\.run\.lock: the lock file cannot be written \(No space left on device\)"):
        with folder_lock(folder, "train"):
            pass
    assert not lock.exists()


def test_a_full_disk_during_synthesize_names_the_folder_and_leaves_nothing(
    data_dir, tmp_path, checkpoint, capsys, monkeypatch
):
    path, d = checkpoint
    torch.save(d, path)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("moglow.synthesis.output.np.savez", full)
    out = tmp_path / "s"
    assert main(["synthesize", str(path), str(data_dir / "zeggs-9j" / f"{TAKE}.wav"), "--out", str(out)]) == 2
    assert f"{out}: cannot be written (No space left on device); nothing was written" in _err(capsys)
    assert not out.exists() and not list(tmp_path.glob(".s.partial-*"))
