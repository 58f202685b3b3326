"""Speech features relative to each recording's speaking level (`SpeechFeatureConfig.level_range`):
any gain and any noise floor read alike, offline, in corpora and in streams."""

from __future__ import annotations

import json

import numpy as np
import pytest
import soundfile as sf
from synthesis_checkpoints import speech_clip, tiny_checkpoint
from test_cli import moglow
from test_streaming import feed

from moglow.audio import SpeechFeatureConfig, recording_level, speech_features
from moglow.audio.features import DEFAULT_LEVEL_RANGE, onset_strength
from moglow.errors import ConfigError
from moglow.synthesis import Synthesizer
from moglow.synthesis.speech_stream import StreamingSpeechFeatures

RELATIVE = SpeechFeatureConfig(level_range=DEFAULT_LEVEL_RANGE, onset=True)


def phrases(seconds: float = 12.0, rate: int = 16000, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Bursts of broadband sound (0.3-1.2 s: harmonics over white noise of rms 0.1) between pauses
    (0.2-0.8 s), all over white noise of rms `noise`; and the voiced samples (bool)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate
    voiced = np.zeros_like(t, dtype=bool)
    at = 0.3
    while at < seconds:
        length = rng.uniform(0.3, 1.2)
        voiced |= (t >= at) & (t < at + length)
        at += length + rng.uniform(0.2, 0.8)
    tone = sum(np.sin(2 * np.pi * f * t) / k for k, f in enumerate([140, 280, 420, 1300, 2500], 1))
    x = (0.05 * tone + 0.1 * rng.standard_normal(len(t))) * voiced + noise * rng.standard_normal(len(t))
    return x.astype(np.float32), voiced


def test_a_gain_changes_nothing():
    x, _ = phrases()
    loud, quiet = speech_features(x, 16000, RELATIVE), speech_features(0.05 * x, 16000, RELATIVE)
    np.testing.assert_allclose(quiet, loud, atol=2e-4)
    assert recording_level(0.05 * x, 16000, RELATIVE) == pytest.approx(
        recording_level(x, 16000, RELATIVE) + 2 * np.log(0.05), abs=1e-4
    )
    absolute = SpeechFeatureConfig(onset=True)
    assert np.abs(speech_features(0.05 * x, 16000, absolute) - speech_features(x, 16000, absolute)).max() > 5


def test_a_noise_floor_reads_as_silence():
    """Pauses over a noise floor 46 dB below the voice are floored like digital silence: the
    same features, and no onset flicker (absolute levels see both)."""
    x, voiced = phrases()
    noisy, _ = phrases(noise=0.0005)
    clean_features, noisy_features = speech_features(x, 16000, RELATIVE), speech_features(noisy, 16000, RELATIVE)
    frames = np.arange(len(clean_features)) * 800
    pause = ~np.convolve(voiced, np.ones(4000), "same").astype(bool)[frames]  # 125 ms from any voice
    assert pause.sum() > 20
    bands = RELATIVE.num_mels
    np.testing.assert_array_equal(clean_features[pause, :bands], -DEFAULT_LEVEL_RANGE)
    assert np.mean(noisy_features[pause, :bands] == -DEFAULT_LEVEL_RANGE) > 0.95
    assert noisy_features[pause, -1].mean() < 0.05 * noisy_features[~pause, -1].mean()  # onsets
    absolute = SpeechFeatureConfig(onset=True)
    flicker = speech_features(noisy, 16000, absolute)[pause, -1].mean()
    assert flicker > 10 * max(noisy_features[pause, -1].mean(), 1e-3)


def test_the_onset_strength_is_of_the_relative_bands():
    x, _ = phrases(seconds=4.0)
    bands = speech_features(x, 16000, SpeechFeatureConfig(level_range=DEFAULT_LEVEL_RANGE))
    onset = speech_features(x, 16000, RELATIVE)[:, -1]
    # the onset compares each frame with the window 50 ms before: one frame at 20 fps
    np.testing.assert_allclose(onset[1:], onset_strength(bands[:-1], bands[1:]), atol=1e-3)


def test_config_levels():
    assert SpeechFeatureConfig().level_range is None  # the paper's absolute log-mel
    assert SpeechFeatureConfig.from_dict({}).level_range is None  # corpora made before relative levels
    assert SpeechFeatureConfig.from_settings([]).level_range == DEFAULT_LEVEL_RANGE  # `moglow prepare`
    assert SpeechFeatureConfig.from_settings(["level_range=null"]).level_range is None
    assert SpeechFeatureConfig.from_settings(["level_range=6"]).relative
    for bad in ("0", "-3", '"loud"'):
        with pytest.raises(ConfigError, match="level_range"):
            SpeechFeatureConfig.from_settings([f"level_range={bad}"])


@pytest.mark.parametrize("chunk", [333, 4000])
def test_a_stream_given_the_level_equals_offline(chunk):
    x, _ = phrases(seconds=5.0)
    stream = StreamingSpeechFeatures(RELATIVE, 16000, level=recording_level(x, 16000, RELATIVE))
    streamed = np.concatenate(feed(stream, x, chunk) + [stream.flush()])
    np.testing.assert_allclose(streamed, speech_features(x, 16000, RELATIVE), atol=1e-4)


def test_a_live_stream_estimates_the_level_and_opens_on_silence_as_silence():
    x, _ = phrases(seconds=30.0)
    x[: 16000 * 2] = 0.0  # two seconds of silence first
    stream = StreamingSpeechFeatures(RELATIVE, 16000)
    streamed = np.concatenate(feed(stream, x, 1600) + [stream.flush()])
    offline = speech_features(x, 16000, RELATIVE)
    bands = RELATIVE.num_mels
    np.testing.assert_allclose(streamed[:30, :bands], -DEFAULT_LEVEL_RANGE, atol=1e-5)  # silence, not speech
    late = slice(20 * 20, None)  # after 20 s the estimate has settled
    assert np.abs(streamed[late] - offline[late]).mean() < 0.05
    with pytest.raises(ConfigError, match="level"):
        StreamingSpeechFeatures(RELATIVE, 16000, level=float("inf"))


@pytest.fixture(scope="module")
def relative_synth():
    return Synthesizer(tiny_checkpoint("upper", lookahead=3, speech_dynamics=True, speech=RELATIVE))


def test_a_relative_model_needs_no_level_shift(relative_synth, tmp_path):
    samples, rate = speech_clip(seconds=2.6)
    motion = relative_synth.generate((samples, rate), samples=2, seed=4)
    quiet = relative_synth.generate((0.1 * samples, rate), samples=2, seed=4)
    assert motion.level_shift == quiet.level_shift == 0.0
    assert quiet.speech_level == pytest.approx(motion.speech_level + 2 * np.log(0.1), abs=1e-4)
    np.testing.assert_allclose(quiet.motion, motion.motion, atol=1e-3)
    level = relative_synth.speech_level((samples, rate))
    assert level == pytest.approx(recording_level(samples, rate, RELATIVE))
    stream = relative_synth.stream(samples=2, seed=4, sample_rate=rate, speech_level=level)
    streamed = np.concatenate(feed(stream, samples, 800) + [stream.flush()], axis=1)
    np.testing.assert_allclose(streamed, motion.motion, rtol=1e-4, atol=1e-4)
    relative_synth.synthesize_to_dir((samples, rate), tmp_path / "out", samples=1)
    settings = json.loads((tmp_path / "out" / "settings.json").read_text())
    assert settings["speech_level"] == pytest.approx(level) and settings["level_shift"] == 0.0


def test_inspect_prints_the_speaking_level(tmp_path):
    x, _ = phrases(seconds=3.0)
    sf.write(tmp_path / "speech.wav", x, 16000, subtype="FLOAT")
    r = moglow("inspect", tmp_path / "speech.wav")
    assert r.returncode == 0 and not r.stderr, r.stderr
    assert f"speaking:    {recording_level(x, 16000, SpeechFeatureConfig()):.2f} log-mel nats" in r.stdout
