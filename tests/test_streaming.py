"""Streaming synthesis: incremental speech features and frames equal to offline synthesis."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import soundfile as sf
import torch
from conftest import SPEECH
from synthesis_checkpoints import speech_clip, tiny_checkpoint

from moglow.audio import SpeechFeatureConfig, load_wav, speech_features
from moglow.errors import AudioError, ConfigError
from moglow.synthesis import Synthesizer
from moglow.synthesis.speech_stream import StreamingSpeechFeatures


def feed(stream, samples: np.ndarray, chunk: int, seed: int = 0, smallest: int = 1) -> list[np.ndarray]:
    """Push `samples` in chunks of random sizes smallest .. 2 * chunk; returns every push's output."""
    rng = np.random.default_rng(seed)
    out, i = [], 0
    while i < len(samples):
        n = int(rng.integers(smallest, 2 * chunk + 1))
        out.append(stream.push(samples[i : i + n]))
        i += n
    return out


@pytest.mark.parametrize("chunk", [37, 800, 4000, 100_000])
@pytest.mark.parametrize(
    "config", [SpeechFeatureConfig(), SpeechFeatureConfig(fps=30.0, mfcc=4), SpeechFeatureConfig(onset=True)]
)
def test_streamed_features_equal_offline(config, chunk):
    samples, rate = speech_clip(seconds=3.03)
    stream = StreamingSpeechFeatures(config, rate)
    streamed = np.concatenate(feed(stream, samples, chunk) + [stream.flush()])
    offline = speech_features(samples, rate, config)
    assert streamed.shape == offline.shape
    np.testing.assert_allclose(streamed, offline, rtol=0, atol=1e-5)


def test_streamed_features_resample_like_offline():
    path = SPEECH / "trinity_audio3_20sec.wav"
    if not path.is_file():
        pytest.skip(f"sample speech not found at {path}")
    samples, rate = load_wav(path)
    samples = samples[: int(2.5 * rate)]
    config = SpeechFeatureConfig()
    stream = StreamingSpeechFeatures(config, rate)
    streamed = np.concatenate(feed(stream, samples, 3000) + [stream.flush()])
    np.testing.assert_allclose(streamed, speech_features(samples, rate, config), rtol=0, atol=1e-5)


def test_frames_are_final_as_soon_as_their_window_is_complete():
    config = SpeechFeatureConfig()  # hop 800, window 2048: frame t needs samples < 800 t + 1024
    stream = StreamingSpeechFeatures(config, 16000)
    assert len(stream.push(np.zeros(1023, np.float32))) == 0
    assert len(stream.push(np.zeros(1, np.float32))) == 1
    assert len(stream.push(np.zeros(800 * 3, np.float32))) == 3
    assert stream.latency_seconds == pytest.approx(1024 / 16000)


def test_prosody_cannot_stream():
    with pytest.raises(ConfigError, match="prosody"):
        StreamingSpeechFeatures(SpeechFeatureConfig(prosody=True), 16000)


@pytest.fixture(scope="module")
def synth():
    return Synthesizer(tiny_checkpoint("upper", lookahead=3))


@pytest.mark.parametrize("chunk", [100, 800, 3333, 50_000])
def test_stream_equals_offline(synth, chunk):
    samples, rate = speech_clip(seconds=2.6)
    offline = synth.generate((samples, rate), samples=2, seed=11, style={"height": "85%"}).motion
    stream = synth.stream(samples=2, seed=11, style={"height": "85%"}, sample_rate=rate)
    pieces = feed(stream, samples, chunk) + [stream.flush()]
    assert all(p.shape[0] == 2 and p.shape[2] == offline.shape[2] for p in pieces)  # (N, k, Dm)
    streamed = np.concatenate(pieces, axis=1)
    assert streamed.shape == offline.shape
    np.testing.assert_allclose(streamed, offline, rtol=0, atol=1e-5)
    np.testing.assert_allclose(stream.poses(), offline, rtol=0, atol=1e-5)
    motions = stream.motions()
    assert len(motions) == 2 and motions[0].num_frames == offline.shape[1]


def test_frames_come_out_after_the_lookahead(synth):
    r, hop, reach = 3, 800, 1024
    stream = synth.stream(seed=0)
    assert stream.latency_seconds == pytest.approx(r / 20 + reach / 16000)
    samples, _ = speech_clip(seconds=2.0)
    # frame t needs feature frame t + r, final once 800 (t + r) + 1024 samples are in
    dim = synth.pipeline.num_features
    assert stream.push(samples[: hop * r + reach - 1]).shape == (1, 0, dim)
    assert stream.push(samples[hop * r + reach - 1 : hop * r + reach]).shape == (1, 1, dim)
    assert stream.push(samples[hop * r + reach : hop * (r + 5) + reach]).shape == (1, 5, dim)
    stream.push(samples[hop * (r + 5) + reach :])
    assert stream.frames_done == 36  # feature frames 0 .. 38 are final: poses up to 38 - r
    assert stream.flush().shape == (1, 4, dim) and stream.frames_done == 40
    with pytest.raises(AudioError, match="after flush"):
        stream.push(samples[:10])


def test_causal_model_streams():
    synth = Synthesizer(tiny_checkpoint("upper", lookahead=0, style=False))
    samples, rate = speech_clip(seconds=1.7)
    offline = synth.generate((samples, rate), seed=4).motion
    stream = synth.stream(seed=4)
    pieces = [stream.push(samples[:1024])]
    assert pieces[0].shape[1] == 1  # lookahead 0: a frame per complete analysis window
    pieces += [stream.push(samples[1024:]), stream.flush()]
    assert pieces[1].shape[1] == offline.shape[1] - 1 - 1  # all but the last frame (needs end padding)
    np.testing.assert_allclose(np.concatenate(pieces, axis=1), offline, rtol=0, atol=1e-5)


