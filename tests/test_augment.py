"""Tests of speech augmentation (moglow.audio.augment) and of `moglow prepare --augment`: the
draws, each transformation measured on synthetic signals, and augmented copies in a corpus
whose speech and motion stay aligned."""

from __future__ import annotations

import json
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from test_prepare import FPS, bvh_text, make_take, prepare

from moglow.audio.augment import Augmentation, SpeechAugmentConfig, augment_speech, draw, noise_generator
from moglow.cli import main
from moglow.data import Corpus, describe_corpus
from moglow.errors import ConfigError
from moglow.experiment.run import _prepare_options
from moglow.style.channels import StyleChannel, StyleCSV, channel_values

RATE = 16000


def _band_power_db(x: np.ndarray, low: float, high: float) -> float:
    spectrum = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(len(x), 1 / RATE)
    return 10 * np.log10(spectrum[(f >= low) & (f < high)].sum())


def _sine(hz: float, seconds: float = 2.0) -> np.ndarray:
    return 0.1 * np.sin(2 * np.pi * hz * np.arange(int(seconds * RATE)) / RATE)


def test_draws_are_seeded_per_take_and_copy_and_stay_in_their_ranges():
    config = SpeechAugmentConfig(copies=3, seed=5, gain_db=6.0, tilt_db=2.0, noise_db=(20.0, 30.0), speed=0.1)
    draws = [draw(config, take, i) for take in ("a", "b") for i in (1, 2, 3)]
    assert draws == [draw(config, take, i) for take in ("a", "b") for i in (1, 2, 3)]  # reproducible
    assert len({d.to_dict()["gain_db"] for d in draws}) == 6  # every take and copy its own
    assert draw(SpeechAugmentConfig(copies=3, seed=6), "a", 1) != draw(SpeechAugmentConfig(copies=3, seed=5), "a", 1)
    for d in draws:
        assert abs(d.gain_db) <= 6 and abs(d.tilt_db) <= 2 and 20 <= d.noise_db <= 30
        assert 0.9 <= d.speed <= 1.1 and d.speed.denominator <= 100
    assert draw(SpeechAugmentConfig(copies=1, noise_db=None), "a", 1).noise_db is None
    noise = [noise_generator(config, take, i).standard_normal(3).tolist() for take in ("a", "b") for i in (1, 2)]
    assert len({tuple(n) for n in noise}) == 4  # each copy its own noise, independent of the draws


def test_gain_alone_scales_the_samples():
    x = _sine(300.0)
    y = augment_speech(x, RATE, Augmentation(-6.0, 0.0, None, Fraction(1)), np.random.default_rng(0))
    np.testing.assert_allclose(y, x * 10 ** (-6 / 20), atol=1e-6)


def test_tilt_raises_the_octave_above_1khz_and_lowers_the_one_below():
    x = _sine(500.0) + _sine(1000.0) + _sine(2000.0)
    y = augment_speech(x, RATE, Augmentation(0.0, 3.0, None, Fraction(1)), np.random.default_rng(0))
    for hz, expected_db in ((500.0, -3.0), (1000.0, 0.0), (2000.0, 3.0)):
        gain = _band_power_db(y, hz - 20, hz + 20) - _band_power_db(x, hz - 20, hz + 20)
        assert gain == pytest.approx(expected_db, abs=0.05), hz


def test_noise_floor_sits_its_level_below_the_speaking_power_and_is_pink():
    speech = np.concatenate([_sine(400.0, 3.0), np.zeros(3 * RATE)])  # half digital silence
    y = augment_speech(speech, RATE, Augmentation(0.0, 0.0, 30.0, Fraction(1)), np.random.default_rng(0))
    pause = y[3 * RATE :].astype(np.float64)
    assert 10 * np.log10(np.mean(pause**2) / np.mean(speech[: 3 * RATE] ** 2)) == pytest.approx(-30.0, abs=0.5)
    octaves = [_band_power_db(pause, f, 2 * f) for f in (250.0, 500.0, 1000.0, 2000.0)]
    assert np.ptp(octaves) < 1.0  # pink: the same power in every octave
    again = augment_speech(speech, RATE, Augmentation(0.0, 0.0, 30.0, Fraction(1)), np.random.default_rng(0))
    np.testing.assert_array_equal(y, again)  # the noise is the copy's own, reproducible


