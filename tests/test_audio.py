"""moglow.audio: WAV loading and speech features (checked against librosa, a test-only dependency)."""

import json
import math
import re
import warnings

import librosa
import numpy as np
import pytest
import soundfile as sf
from conftest import SPEECH, ZEGGS_9J

from moglow.audio import SpeechFeatureConfig, as_mono_float, load_wav, speech_features, wav_features
from moglow.audio.features import DEFAULT_LEVEL_RANGE, _hz_to_mel, _mel_to_hz
from moglow.audio.pitch import F0_MAX_HZ, F0_MIN_HZ, log_f0_track, yin, yin_frame_length
from moglow.errors import AudioError, ConfigError

ZEGGS_WAV = ZEGGS_9J / "001_Neutral_0_x_1_0.wav"
TRINITY_WAV = SPEECH / "trinity_audio3_20sec.wav"


def librosa_log_mel(y, config, hop_length):
    mel = librosa.feature.melspectrogram(
        y=y,
        sr=config.sample_rate,
        n_fft=config.resolved_n_fft,
        hop_length=hop_length,
        window="hann",
        center=True,
        pad_mode="constant",
        power=2.0,
        n_mels=config.num_mels,
        fmin=config.fmin,
        fmax=config.fmax,
        htk=False,
        norm="slaney",
    )
    return np.log(np.maximum(mel.T, config.log_floor))


# --- log-mel against librosa ------------------------------------------------------------------


@pytest.mark.parametrize(
    "wav, seconds, config",
    [
        (ZEGGS_WAV, 10.0, SpeechFeatureConfig()),  # 16 kHz, 20 fps: hop 800, n_fft 2048
        (TRINITY_WAV, 5.0, SpeechFeatureConfig(sample_rate=44100, fps=30.0, num_mels=40, fmin=60.0, fmax=12000.0)),
    ],
)
def test_log_mel_matches_librosa_where_the_hop_is_an_integer(data_dir, wav, seconds, config):
    samples, rate = load_wav(wav)
    assert rate == config.sample_rate and config.hop_length.is_integer()
    y = samples[: int(seconds * rate)]
    ours = speech_features(y, rate, config)
    theirs = librosa_log_mel(y, config, int(config.hop_length))
    assert ours.shape == (round(seconds * config.fps), config.num_mels)
    np.testing.assert_allclose(np.exp(ours), np.exp(theirs[: len(ours)]), rtol=1e-4)


def test_non_integer_hop_centres_frame_t_on_round_t_sr_over_fps(data_dir):
    """fps 30 at 16 kHz (hop 533.3): frame t is librosa's hop-1 STFT column round(t * 1600 / 3)."""
    config = SpeechFeatureConfig(fps=30.0, n_fft=1024)
    samples, rate = load_wav(ZEGGS_WAV)
    y = samples[16000 * 20 : 16000 * 20 + 8000]  # 0.5 s of speech
    ours = speech_features(y, rate, config)
    every_sample = librosa_log_mel(y, config, hop_length=1)
    centres = np.floor(np.arange(len(ours)) * 1600 / 3 + 0.5).astype(int)
    assert len(ours) == 15 and list(centres[:4]) == [0, 533, 1067, 1600]
    np.testing.assert_allclose(np.exp(ours), np.exp(every_sample[centres]), rtol=1e-4)
    off_by_one = np.exp(every_sample[centres[1:] + 1])
    assert np.max(np.abs(np.exp(ours[1:]) / off_by_one - 1)) > 1e-3  # the check can see one sample


def test_mfcc_is_the_orthonormal_dct_of_the_log_mel(data_dir):
    samples, rate = load_wav(ZEGGS_WAV)
    features = speech_features(samples[: 16000 * 5], rate, SpeechFeatureConfig(mfcc=13))
    log_mel, mfcc = features[:, :27], features[:, 27:]
    expected = librosa.feature.mfcc(S=log_mel.T, n_mfcc=13, dct_type=2, norm="ortho").T
    np.testing.assert_allclose(mfcc, expected, rtol=1e-4, atol=1e-4)