def test_stream_refuses_a_sample_rate_that_is_not_positive(synth):
    with pytest.raises(ConfigError, match="sample_rate=0"):
        synth.stream(sample_rate=0)


def test_stream_of_too_little_audio(synth):
    stream = synth.stream()
    stream.push(np.zeros(100, np.float32))
    with pytest.raises(AudioError, match="too short"):
        stream.flush()


def stereo_clip(seconds: float) -> tuple[np.ndarray, int]:
    """(samples (N, 2) float32, rate): the sample speech with a different tone added to each channel."""
    samples, rate = speech_clip(seconds=seconds)
    tone = 0.05 * np.sin(2 * np.pi * 440 * np.arange(len(samples)) / rate).astype(np.float32)
    return np.stack([samples + tone, samples - 0.5 * tone], axis=1), rate


def test_stereo_stream_equals_offline_synthesis_of_the_stereo_wav(synth, tmp_path):
    stereo, rate = stereo_clip(seconds=2.1)
    path = tmp_path / "stereo.wav"
    sf.write(path, stereo, rate, subtype="FLOAT")
    offline = synth.generate(path, samples=2, seed=3).motion
    stream = synth.stream(samples=2, seed=3, sample_rate=rate)
    streamed = np.concatenate(feed(stream, stereo, 900, smallest=2) + [stream.flush()], axis=1)
    assert streamed.shape == offline.shape
    np.testing.assert_allclose(streamed, offline, rtol=0, atol=1e-5)


@pytest.mark.parametrize(
    "chunk, match",
    [
        (np.zeros(800, np.int16), r"int16; pass float samples in \[-1, 1\]: divide int16 samples by 32768"),
        (np.zeros((2, 800), np.float32), r"shape \(2, 800\).*pass \(samples, channels\)"),
        (np.zeros((800, 2, 1), np.float32), r"pass a 1-D array \(samples,\) or a 2-D array \(samples, channels\)"),
    ],
    ids=["int16", "channels-first", "3-D"],
)
def test_stream_refuses_integer_and_misshaped_chunks(synth, chunk, match):
    stream = synth.stream()
    with pytest.raises(AudioError, match="the audio chunk: samples .*" + match):
        stream.push(chunk)


def test_streaming_band_limited_audio_warns(synth):
    with pytest.warns(UserWarning, match=r"streamed audio: audio at 8000 Hz .* above 4000 Hz .* >= 16000 Hz"):
        synth.stream(sample_rate=8000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        synth.stream(sample_rate=16000)


# --- speech level: a model whose dynamics read the speech's loudness ------------------------


@pytest.fixture(scope="module")
def level_synth():
    return Synthesizer(tiny_checkpoint("upper", lookahead=3, speech_dynamics=True))


@pytest.mark.parametrize("gain", [0.2, 4.0])
def test_the_same_speech_louder_or_quieter_moves_the_same(level_synth, gain):
    samples, rate = speech_clip(seconds=2.6)
    motion = level_synth.generate((samples, rate), samples=2, seed=4)
    scaled = level_synth.generate((gain * samples, rate), samples=2, seed=4)
    # a gain adds 2 log(gain) to every log-mel band: the shift takes it off the loudness
    # (the onsets and the centred windows do not see it)
    assert scaled.level_shift == pytest.approx(
        motion.level_shift - 2 * np.log(gain) * unit_loudness(level_synth), abs=1e-4
    )
    np.testing.assert_allclose(scaled.motion, motion.motion, rtol=1e-4, atol=1e-4)  # float32 features
    stream = level_synth.stream(samples=2, seed=4, sample_rate=rate)  # unmatched: the level shows
    unmatched = np.concatenate(feed(stream, gain * samples, 800) + [stream.flush()], axis=1)
    assert np.abs(unmatched - motion.motion).max() > 1e-2


def unit_loudness(synth) -> float:
    """The drive's loudness change (standardised units) of a 1-nat rise in every band."""
    return float((1.0 / synth.model.speech_std).mean())


def test_a_stream_given_the_level_shift_equals_offline(level_synth):
    samples, rate = speech_clip(seconds=2.6)
    offline = level_synth.generate((samples, rate), samples=2, seed=8)
    assert offline.level_shift == level_synth.level_shift((samples, rate)) != 0.0
    stream = level_synth.stream(samples=2, seed=8, sample_rate=rate, level_shift=offline.level_shift)
    streamed = np.concatenate(feed(stream, samples, 800) + [stream.flush()], axis=1)
    np.testing.assert_allclose(streamed, offline.motion, rtol=1e-4, atol=1e-4)


def test_silence_is_raised_to_pauses_at_most_and_other_models_match_nothing(level_synth, synth):
    pause, speaking = level_synth.model.dynamics.levels.tolist()
    assert speaking > pause  # the levels survive the checkpoint file
    silence = (np.zeros(16000, np.float32), 16000)
    features = torch.from_numpy(np.concatenate(list(level_synth.speech_blocks(silence)[2])))
    model = level_synth.model
    floor = model.standardised_speech(features).mean(-1).max().item()  # silence's loudness
    shift = level_synth.level_shift(silence)
    assert shift == pytest.approx(min(speaking - pause, max(0.0, pause - floor)), abs=1e-5)  # to the pauses at most
    assert floor + shift <= pause + 1e-5  # not to speech
    samples, rate = speech_clip(seconds=2.6)
    assert synth.level_shift((samples, rate)) == 0.0
    assert synth.generate((samples, rate)).level_shift == 0.0
    with pytest.raises(ConfigError, match="level_shift=nan: give a finite number"):
        level_synth.stream(level_shift=float("nan"))
