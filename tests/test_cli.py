"""The command line: commands run, and user errors exit with 2 and no traceback."""

import subprocess
import sys

import numpy as np
import soundfile as sf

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