def test_slaney_mel_scale_is_linear_below_1khz_and_inverts():
    hz = np.array([0.0, 200.0, 999.0, 1000.0, 4000.0, 8000.0])
    np.testing.assert_allclose(_hz_to_mel(hz), librosa.hz_to_mel(hz, htk=False), rtol=1e-12)
    np.testing.assert_allclose(_mel_to_hz(_hz_to_mel(hz)), hz, rtol=1e-12, atol=1e-9)


# --- silence, frame counts, padding -----------------------------------------------------------


def test_silence_gives_finite_features_at_the_log_floor():
    config = SpeechFeatureConfig(mfcc=13, prosody=True)
    features = speech_features(np.zeros(16000, np.float32), 16000, config)
    assert features.shape == (20, config.num_features) and np.isfinite(features).all()
    np.testing.assert_allclose(features[:, :27], math.log(config.log_floor), rtol=1e-6)
    assert (features[:, -1] == 0).all()  # unvoiced


@pytest.mark.parametrize(
    "num_samples, rate, fps, frames",
    [
        (16000, 16000, 20.0, 20),
        (16399, 16000, 20.0, 20),
        (16400, 16000, 20.0, 21),
        (66150, 44100, 30.0, 45),
        (16000, 16000, 29.97, 30),
        (100, 16000, 20.0, 0),
    ],
)
def test_frame_count_is_duration_times_fps_rounded_half_up(num_samples, rate, fps, frames):
    config = SpeechFeatureConfig(fps=fps)
    samples = np.random.default_rng(0).normal(0, 0.1, num_samples).astype(np.float32)
    assert speech_features(samples, rate, config).shape == (frames, 27)


def test_num_frames_trims_or_pads_with_silence():
    config = SpeechFeatureConfig()
    samples = np.random.default_rng(1).normal(0, 0.1, 32000).astype(np.float32)
    full = speech_features(samples, 16000, config)
    np.testing.assert_allclose(speech_features(samples, 16000, config, num_frames=30), full[:30], atol=1e-5)
    padded = speech_features(samples, 16000, config, num_frames=46)
    np.testing.assert_allclose(padded[:40], full, atol=1e-5)  # log units: 1e-5 relative power
    # frame 42 is centred 2 frames (1600 samples) past the end: its 2048-sample window sees only zeros
    np.testing.assert_allclose(padded[42:], math.log(config.log_floor), rtol=1e-6)


# --- prosody ----------------------------------------------------------------------------------


def tone(f0, seconds=1.0, rate=16000, harmonics=1, amplitude=0.5):
    t = np.arange(int(seconds * rate)) / rate
    k = np.arange(1, harmonics + 1)[:, None]
    return (amplitude * (np.sin(2 * np.pi * f0 * k * t) / k).sum(axis=0)).astype(np.float32)


@pytest.mark.parametrize("f0, harmonics, rate", [(200.0, 1, 16000), (211.0, 1, 44100), (110.0, 20, 16000)])
def test_pitch_of_a_tone_is_found_within_3_percent(f0, harmonics, rate):
    """A sine, a non-integer period after resampling, and a sawtooth-like tone (octave errors)."""
    features = speech_features(tone(f0, rate=rate, harmonics=harmonics), rate, SpeechFeatureConfig(prosody=True))
    interior = features[1:-1]  # the end frames half see the zero padding
    assert (interior[:, -1] == 1).all()
    np.testing.assert_allclose(np.exp(interior[:, -2]), f0, rtol=0.03)


def test_log_energy_of_a_sine_is_log_half_amplitude_squared():
    features = speech_features(tone(200.0, amplitude=0.5), 16000, SpeechFeatureConfig(prosody=True))
    np.testing.assert_allclose(features[2:-2, -3], math.log(0.5**2 / 2), atol=1e-3)


