"""Run folders and checkpoints written by earlier moglow load and sample as they did then
(tests/fixtures/runs-0625140/README.md says how they were made)."""

from pathlib import Path

import numpy as np
import pytest
from conftest import SPEECH, ZEGGS_067

from moglow.audio import load_wav
from moglow.describe import describe_path
from moglow.synthesis import Synthesizer

RUNS = Path(__file__).parent / "fixtures" / "runs-0625140"
TAKE_067 = ZEGGS_067 / "067_Speech_2_x_1_0"
CASES = {  # run: (speech file, its first 4 s sampled with these request fields)
    "run-dyn": (SPEECH / "trinity_audio3_20sec.wav", {"style": {"height": "85%", "speed": "15%"}}),
    "run-plain": (SPEECH / "trinity_audio3_20sec.wav", {}),
    "run-fbc": (TAKE_067.with_suffix(".wav"), {"root": TAKE_067.with_suffix(".bvh")}),
}


@pytest.mark.parametrize("quantize", [False, True], ids=["float32", "int8"])
@pytest.mark.parametrize("run", sorted(CASES))
def test_saved_runs_sample_as_they_did(run, quantize):
    wav, request = CASES[run]
    if not wav.is_file():
        pytest.skip(f"sample data not found at {wav}")
    samples, rate = load_wav(wav)
    expected = np.load(RUNS / "expected.npz")[run + ("-int8" if quantize else "")]
    synthesizer = Synthesizer(RUNS / run / "best.pt", quantize=quantize)
    motion = synthesizer.generate((samples[: 4 * rate], rate), samples=2, seed=3, **request).motion
    # float rounding grows with the poses of these 20-step models: each frame is held to 1e-4
    # of its own scale
    error = np.abs(motion - expected).max(axis=(0, 2))
    scale = np.maximum(1.0, np.abs(expected).max(axis=(0, 2)))
    assert motion.shape == expected.shape and (error <= 1e-4 * scale).all(), error / scale


@pytest.mark.parametrize("run", sorted(CASES))
def test_saved_run_folders_are_described(run):
    assert "best.pt" in describe_path(RUNS / run)
