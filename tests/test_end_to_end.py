"""The whole path through the command line: prepare -> train -> synthesize -> render."""

import json
import subprocess
import sys

import pytest

from conftest import SPEECH, ZEGGS_9J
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
    moglow("synthesize", run / "best.pt", wav, "--out", takes, "--samples", "2", "--seed", "3",
           "--style", "height=85%")
    first, second = read_bvh(takes / "sample_000.bvh"), read_bvh(takes / "sample_001.bvh")
    assert abs(first.duration - 20.0) <= 1 / 20 and first.skeleton.names == read_bvh(
        ZEGGS_9J / "001_Neutral_0_x_1_0.bvh").skeleton.names
    assert not (first.rotations == second.rotations).all()  # two different performances
    assert json.loads((takes / "settings.json").read_text())["seed"] == 3
    clip = tmp_path / "take.mp4"
    moglow("render", takes / "sample_000.bvh", "--wav", wav, "--out", clip, "--compare", takes / "sample_001.bvh")
    facts = probe(clip)
    assert facts["video"] == "h264" and facts["audio"] == "aac"
    assert abs(facts["frames"] - 400) <= 1 and abs(facts["audio_seconds"] - 20.0) <= 1 / 20