def test_noise_is_unvoiced_and_log_f0_is_interpolated_through_it():
    rate = 16000
    noise = np.random.default_rng(2).normal(0, 0.2, rate).astype(np.float32)
    samples = np.concatenate([tone(150.0), noise, tone(300.0)])
    features = speech_features(samples, rate, SpeechFeatureConfig(prosody=True))
    voiced, log_f0 = features[:, -1], features[:, -2]
    assert voiced[23:37].mean() < 0.1 and voiced[3:17].all() and voiced[43:57].all()
    gap = log_f0[20:41]
    assert np.all(np.diff(gap) >= -1e-6) and math.log(150) - 0.03 < gap.min() and gap.max() < math.log(300) + 0.03


# --- every WAV format gives the features of the same signal at 16 kHz -------------------------


def comb_signal(rate, top_hz, seconds=1.55):
    """Mono test signal (sines every 31 Hz from 100 Hz to top_hz, under a smooth envelope) and a
    second, independent component: a stereo file holds (s + d, s - d), whose average is s."""
    t = np.arange(round(seconds * rate)) / rate
    freqs = np.arange(100.0, top_hz, 31.0)
    phases = np.random.default_rng(3).uniform(0, 2 * np.pi, len(freqs))
    envelope = np.sin(np.pi * t / seconds) ** 2 * (0.6 + 0.4 * np.sin(2 * np.pi * 3 * t))
    s = 0.25 * envelope * np.sin(2 * np.pi * freqs * t[:, None] + phases).sum(axis=1) / np.sqrt(len(freqs))
    return s, 0.1 * envelope * np.sin(2 * np.pi * 523 * t)


@pytest.mark.parametrize("subtype", ["PCM_16", "PCM_24", "PCM_32", "FLOAT"])
@pytest.mark.parametrize("channels", [1, 2])
@pytest.mark.parametrize("rate", [8000, 16000, 22050, 44100, 48000])
def test_every_format_gives_the_features_of_the_16khz_signal(tmp_path, rate, channels, subtype):
    """Tolerances (natural-log units, 0.01 = 1 % power): the polyphase resampler's passband
    ripple moves band powers by about 0.3 % (measured <= 0.0029), so 0.005 for 24/32-bit and
    float files; 16-bit quantisation noise (-101 dBFS) adds up to 2.7 % (measured) in the
    quietest frames of the envelope, so 0.05 there. Only bands below the signal's top
    frequency (0.42 x the file's rate, at most 7 kHz) hold signal in both files."""
    config = SpeechFeatureConfig(prosody=True)
    top_hz = min(0.42 * rate, 7000.0)
    s, d = comb_signal(rate, top_hz)
    path = tmp_path / "take.wav"
    sf.write(path, s if channels == 1 else np.stack([s + d, s - d], axis=1), rate, subtype=subtype)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*take.wav: audio at 8000 Hz", UserWarning)  # see the band-limit test
        features = wav_features(path, config)
    reference = speech_features(comb_signal(16000, top_hz)[0].astype(np.float32), 16000, config)
    assert features.shape == reference.shape == (31, config.num_features)
    band_tops = _mel_to_hz(np.linspace(0.0, _hz_to_mel(config.fmax), config.num_mels + 2))[2:]
    compared = np.flatnonzero(band_tops <= top_hz)
    assert len(compared) >= 19
    atol = 0.05 if subtype == "PCM_16" else 0.005
    np.testing.assert_allclose(features[:, compared], reference[:, compared], atol=atol)
    np.testing.assert_allclose(features[:, -3], reference[:, -3], atol=atol)  # log energy
    np.testing.assert_array_equal(features[:, -1], reference[:, -1])  # voicing


# --- loading real files and refusing bad ones -------------------------------------------------


def test_trinity_44k_stereo_loads_mixed_down(data_dir):
    samples, rate = load_wav(TRINITY_WAV)
    raw, _ = sf.read(TRINITY_WAV, dtype="float32")
    assert rate == 44100 and raw.shape[1] == 2 and samples.dtype == np.float32
    np.testing.assert_allclose(samples, raw.mean(axis=1), atol=1e-7)
    features = wav_features(TRINITY_WAV, SpeechFeatureConfig())
    assert features.shape == (round(len(samples) / rate * 20), 27) and np.isfinite(features).all()


