"""Command-line options: --version, repeated --style channels, style far outside training."""

import subprocess
import sys


def moglow(*args):
    return subprocess.run([sys.executable, "-m", "moglow.cli", *map(str, args)], capture_output=True, text=True)


def test_version_and_a_style_channel_given_twice(tmp_path):
    r = moglow("--version")
    assert r.returncode == 0 and r.stdout.startswith("moglow ")
    r = moglow(
        "synthesize",
        tmp_path / "none.pt",
        tmp_path / "x.wav",
        "--out",
        tmp_path / "o",
        "--style",
        "height=85%",
        "--style",
        "height=15%",
    )
    assert r.returncode == 2 and "height is given twice" in r.stderr and "Traceback" not in r.stderr


def test_style_far_outside_training_warns():
    import warnings

    import pytest

    from moglow.synthesis.style import StylePlan

    saved = {"height": {"5": 1.0, "50": 5.0, "95": 9.0}}
    with pytest.warns(
        UserWarning, match=r"height=1000000000.0: 1e\+09 is far outside the training range 1 \(5%\) to 9 \(95%\)"
    ):
        StylePlan({"height": 1e9}, ["height"], saved, 20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for inside in ("95%", 12.0, -2.5):  # within half the range's width of it
            StylePlan({"height": inside}, ["height"], saved, 20.0)


def test_prepare_refuses_a_frame_rate_that_is_not_positive(tmp_path, data_dir):
    r = moglow("prepare", data_dir / "zeggs-9j", "--out", tmp_path / "c", "--fps", "0")
    assert (
        r.returncode == 2
        and "--fps 0: give a finite number at least 1 and at most 1000" in r.stderr
        and not (tmp_path / "c").exists()
    )


def test_prepare_refuses_a_bad_speech_setting(tmp_path, data_dir):
    r = moglow("prepare", data_dir / "zeggs-9j", "--out", tmp_path / "c", "--speech", "log_mel=false")
    assert r.returncode == 2 and "log_mel=False" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "c").exists()


def test_inspect_reads_flac_like_synthesis_does(tmp_path):
    import numpy as np
    import soundfile

    soundfile.write(tmp_path / "speech.flac", (0.1 * np.sin(np.arange(16000) / 10)).astype(np.float32), 16000)
    r = moglow("inspect", tmp_path / "speech.flac")
    assert r.returncode == 0 and "FLAC" in r.stdout and "16000 Hz" in r.stdout