def test_speed_shortens_the_take_and_raises_the_pitch_alike():
    x = _sine(400.0)
    y = augment_speech(x, RATE, Augmentation(0.0, 0.0, None, Fraction(11, 10)), np.random.default_rng(0))
    assert len(y) == pytest.approx(len(x) * 10 / 11, abs=1)
    f = np.fft.rfftfreq(len(y), 1 / RATE)
    assert f[np.argmax(np.abs(np.fft.rfft(y)))] == pytest.approx(440.0, abs=1.0)


@pytest.mark.parametrize(
    "items, problem",
    [
        (["copies=-1"], "copies=-1"),
        (["copies=2.5"], "copies=2.5 must be an integer"),
        (["speed=0.9"], "speed=0.9 is invalid; use 0 to 0.5"),
        (["noise_db=[40,20]"], "noise_db=[40, 20] is invalid"),
        (["noise_db=[20]"], "give [low, high] dB or null"),
        (["pitch=2"], "unknown key(s) 'pitch'"),
        (["copies"], "expected key=value"),
        (["gain_db=loud"], "must be a number, a list or null"),
        (["noise_db=5"], "noise_db=5: give [low, high] dB or null"),
        (["seed=-1"], "seed=-1 is invalid; use 0 or more"),
    ],
)
def test_bad_settings_name_the_setting(items, problem):
    with pytest.raises(ConfigError, match="speech augmentation.*" + re.escape(problem)):
        SpeechAugmentConfig.from_settings(items)


def test_settings_round_trip():
    config = SpeechAugmentConfig.from_settings(["copies=2", "noise_db=[20, 40]", "speed=0.05"])
    assert config == SpeechAugmentConfig(copies=2, noise_db=(20.0, 40.0), speed=0.05)
    assert SpeechAugmentConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert SpeechAugmentConfig.from_settings(["noise_db=null"]).noise_db is None


def test_csv_channels_read_a_stretched_copy_at_the_take_times():
    csv = StyleCSV(Path("t.csv"), np.array([0.0, 10.0]), {"energy": np.array([0.0, 10.0])})
    channel = StyleChannel("energy", "csv:energy")
    positions = np.zeros((5, 10, 3))
    values = channel_values([channel], positions, 20.0, 6, 9, 0, take="t", csv_table=csv, time_scale=2.0)
    np.testing.assert_allclose(values[:, 0], 2.0 * np.arange(5) / 20.0, atol=1e-6)


# --- augmented copies in a corpus ---------------------------------------------------------


def _event_take(folder, name: str, seconds: float = 6.0, at: float = 3.0) -> None:
    """A take whose right arm turns 40 degrees at `at` s while the speech starts there."""
    text = bvh_text(seconds, seed=3)
    head, body = text.split("Frame Time:")
    lines = body.splitlines()
    frames = [np.array(line.split(), dtype=float) for line in lines[1:]]
    for i in range(int(at * FPS), len(frames)):
        frames[i][3 + 12] += 40.0  # RightArm Zrotation
    body = "\n".join([lines[0]] + [" ".join(f"{v:.5f}" for v in f) for f in frames])
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.bvh").write_text(head + "Frame Time:" + body + "\n")
    n, rng = int(seconds * RATE), np.random.default_rng(0)
    audio = 1e-4 * rng.normal(size=n)
    audio[int(at * RATE) :] += 0.3 * np.sin(2 * np.pi * 220 * np.arange(n - int(at * RATE)) / RATE)
    sf.write(folder / f"{name}.wav", audio, RATE, subtype="PCM_16")


@pytest.fixture(scope="module")
def augmented(tmp_path_factory):
    data = tmp_path_factory.mktemp("augment_takes")
    _event_take(data, "a_event")
    make_take(data, "b_take", seconds=5.0, seed=2)
    config = SpeechAugmentConfig(copies=3, seed=1, gain_db=0.0, tilt_db=0.0, noise_db=None, speed=0.2)
    return data, config, prepare(data, data.parent / "augmented", augment=config)


def test_augmented_copies_keep_speech_and_motion_aligned(augmented):
    _, config, out = augmented
    corpus = Corpus.load(out)
    manifest = corpus.manifest
    speeds = []
    for i in range(1, config.copies + 1):
        speed = Fraction(*manifest["takes"]["a_event"]["augmented"][f"aug{i}"]["speed"])
        arrays = corpus.arrays[f"arrays/a_event.aug{i}.npz"]
        assert len(arrays["motion"]) == pytest.approx(120 / speed, abs=1)  # 6 s at 20 fps, stretched
        motion_step = np.argmax(np.abs(np.diff(arrays["motion"], axis=0)).max(axis=1)) + 1
        speech_step = np.argmax(np.diff(arrays["speech"].mean(axis=1))) + 1
        assert motion_step == pytest.approx(60 / speed, abs=1.5) and speech_step == pytest.approx(60 / speed, abs=1.5)
        assert abs(int(motion_step) - int(speech_step)) <= 1
        speeds.append(float(speed))
    assert max(abs(60 / s - 60) for s in speeds) >= 3  # the copies really moved the event