@pytest.mark.parametrize("name", sorted(p.name for p in SPEECH.glob("*.wav")))
def test_speech_files_load(data_dir, name):
    samples, rate = load_wav(SPEECH / name)
    info = sf.info(SPEECH / name)
    assert rate == info.samplerate and samples.shape == (info.frames,)
    assert samples.dtype == np.float32 and np.abs(samples).max() <= 1.0 and samples.std() > 1e-3


def test_float_samples_beyond_full_scale_are_clipped(tmp_path):
    path = tmp_path / "loud.wav"
    sf.write(path, np.array([0.5, 1.5, -2.0, 0.0]), 16000, subtype="FLOAT")
    samples, _ = load_wav(path)
    np.testing.assert_array_equal(samples, [0.5, 1.0, -1.0, 0.0])


def test_arrays_are_mixed_down_like_wav_files(tmp_path):
    stereo = np.random.default_rng(0).uniform(-0.9, 0.9, (1000, 3)).astype(np.float32)
    path = tmp_path / "three.wav"
    sf.write(path, stereo, 16000, subtype="FLOAT")
    mono = as_mono_float(stereo, "array")
    assert mono.shape == (1000,) and mono.dtype == np.float32
    np.testing.assert_array_equal(mono, load_wav(path)[0])
    np.testing.assert_array_equal(as_mono_float(stereo[:, :1].astype(np.float64), "array"), stereo[:, 0])
    assert as_mono_float(stereo[:, 0].astype(np.float64), "array").dtype == np.float32


@pytest.mark.parametrize(
    "samples, match",
    [
        (np.zeros(100, np.int16), r"samples are int16; pass float samples in [-1, 1]: divide int16 samples by 32768"),
        (np.zeros(100, np.int32), r"divide int32 samples by 2147483648"),
        (np.zeros(100, np.uint8), r"convert uint8 samples with `(audio - 128) / 128`"),
        (np.zeros(100, bool), r"samples are bool; pass float samples in [-1, 1]"),
        (np.zeros((2, 100), np.float32), r"more channels (100) than samples (2); pass (samples, channels)"),
        (np.zeros((10, 2, 2), np.float32), r"shape (10, 2, 2); pass a 1-D array (samples,) or a 2-D array"),
        (np.float32(0.5), r"shape (); pass a 1-D array"),
    ],
    ids=["int16", "int32", "uint8", "bool", "channels-first", "3-D", "scalar"],
)
def test_integer_and_misshaped_arrays_are_refused_with_the_fix(samples, match):
    with pytest.raises(AudioError, match=re.escape(match)) as error:
        as_mono_float(samples, "my speech")
    assert str(error.value).startswith("my speech: ")


def test_band_limited_audio_warns_once_naming_source_and_rate(tmp_path):
    config = SpeechFeatureConfig()  # fmax 8000 Hz
    tone = (0.1 * np.sin(2 * np.pi * 300 * np.arange(8000) / 8000)).astype(np.float32)
    with pytest.warns(UserWarning) as record:
        speech_features(tone, 8000, config)
    assert len(record) == 1
    message = str(record[0].message)
    assert message.startswith("audio samples: audio at 8000 Hz")
    assert "bands above 4000 Hz (of 0-8000 Hz) are empty" in message and ">= 16000 Hz" in message
    path = tmp_path / "phone.wav"
    sf.write(path, tone, 8000, subtype="PCM_16")
    with pytest.warns(UserWarning, match=re.escape(f"{path}: audio at 8000 Hz")) as record:
        wav_features(path, config)
    assert len(record) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        speech_features(np.zeros(16000, np.float32), 16000, config)
        speech_features(np.zeros(12000, np.float32), 12000, SpeechFeatureConfig(fmax=6000.0))


