"""The whole path through the command line: prepare -> train -> synthesize -> render."""

import json
import subprocess
import sys

import numpy as np
import pytest
from bvh_checks import assert_channels_follow_rotations
from conftest import SPEECH, ZEGGS_067, ZEGGS_9J
from media import probe

from moglow.motion.bvh import read_bvh

SPLIT = "val=003_Neutral_2_x_1_0:70-90,test=003_Neutral_2_x_1_0:90-130"


def moglow(*args):
    r = subprocess.run([sys.executable, "-m", "moglow.cli", *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


@pytest.mark.slow
def test_takes_to_video_through_the_cli(tmp_path):
    corpus, run, takes = tmp_path / "corpus", tmp_path / "run", tmp_path / "takes"
    wav = SPEECH / "trinity_audio3_20sec.wav"
    moglow("prepare", ZEGGS_9J, "--out", corpus, "--split", SPLIT)
    assert "val" in moglow("inspect", corpus)
    moglow("train", corpus, "--out", run, "--preset", "tiny", "--style", "height")
    assert "height" in moglow("inspect", run / "best.pt")
    moglow("synthesize", run / "best.pt", wav, "--out", takes, "--samples", "2", "--seed", "3", "--style", "height=85%")
    first, second = read_bvh(takes / "sample_000.bvh"), read_bvh(takes / "sample_001.bvh")
    assert (
        abs(first.duration - 20.0) <= 1 / 20
        and first.skeleton.names == read_bvh(ZEGGS_9J / "001_Neutral_0_x_1_0.bvh").skeleton.names
    )
    assert not (first.rotations == second.rotations).all()  # two different performances
    assert json.loads((takes / "settings.json").read_text())["seed"] == 3
    clip = tmp_path / "take.mp4"
    moglow("render", takes / "sample_000.bvh", "--wav", wav, "--out", clip, "--compare", takes / "sample_001.bvh")
    facts = probe(clip)
    assert facts["video"] == "h264" and facts["audio"] == "aac"
    assert abs(facts["frames"] - 400) <= 1 and abs(facts["audio_seconds"] - 20.0) <= 1 / 20


@pytest.mark.slow
def test_full_body_with_a_given_root_through_the_cli(tmp_path):
    """FB-C: train with --root-control, resume (keeping the run's preset), follow a BVH's root."""
    corpus, run, takes = tmp_path / "corpus", tmp_path / "run", tmp_path / "takes"
    take = ZEGGS_067 / "067_Speech_2_x_1_0"
    moglow("prepare", ZEGGS_067, "--out", corpus, "--preset", "full-body", "--split", "val=067_Speech_2_x_1_0:50-69")
    moglow("train", corpus, "--out", run, "--preset", "tiny", "--root-control", "--set", "max_steps=10")
    moglow("train", corpus, "--out", run, "--resume", "--set", "max_steps=20")
    assert "FB-C" in moglow("inspect", run / "last.pt") and "step 20" in moglow("inspect", run / "last.pt")
    moglow("synthesize", run / "last.pt", take.with_suffix(".wav"), "--out", takes, "--root", take.with_suffix(".bvh"))
    sample, reference = read_bvh(takes / "sample_000.bvh"), read_bvh(take.with_suffix(".bvh"))
    assert_channels_follow_rotations(takes / "sample_000.bvh")  # written by another process
    assert sample.skeleton.names == reference.skeleton.names
    assert abs(sample.duration - reference.duration) <= 1 / 20
    at = np.minimum(
        np.round(np.arange(sample.num_frames) * reference.fps / sample.fps).astype(int), reference.num_frames - 1
    )
    hips, path = sample.positions[:, 0, [0, 2]], reference.positions[at, 0][:, [0, 2]]
    assert np.ptp(path, axis=0).max() > 10 and np.abs(hips - path).max() < 60  # cm: it walks the reference's path
    assert json.loads((takes / "settings.json").read_text())["root"] == str(take.with_suffix(".bvh"))