def test_augmented_copies_are_training_only_and_recorded(augmented):
    data, config, out = augmented
    m = json.loads((out / "manifest.json").read_text())
    assert m["augment"] == config.to_dict()
    assert set(m["takes"]["b_take"]["augmented"]) == {"aug1", "aug2", "aug3"}
    augmented_segments = [s for s in m["segments"] if s["variant"].startswith("aug")]
    assert {s["variant"] for s in augmented_segments} == {f"aug{i}{x}" for i in (1, 2, 3) for x in ("", "-mirrored")}
    train_end = {
        s["take"]: s["end_seconds"] for s in m["segments"] if s["variant"] == "phase0" and s["split"] == "train"
    }
    for s in augmented_segments:  # the last frame is a training frame
        speed = Fraction(*m["takes"][s["take"]]["augmented"][s["variant"].split("-")[0]]["speed"])
        assert s["split"] == "train" and s["end_seconds"] - float(speed) / 20 < train_end[s["take"]]
    assert max(s["end_seconds"] for s in augmented_segments if s["take"] == "b_take") > 3.0  # b's val starts at 3.5 s
    plain = json.loads((prepare(data, data.parent / "plain") / "manifest.json").read_text())
    for stats in ("speech", "style"):  # the corpus's own takes set them
        assert m["normalisation"][stats] == plain["normalisation"][stats]
    assert m["style"]["percentiles"] == plain["style"]["percentiles"]
    assert not any(s["variant"].startswith("aug") for s in plain["segments"])
    assert plain["augment"]["copies"] == 0
    assert _prepare_options(m)["augment"] == config  # experiment folds are prepared alike
    assert "augmented copies: 3 per take" in describe_corpus(out)


def test_training_gaps_of_stretched_copies_are_in_their_own_frames(augmented):
    """Training windows keep gap_frames of their own frames from a held-out interval: in a
    stretched copy a frame spans speed / fps seconds of the take, so the gap does too."""
    _, _, out = augmented
    corpus = Corpus.load(out)
    held = corpus.held_out("b_take")[:, 0].min()  # b_take's validation starts at 3.5 s
    gap = 10
    for s in corpus.segments("train", gap_frames=gap):
        if s.take == "b_take" and s.end_seconds > 2.0:
            step = s.frame_seconds
            last = s.start_seconds + (s.length - 1) * step
            assert last < held - gap * step + 1e-6  # far enough, in this copy's frames
            assert last >= held - (gap + 2) * step  # and no farther: nothing more is cut
    steps = {round(s.frame_seconds * 20, 6) for s in corpus.segments("train") if s.variant.startswith("aug")}
    assert len(steps) > 1 and 1.0 not in steps  # the copies really run at other speeds


def test_gain_changes_nothing_in_relative_speech(tmp_path):
    make_take(tmp_path / "takes", "a_take", seconds=4.0, seed=1)
    config = SpeechAugmentConfig(copies=1, gain_db=10.0, tilt_db=0.0, noise_db=None, speed=0.0)
    corpus = Corpus.load(prepare(tmp_path / "takes", tmp_path / "corpus", augment=config))
    original = corpus.arrays["arrays/a_take.phase0.npz"]
    copy = corpus.arrays["arrays/a_take.aug1.npz"]
    n = len(copy["speech"])
    np.testing.assert_allclose(copy["speech"], original["speech"][:n], atol=2e-3)
    np.testing.assert_allclose(copy["motion"], original["motion"][:n], atol=1e-5)


def test_prepare_command_line_takes_augment_settings(tmp_path, capsys):
    make_take(tmp_path / "takes", "a_take", seconds=4.0, seed=1)
    main(["prepare", str(tmp_path / "takes"), "--out", str(tmp_path / "c"), "--augment", "copies=1"])
    assert json.loads((tmp_path / "c" / "manifest.json").read_text())["augment"]["copies"] == 1
    assert main(["prepare", str(tmp_path / "takes"), "--out", str(tmp_path / "d"), "--augment", "copies=99"]) == 2
    assert "copies=99 is invalid" in capsys.readouterr().err