def write_bytes(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    return path


BAD_FILES = {
    "empty": (b"", "empty (0 bytes)"),
    "id3_mp3": (b"ID3\x04\x00\x00\x00\x00\x00\x21" + bytes(range(256)) * 4, "looks like MP3 data"),
    "frame_sync_mp3": (b"\xff\xfb\x90\x64" + bytes(1000), "looks like MP3 data"),
    "m4a": (b"\x00\x00\x00\x20ftypM4A \x00\x00\x02\x00" + bytes(500), "looks like MP4/M4A data"),
    "text": (b"speaker,start,end\nalice,0.0,1.5\n" * 20, "text file"),
    "garbage": (bytes(np.random.default_rng(4).integers(0, 256, 2000, dtype=np.uint8)), "cannot be read as audio"),
}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_bad_files_raise_audio_error_naming_file_and_problem(tmp_path, kind):
    data, message = BAD_FILES[kind]
    path = write_bytes(tmp_path, f"{kind}.wav", data)
    with pytest.raises(AudioError, match=re.escape(message)) as error:
        load_wav(path)
    assert f"{kind}.wav" in str(error.value)
    if "MP" in message:
        assert "ffmpeg -i" in str(error.value)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(AudioError, match="nothing.wav: no such file"):
        load_wav(tmp_path / "nothing.wav")
    with pytest.raises(AudioError, match="is a folder"):
        load_wav(tmp_path)


def test_wav_without_samples(tmp_path):
    path = tmp_path / "header_only.wav"
    sf.write(path, np.zeros(0), 16000, subtype="PCM_16")
    with pytest.raises(AudioError, match="header_only.wav: holds no audio samples"):
        load_wav(path)


def test_nan_samples(tmp_path):
    path = tmp_path / "corrupt.wav"
    sf.write(path, np.array([0.0, 0.1, np.nan, np.inf, 0.0]), 16000, subtype="FLOAT")
    with pytest.raises(AudioError, match=r"corrupt.wav: 2 samples are NaN or infinite \(first at sample 2"):
        load_wav(path)


@pytest.mark.parametrize("rate", [6000, 96000])
def test_unsupported_sample_rates(tmp_path, rate):
    path = tmp_path / f"at_{rate}.wav"
    sf.write(path, np.zeros(rate // 10), rate, subtype="PCM_16")
    expected = f"at_{rate}.wav: sample rate {rate} Hz is not supported (supported: 8000-48000 Hz)"
    with pytest.raises(AudioError, match=re.escape(expected)):
        load_wav(path)


# --- configuration ----------------------------------------------------------------------------


def test_config_round_trips_through_json():
    for config in [SpeechFeatureConfig(), SpeechFeatureConfig(fps=30.0, n_fft=1024, mfcc=13, prosody=True)]:
        assert SpeechFeatureConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert SpeechFeatureConfig.from_dict({"num_mels": 40}) == SpeechFeatureConfig(num_mels=40)


def test_config_names_and_sizes():
    config = SpeechFeatureConfig(num_mels=4, mfcc=2, prosody=True)
    assert config.num_features == len(config.feature_names) == 9
    assert config.feature_names == [
        "mel_0",
        "mel_1",
        "mel_2",
        "mel_3",
        "mfcc_0",
        "mfcc_1",
        "log_energy",
        "log_f0",
        "voiced",
    ]


def test_timing_only_features_are_the_last_channels_of_the_full_ones():
    timing = SpeechFeatureConfig(log_mel=False, prosody=True, onset=True)
    assert timing.feature_names == ["log_energy", "log_f0", "voiced", "onset"] and timing.num_features == 4
    samples, rate = load_wav(ZEGGS_WAV)
    samples = samples[: 3 * rate]
    full = speech_features(samples, rate, SpeechFeatureConfig(prosody=True, onset=True))
    np.testing.assert_array_equal(speech_features(samples, rate, timing), full[:, -4:])
    with pytest.raises(ConfigError, match="log_mel=False"):
        SpeechFeatureConfig(log_mel=False)  # no channel left


def test_onset_strength_rises_where_sound_starts():
    rate, fps = 16000, 20.0
    samples = np.zeros(4 * rate, dtype=np.float32)
    noise = np.random.default_rng(0).normal(0, 0.3, int(0.3 * rate)).astype(np.float32)
    for start in (0.5, 2.0):
        samples[int(start * rate) : int(start * rate) + len(noise)] = noise
    onset = speech_features(samples, rate, SpeechFeatureConfig(log_mel=False, onset=True))[:, 0]
    assert onset.shape == (80,) and onset[0] == 0 and (onset >= 0).all()
    top = np.sort(np.argsort(onset)[-2:]) / fps  # the two strongest frames: a window's reach before each start
    np.testing.assert_allclose(top, [0.5, 2.0], atol=0.1)


def test_settings_from_the_command_line():
    config = SpeechFeatureConfig.from_settings(["prosody=true", "num_mels=8", "n_fft=null"], fps=30.0)
    assert config == SpeechFeatureConfig(fps=30.0, prosody=True, num_mels=8, level_range=DEFAULT_LEVEL_RANGE)
    with pytest.raises(ConfigError, match="expected key=value"):
        SpeechFeatureConfig.from_settings(["prosody"])
    with pytest.raises(ConfigError, match="'prosody=yes'.*true, false"):
        SpeechFeatureConfig.from_settings(["prosody=yes"])
    with pytest.raises(ConfigError, match="onset=1 is invalid"):
        SpeechFeatureConfig.from_settings(["onset=1"])


@pytest.mark.parametrize(
    "rate, fps, n_fft", [(16000, 20.0, 2048), (16000, 60.0, 1024), (22050, 30.0, 2048), (48000, 20.0, 8192)]
)
def test_automatic_n_fft_is_the_power_of_two_spanning_two_hops(rate, fps, n_fft):
    assert SpeechFeatureConfig(sample_rate=rate, fps=fps).resolved_n_fft == n_fft
    assert SpeechFeatureConfig(sample_rate=rate, fps=fps, n_fft=512).resolved_n_fft == 512


def test_config_refuses_unknown_keys():
    with pytest.raises(ConfigError, match="unknown key.*'n_mels'.*known keys: fps"):
        SpeechFeatureConfig.from_dict({"n_mels": 27})


@pytest.mark.parametrize(
    "field, value",
    [
        ("fps", 0.0),
        ("sample_rate", 16000.5),
        ("sample_rate", 96000),
        ("num_mels", 0),
        ("fmax", 9000.0),
        ("fmin", -1.0),
        ("n_fft", 8),
        ("mfcc", 28),
        ("prosody", "yes"),
        ("log_floor", 0.0),
        ("fps", "20"),
    ],
)
def test_config_refuses_bad_values_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=f"{field}="):
        SpeechFeatureConfig.from_dict({field: value})


def test_too_many_bands_for_the_fft_is_a_config_error():
    with pytest.raises(ConfigError, match="num_mels=128 holds no FFT bin at n_fft=64"):
        speech_features(np.zeros(1600, np.float32), 16000, SpeechFeatureConfig(num_mels=128, n_fft=64))


def test_yin_on_frames_and_the_log_f0_track():
    rate = 16000
    length = yin_frame_length(rate)
    t = np.arange(length) / rate
    frames = np.stack([np.sin(2 * np.pi * 123.0 * t), np.zeros(length)])
    pitch = yin(frames, rate)
    assert pitch[0, 1] == 1.0 and abs(pitch[0, 0] / 123.0 - 1) < 0.01
    np.testing.assert_array_equal(pitch[1], [0.0, 0.0])  # silence is unvoiced
    track = log_f0_track(np.array([0.0, 100.0, 0.0, 400.0, 0.0]), np.array([False, True, False, True, False]))
    np.testing.assert_allclose(track[[0, 1, 3, 4]], np.log([100, 100, 400, 400]))
    assert np.isclose(track[2], 0.5 * (np.log(100) + np.log(400)))  # linear in log F0
    np.testing.assert_allclose(log_f0_track(np.zeros(3), np.zeros(3, bool)), 0.5 * np.log(F0_MIN_HZ * F0_MAX_HZ))
