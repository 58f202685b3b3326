"""The command line: commands run, and user errors exit with 2 and no traceback."""

import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf
import torch
from conftest import FIXTURES, ZEGGS_9J


def moglow(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "moglow.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd
    )


def test_inspect_bvh_prints_tree_and_timing():
    r = moglow("inspect", FIXTURES / "beat_10_kieks_0_96_96_1.bvh")
    assert r.returncode == 0, r.stderr
    assert "Hips" in r.stdout and "120" in r.stdout and "Xrotation" in r.stdout


def test_inspect_wav(tmp_path):
    wav = tmp_path / "tone.wav"
    sf.write(wav, 0.1 * np.sin(np.linspace(0, 2000, 8000)), 8000, subtype="PCM_16")
    r = moglow("inspect", wav)
    assert r.returncode == 0, r.stderr
    assert "8000 Hz" in r.stdout and "1.000 s" in r.stdout


def test_bad_bvh_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n")
    r = moglow("inspect", bad)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "broken.bvh" in r.stderr


def test_missing_file_exits_2(tmp_path):
    r = moglow("inspect", tmp_path / "nothing.bvh")
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_convert_to_20fps_upper_body(tmp_path):
    out = tmp_path / "out.bvh"
    r = moglow("convert", ZEGGS_9J / "001_Neutral_0_x_1_0.bvh", out, "--fps", "20", "--joints", "upper-body")
    assert r.returncode == 0, r.stderr
    r = moglow("inspect", out)
    assert r.returncode == 0 and "20" in r.stdout


def test_convert_rejects_absurd_fps(tmp_path):
    r = moglow("convert", ZEGGS_9J / "001_Neutral_0_x_1_0.bvh", tmp_path / "o.bvh", "--fps", "1e9")
    assert r.returncode == 2 and "--fps" in r.stderr and not (tmp_path / "o.bvh").exists()


def test_inspect_a_folder_of_takes_shows_the_pairing_prepare_makes(tmp_path):
    r = moglow("inspect", ZEGGS_9J)
    assert r.returncode == 0, r.stderr
    assert f"{ZEGGS_9J}: a folder of takes, not yet a corpus: 2 takes (2 BVH and 2 WAV files)" in r.stdout
    assert "001_Neutral_0_x_1_0.bvh + 001_Neutral_0_x_1_0.wav" in r.stdout
    assert f"moglow prepare {ZEGGS_9J} --out CORPUS" in r.stdout
    for name in ("a.bvh", "a.wav", "b.wav"):
        (tmp_path / name).write_bytes(b"")
    r = moglow("inspect", tmp_path)
    assert r.returncode == 0, r.stderr
    assert "1 take (1 BVH and 2 WAV files)" in r.stdout and "unpaired, skipped by prepare: b.wav" in r.stdout


def test_inspect_of_an_unknown_folder_says_what_it_is_not(tmp_path):
    (tmp_path / "notes.txt").write_text("")
    r = moglow("inspect", tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"{tmp_path} is not a moglow corpus (no manifest.json), training run (config.json), synthesis " in r.stderr
    assert "it holds notes.txt" in r.stderr and "--out" not in r.stderr and "interrupted" not in r.stderr


def test_train_on_a_folder_of_takes_says_to_prepare_it(tmp_path):
    r = moglow("train", ZEGGS_9J, "--out", tmp_path / "run", "--preset", "tiny")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert (
        f"{ZEGGS_9J} is a folder of takes (2 BVH and 2 WAV files), not a corpus: prepare a corpus from it "
        f"(moglow prepare {ZEGGS_9J})" in r.stderr
    )
    assert not (tmp_path / "run").exists()


def test_train_with_a_bad_accelerator_is_a_one_line_error_before_anything_is_written(tmp_path):
    r = moglow("train", ZEGGS_9J, "--out", tmp_path / "ra", "--preset", "tiny", "--set", "accelerator=foo")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "'accelerator' = 'foo': use one of auto, cpu, gpu, cuda, mps, tpu" in r.stderr
    assert not (tmp_path / "ra").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA GPU")
def test_train_on_gpu_without_one_is_a_one_line_error_before_anything_is_written(tmp_path):
    r = moglow("train", ZEGGS_9J, "--out", tmp_path / "ra", "--preset", "tiny", "--set", "accelerator=gpu")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--set accelerator=gpu: no CUDA GPU is available" in r.stderr and "--set accelerator=cpu" in r.stderr
    assert not (tmp_path / "ra").exists()
