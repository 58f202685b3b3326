"""Tests of moglow.synthesis: style requests, root paths, outputs, and synthesis end to end."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch
from synthesis_checkpoints import TAKE_067, speech_clip, tiny_checkpoint
from synthetic_motion import turned_z_up

from moglow.errors import AudioError, CheckpointError, ConfigError, StyleError, WriteError
from moglow.formats.checkpoint import read_checkpoint_dict, save_checkpoint
from moglow.model.config import MoGlowConfig
from moglow.motion.bvh import read_bvh, write_bvh
from moglow.synthesis import Synthesizer, synthesize_to_dir
from moglow.synthesis import output as output_module
from moglow.synthesis.style import StylePlan, percentile_value, resolve_style

FPS = 20.0
PERCENTILES = {
    "height": {"5": 1.0, "15": 2.0, "50": 5.0, "85": 8.0, "95": 9.0},
    "speed": {"5": 0.1, "50": 0.5, "95": 0.9},
}


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --- style requests -------------------------------------------------------------------------


def test_percentiles_saved_and_interpolated():
    saved = PERCENTILES["height"]
    assert percentile_value("height", 85, saved) == 8.0
    assert percentile_value("height", 90, saved) == pytest.approx(8.5)
    with pytest.raises(StyleError, match=r"5%, 15%, 50%, 85%, 95%"):
        percentile_value("height", 99, saved)


def test_constants_and_defaults():
    style = resolve_style({"height": "85%", "speed": 0.7}, ["height", "speed"], PERCENTILES, 7, FPS)
    assert style.shape == (7, 2) and style.dtype == np.float32
    np.testing.assert_array_equal(style[:, 0], 8.0)
    np.testing.assert_allclose(style[:, 1], 0.7)
    with pytest.warns(UserWarning, match="far outside the training range"):  # speed 0.1 .. 0.9 in training
        default = resolve_style({"speed": "12.5"}, ["height", "speed"], PERCENTILES, 3, FPS)
    np.testing.assert_array_equal(default[:, 0], 5.0)  # 50th percentile
    np.testing.assert_array_equal(default[:, 1], 12.5)
    assert resolve_style(None, [], {}, 4, FPS).shape == (4, 0)


def test_unknown_channel_names_the_known_ones():
    with pytest.raises(StyleError, match="wiggle.*height, speed"):
        resolve_style({"wiggle": "50%"}, ["height", "speed"], PERCENTILES, 3, FPS)
    with pytest.raises(StyleError, match="not a number"):
        resolve_style({"height": "tall"}, ["height"], PERCENTILES, 3, FPS)


def test_curve_interpolated_to_frames(tmp_path):
    curve = write(tmp_path / "h.csv", "time,value\n0,0\n1,10\n")
    style = resolve_style({"height": str(curve)}, ["height"], PERCENTILES, 21, FPS)
    np.testing.assert_allclose(style[:, 0], np.arange(21) * 0.5, atol=1e-6)
    headerless = write(tmp_path / "g.csv", "0,4\n0.5,4\n1.0,6\n")
    style = resolve_style({"height": headerless}, ["height"], PERCENTILES, 21, FPS)
    assert style[0, 0] == 4.0 and style[20, 0] == 6.0 and style[15, 0] == pytest.approx(5.0)


@pytest.mark.parametrize(
    "text, match",
    [
        ("time,value\n0,1\n", "at least 2 rows"),
        ("time,value\n0,1\n0.5\n1,2\n", "line 3"),
        ("time,value\n0,1\n0.5,x\n", "line 3"),
        ("t,v\n0,1\n1,2\n", "line 1: header"),
        ("time,value\n0,1\n1,2\n0.5,3\n", "line 4: time does not increase"),
        ("time,value\n0,1\n0.5,2\n", r"cover 0.00-0.50 s.*0.00-1.00 s"),
        ("time,value\n0.3,1\n1,2\n", "cover"),
    ],
)
def test_bad_curves_name_file_and_fix(tmp_path, text, match):
    curve = write(tmp_path / "bad.csv", text)
    with pytest.raises(StyleError, match=match) as info:
        resolve_style({"height": str(curve)}, ["height"], PERCENTILES, 21, FPS)
    assert "bad.csv" in str(info.value)


def test_plan_frames_in_pieces_equal_the_whole(tmp_path):
    curve = write(tmp_path / "h.csv", "0,0\n1,10\n")
    plan = StylePlan({"height": str(curve), "speed": np.linspace(0, 1, 21)}, ["height", "speed"], PERCENTILES, FPS)
    whole = plan.frames(0, 21)
    np.testing.assert_array_equal(np.concatenate([plan.frames(0, 5), plan.frames(5, 6), plan.frames(6, 21)]), whole)
    np.testing.assert_allclose(whole[:, 1], np.linspace(0, 1, 21), atol=1e-6)
    with pytest.raises(StyleError, match="h.csv.*cover"):
        plan.frames(21, 23)


@pytest.mark.parametrize("value", [float("nan"), "inf", np.array([1.0, np.nan, 2.0])])
def test_non_finite_style_values_are_refused(value):
    with pytest.raises(StyleError, match="height=.*NaN or infinite"):
        resolve_style({"height": value}, ["height"], PERCENTILES, 3, FPS)


def test_missing_curve_file(tmp_path):
    with pytest.raises(StyleError, match="none.csv: no such file .*give a CSV with columns"):
        resolve_style({"height": str(tmp_path / "none.csv")}, ["height"], PERCENTILES, 5, FPS)


# --- synthesis end to end ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def checkpoint_path(tmp_path_factory):
    ckpt = tiny_checkpoint("upper")
    path = tmp_path_factory.mktemp("run") / "best.pt"
    return save_checkpoint(
        path, ckpt.model, ckpt.pipeline.to_dict(), ckpt.speech_config.to_dict(), ckpt.style, ckpt.train_config, step=7
    )


@pytest.fixture(scope="module")
def synth(checkpoint_path):
    return Synthesizer(checkpoint_path)


@pytest.fixture(scope="module")
def wav(tmp_path_factory):
    samples, rate = speech_clip(seconds=2.37)
    path = tmp_path_factory.mktemp("speech") / "speech.wav"
    sf.write(path, samples, rate, subtype="PCM_16")
    return path


def test_same_seed_same_bvh_bytes_and_samples_differ(checkpoint_path, wav, tmp_path):
    first = synthesize_to_dir(checkpoint_path, wav, tmp_path / "a", samples=2, seed=3)
    second = synthesize_to_dir(checkpoint_path, wav, tmp_path / "b", samples=2, seed=3)
    other = synthesize_to_dir(checkpoint_path, wav, tmp_path / "c", samples=2, seed=4)
    assert [p.name for p in first] == ["sample_000.bvh", "sample_001.bvh", "features.npz", "settings.json"]
    for a, b in zip(first[:2], second[:2]):
        assert a.read_bytes() == b.read_bytes()
    assert first[0].read_bytes() != first[1].read_bytes(), "the samples of a batch must differ"
    assert first[0].read_bytes() != other[0].read_bytes(), "another seed must give another motion"


def test_outputs_features_and_settings(checkpoint_path, wav, tmp_path):
    paths = synthesize_to_dir(checkpoint_path, wav, tmp_path / "out", samples=2, seed=0, style={"height": "85%"})
    with np.load(paths[2], allow_pickle=False) as npz:
        assert npz["motion"].shape[0] == 2 and npz["motion"].shape[1] == npz["speech"].shape[0]
        np.testing.assert_array_equal(npz["style"], 5.0)  # the saved 85th percentile
        assert list(npz["style_names"]) == ["height"]
    settings = json.loads(paths[3].read_text())
    assert settings["seed"] == 0 and settings["style"] == {"height": "85%"} and settings["checkpoint_step"] == 7
    motion = read_bvh(paths[0])
    assert motion.skeleton.num_joints == 9 and motion.fps == pytest.approx(20.0)


@pytest.mark.parametrize("fps", [None, 30.0, 60.0])
def test_duration_within_one_frame_of_the_speech(synth, fps):
    samples, rate = speech_clip(seconds=2.37)
    motion = synth.synthesize((samples, rate), seed=1, fps=fps)[0]
    assert motion.fps == pytest.approx(fps or 20.0)
    assert abs(motion.duration - len(samples) / rate) <= 1.0 / motion.fps


def test_sample_i_of_a_batch_is_the_single_run_with_seed_plus_i(synth):
    speech = speech_clip(seconds=1.5)
    batch = synth.generate(speech, samples=3, seed=4).motion
    for i in range(3):
        alone = synth.generate(speech, samples=1, seed=4 + i).motion
        np.testing.assert_allclose(batch[i], alone[0], rtol=0, atol=1e-5)
    assert np.abs(batch[0] - batch[1]).max() > 0.1


def test_python_api_batch_and_samples_at_the_checkpoints_rate(synth):
    samples, rate = speech_clip(seconds=1.5)
    motions = synth.synthesize(samples, samples=3, seed=1, style={"height": "85%"})
    assert len(motions) == 3 and motions[0].num_frames == 30
    by_path = synth.synthesize((samples, rate), samples=3, seed=1, style={"height": 5.0})
    np.testing.assert_array_equal(motions[2].rotations, by_path[2].rotations)


def test_style_changes_the_motion_and_curves_are_followed(synth, tmp_path):
    samples, rate = speech_clip(seconds=2.0)
    low = synth.generate((samples, rate), seed=2, style={"height": "5%"})
    high = synth.generate((samples, rate), seed=2, style={"height": 10.0})
    assert not np.allclose(low.motion, high.motion)
    curve = write(tmp_path / "h.csv", "time,value\n0,-10\n2,10\n")
    ramp = synth.generate((samples, rate), seed=2, style={"height": str(curve)})
    np.testing.assert_allclose(ramp.style[:, 0], -10 + 20 * np.arange(40) / 20 / 2, atol=1e-5)
    short = write(tmp_path / "short.csv", "0,1\n1,2\n")
    with pytest.raises(StyleError, match="short.csv"):
        synth.generate((samples, rate), style={"height": str(short)})


def test_user_errors(checkpoint_path, synth, tmp_path):
    with pytest.raises(StyleError, match="wiggle.*height"):
        synth.synthesize(speech_clip(seconds=1.0), style={"wiggle": "50%"})
    with pytest.raises(AudioError, match="at least 0.050 s"):
        synth.synthesize((np.zeros(320, np.float32), 16000))
    with pytest.raises(AudioError, match="NaN or infinite"):
        synth.synthesize((np.full(16000, np.nan, np.float32), 16000))
    with pytest.raises(AudioError, match="sample rate 0 Hz"):
        synth.synthesize((np.zeros(16000, np.float32), 0))
    empty = tmp_path / "empty.wav"
    sf.write(empty, np.zeros(0, np.float32), 16000)
    with pytest.raises(AudioError, match="empty.wav"):
        synth.synthesize(empty)
    with pytest.raises(ConfigError, match=f"{checkpoint_path.name} is an upper-body"):
        synth.synthesize(speech_clip(seconds=1.0), root=tmp_path / "path.csv")
    for bad in ({"samples": 0}, {"samples": 1.5}, {"temperature": -1.0}, {"temperature": float("nan")}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            synth.synthesize(speech_clip(seconds=1.0), **bad)
    taken = tmp_path / "taken"
    taken.write_text("mine")
    with pytest.raises(ConfigError, match="taken`: is a file"):
        synth.synthesize_to_dir(speech_clip(seconds=1.0), taken)
    assert taken.read_text() == "mine"
    old = read_checkpoint_dict(checkpoint_path)
    old["format_version"] = 99
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(CheckpointError, match="format_version 99"):
        Synthesizer(tmp_path / "old.pt")


def test_speech_arrays_are_mixed_down_like_the_stereo_wav(synth, tmp_path):
    samples, rate = speech_clip(seconds=1.2)
    stereo = np.stack([samples, 0.5 * samples[::-1]], axis=1)
    path = tmp_path / "stereo.wav"
    sf.write(path, stereo, rate, subtype="FLOAT")
    from_wav, seconds = synth.speech_features(path)
    assert seconds == pytest.approx(1.2, abs=1e-3)
    np.testing.assert_array_equal(synth.speech_features((stereo, rate))[0], from_wav)
    np.testing.assert_array_equal(synth.speech_features(stereo)[0], from_wav)  # at the checkpoint's 16 kHz


@pytest.mark.parametrize(
    "speech, match",
    [
        (
            (np.zeros(16000, np.int16), 16000),
            "samples are int16; pass float samples in [-1, 1]: divide int16 samples by 32768",
        ),
        (np.zeros(16000, np.int16), "divide int16 samples by 32768"),
        ((np.zeros((2, 16000), np.float32), 16000), "more channels (16000) than samples (2); pass (samples, channels)"),
    ],
    ids=["int16-pair", "int16-array", "channels-first"],
)
def test_integer_and_channels_first_speech_arrays_are_refused(synth, speech, match):
    with pytest.raises(AudioError, match=re.escape(match)) as error:
        synth.generate(speech)
    assert str(error.value).startswith("audio samples: ")


@pytest.mark.parametrize(
    "device, available, match",
    [
        ("gpu", {}, "`device=gpu`: not a torch device; use e.g. cpu, cuda, cuda:1 or mps"),
        ("cuda", {"cuda": False}, "`device=cuda`: no CUDA GPU is available to this torch"),
        (
            "cuda:1",
            {"cuda": True},
            "`device=cuda:1`: this machine has 1 CUDA GPU (cuda:0); use one of them or `device=cpu`",
        ),
        ("mps", {"mps": False}, "`device=mps`: no Apple MPS GPU is available to this torch"),
    ],
    ids=["unparsable", "no-cuda", "cuda-index", "no-mps"],
)
def test_unusable_devices_are_config_errors_naming_the_fix(checkpoint_path, monkeypatch, device, available, match):
    if "cuda" in available:
        monkeypatch.setattr(torch.cuda, "is_available", lambda: available["cuda"])
        monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    if "mps" in available:
        monkeypatch.setattr(torch.backends.mps, "is_available", lambda: available["mps"])
    with pytest.raises(ConfigError, match=re.escape(match)) as error:
        Synthesizer(checkpoint_path, device=device)
    assert "gpu" in device or "`device=cpu`" in str(error.value)


def test_8khz_speech_warns_once_naming_the_file(synth, tmp_path):
    samples, rate = speech_clip(seconds=1.0)
    path = tmp_path / "phone.wav"
    sf.write(path, samples[::2], rate // 2, subtype="PCM_16")
    with pytest.warns(UserWarning, match=re.escape(f"{path}: audio at 8000 Hz")) as record:
        synth.synthesize(path)
    assert len(record) == 1 and "bands above 4000 Hz" in str(record[0].message)
    with pytest.warns(UserWarning, match="audio samples: audio at 8000 Hz"):
        synth.synthesize((samples[::2], rate // 2))


def test_outputs_appear_complete_or_not_at_all(checkpoint_path, wav, tmp_path, monkeypatch):
    out = tmp_path / "out"
    real_write = output_module.write_bvh

    def failing_write(motion, path):
        if path.name == "sample_001.bvh":
            raise OSError("disk full")
        real_write(motion, path)

    monkeypatch.setattr(output_module, "write_bvh", failing_write)
    with pytest.raises(WriteError, match="cannot be written.*nothing was written"):  # a clear message, no traceback
        synthesize_to_dir(checkpoint_path, wav, out, samples=2)
    assert list(tmp_path.iterdir()) == [], "a failed run must leave no output and no temporary folder"
    monkeypatch.setattr(output_module, "write_bvh", real_write)
    synthesize_to_dir(checkpoint_path, wav, out, samples=3, seed=1)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(ConfigError, match="already holds"):  # earlier takes are never overwritten
        synthesize_to_dir(checkpoint_path, wav, out, samples=1, seed=2)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before and len(list(tmp_path.iterdir())) == 1


def test_int8_sampling_stays_close_to_float(checkpoint_path):
    samples = speech_clip(seconds=1.0)
    float32 = Synthesizer(checkpoint_path).generate(samples, seed=5)
    int8 = Synthesizer(checkpoint_path, quantize=True).generate(samples, seed=5)
    assert np.abs(int8.motion - float32.motion).max() < 0.05 * np.abs(float32.motion).max()
    assert not np.array_equal(int8.motion, float32.motion), "quantize=True must change the arithmetic"


# --- full body: given root path (FB-C) and generated root (FB-U) -----------------------------


@pytest.fixture(scope="module")
def full_body():
    return Synthesizer(tiny_checkpoint("full"))


@pytest.fixture(scope="module")
def root_control():
    return Synthesizer(tiny_checkpoint("full", root_control=True))


def test_full_body_root_is_generated_and_integrated(full_body):
    from moglow.motion.root import integrate_root

    generation = full_body.generate(speech_clip("full", seconds=2.0), samples=2, seed=0)
    mean, std = full_body.pipeline.feature_mean[:6], full_body.pipeline.feature_std[:6]
    paths = []
    for features, motion in zip(generation.motion, full_body.motions(generation)):
        raw = features[:, :6] * std + mean  # root dx, dz, dyaw, then the hips in the root frame
        xz, _ = integrate_root(raw[:, :3])  # the floor path of the sampled root deltas
        hips = motion.positions[:, 0, [0, 2]]
        # the hips stand at their sampled offset (rotated by the heading) from that path
        np.testing.assert_allclose(
            np.linalg.norm(hips - xz, axis=1), np.linalg.norm(raw[:, [3, 5]], axis=1), rtol=1e-4, atol=1e-3
        )
        assert np.ptp(xz, axis=0).max() > 1.0  # the root moves (cm)
        paths.append(xz)
    assert np.abs(paths[0] - paths[1]).max() > 1.0, "each sample generates its own root path"


def test_given_root_csv_is_followed(root_control, tmp_path):
    path = write(tmp_path / "walk.csv", "time,x,z,heading\n0,0,0,0\n1,50,20,45\n2.5,100,20,90\n")
    generation = root_control.generate(speech_clip("full", seconds=2.0), seed=0, root=str(path))
    motion = root_control.motions(generation)[0]
    frames = np.arange(40) / 20
    expected = np.stack([np.interp(frames, [0, 1, 2.5], [0, 50, 100]), np.interp(frames, [0, 1, 2.5], [0, 20, 20])], 1)
    xz, heading = generation.root.trajectory(40)
    np.testing.assert_allclose(xz, expected, atol=1e-9)
    np.testing.assert_allclose(np.degrees(heading), np.interp(frames, [0, 1, 2.5], [0, 45, 90]), atol=1e-9)
    # the root features the model saw are the path's, and the hips stay over the path
    stats = root_control.pipeline.to_dict()
    deltas = generation.root.deltas()
    standard = (deltas - np.array(stats["feature_mean"][:3])) / np.array(stats["feature_std"][:3])
    np.testing.assert_allclose(generation.motion[0, :, :3], standard[:40], atol=1e-5)
    hips = motion.positions[:, 0, [0, 2]]
    assert np.abs(hips - expected).max() < 50.0  # the hips' offset from the floor path (cm)
    assert np.corrcoef(hips[:, 0], expected[:, 0])[0, 1] > 0.9
    too_short = write(tmp_path / "short.csv", "0,0,0,0\n1,1,1,0\n")
    with pytest.raises(ConfigError, match="short.csv"):
        root_control.generate(speech_clip("full", seconds=2.0), root=str(too_short))


def test_given_root_from_a_reference_bvh(root_control, tmp_path):
    generation = root_control.generate(speech_clip("full", seconds=2.0), seed=0, root=TAKE_067.with_suffix(".bvh"))
    reference = read_bvh(TAKE_067.with_suffix(".bvh"))
    pipeline = root_control.pipeline
    at_model_rate = pipeline.to_target_rate(reference)[0]
    xz, heading = pipeline.root_trajectory(at_model_rate)
    got_xz, got_heading = generation.root.trajectory(40)
    np.testing.assert_allclose(got_xz, xz[:40], atol=1e-6)
    np.testing.assert_allclose(got_heading, heading[:40], atol=1e-6)
    # the model is given the very root features training computes from the take
    np.testing.assert_allclose(generation.motion[0, :, :3], pipeline.transform(at_model_rate)[:40, :3], atol=1e-5)
    short = tmp_path / "short.bvh"
    write_bvh(reference.slice(0, 45), short)  # 1.5 s at 30 fps
    with pytest.raises(ConfigError, match="short.bvh.*31 frames.*reference take at least as long"):
        root_control.generate(speech_clip("full", seconds=2.0), root=short)
    write_bvh(turned_z_up(reference.slice(0, 90)), tmp_path / "zup.bvh")
    with pytest.raises(ConfigError, match=r"zup.bvh: the head is along \+Z"):
        root_control.generate(speech_clip("full", seconds=2.0), root=tmp_path / "zup.bvh")
    exact = tmp_path / "exact.bvh"
    write_bvh(reference.slice(0, 59), exact)  # 1.97 s: 40 speech frames, 40 path frames after the held one
    assert root_control.generate(speech_clip("full", seconds=2.0), root=exact).motion.shape[1] == 40


def test_the_body_is_sampled_given_the_root_ahead(root_control, tmp_path):
    """FB-C: the body of frame t sees the root up to t + r; the two paths part at 1 s."""
    straight = write(tmp_path / "straight.csv", "0,0,0,0\n1,50,0,0\n2.5,125,0,0\n")
    turn = write(tmp_path / "turn.csv", "0,0,0,0\n1,50,0,0\n2.5,125,0,90\n")
    clip = speech_clip("full", seconds=2.0)
    a, b = (root_control.generate(clip, seed=3, root=str(p)) for p in (straight, turn))
    first = int(np.flatnonzero(np.abs(a.root.deltas() - b.root.deltas()).max(1) > 1e-9)[0])  # first root delta apart
    seen = first - root_control.model.config.lookahead  # the first frame whose window holds it
    body_a, body_b = a.motion[0, :, 3:], b.motion[0, :, 3:]
    np.testing.assert_array_equal(body_a[:seen], body_b[:seen])
    assert np.abs(body_a[seen] - body_b[seen]).max() > 1e-4


def test_root_paths_go_with_root_control_models_only(full_body, root_control, tmp_path):
    from moglow.cli import error_message

    path = write(tmp_path / "walk.csv", "0,0,0,0\n3,10,0,0\n")
    with pytest.raises(ConfigError, match=r"^`root=\S*walk.csv`: .*FB-U.*`root_control=True`") as info:
        full_body.generate(speech_clip("full", seconds=1.0), root=str(path))
    # the library names its argument; the command line says it by its flag
    assert info.value.field == "root" and error_message(info.value).startswith(f"--root {path}: ")
    with pytest.raises(ConfigError, match="FB-C.*give one as `root`") as info:
        root_control.generate(speech_clip("full", seconds=1.0))
    assert "give one as --root, a CSV" in error_message(info.value)
    with pytest.raises(ConfigError, match="short.csv"):  # a stream longer than the path
        stream = root_control.stream(root=str(write(tmp_path / "short.csv", "0,0,0,0\n1,10,0,0\n")), sample_rate=16000)
        stream.push(np.zeros(16000 * 2, np.float32))


def test_root_control_streams_like_offline(root_control, tmp_path):
    from test_streaming import feed

    path = write(tmp_path / "walk.csv", "0,0,0,0\n1,50,20,45\n3,100,20,90\n")
    samples, rate = speech_clip("full", seconds=2.0)
    offline = root_control.generate((samples, rate), samples=2, seed=4, root=str(path)).motion
    stream = root_control.stream(samples=2, seed=4, root=str(path), sample_rate=rate)
    feed(stream, samples, 1500)
    stream.flush()
    np.testing.assert_allclose(stream.poses(), offline, rtol=0, atol=1e-5)


# --- the fast sampler against the model's own step ------------------------------------------


def _random_model(
    conditioner: str = "lstm",
    layers: int = 2,
    scale: float = 0.2,
    given_dim: int = 0,
    linear_dynamics: bool | str = False,
    prior: str = "gaussian",
    style_dim: int = 2,
):
    """A small MoGlow of 7 motion channels (the first `given_dim` given) with every parameter
    moved by `scale` * N(0, 1) (larger makes MLPs diverge); linear_dynamics "speech": with
    speech_dynamics, "speech-style": with the style in the residual's scale too."""
    from moglow.model.moglow import MoGlow

    config = MoGlowConfig(
        motion_dim=7,
        speech_dim=4,
        style_dim=style_dim,
        given_dim=given_dim,
        tau=3,
        lookahead=2,
        num_steps=3,
        hidden=12,
        conditioner_layers=layers,
        conditioner=conditioner,
        linear_dynamics=bool(linear_dynamics),
        speech_dynamics=linear_dynamics in ("speech", "speech-style"),
        dynamics_style_scale=linear_dynamics == "speech-style",
        prior=prior,
    )
    model = MoGlow(config, generator=1).eval()
    generator = torch.Generator().manual_seed(2)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(scale * torch.randn(p.shape, generator=generator))
        model.set_normalisation(
            torch.randn(4, generator=generator),
            torch.rand(4, generator=generator) + 0.5,
            torch.randn(style_dim, generator=generator),
            torch.rand(style_dim, generator=generator) + 0.5,
        )
        if config.speech_dynamics:  # drive (x) movement products this large make the rollout diverge
            model.dynamics.weight[:, -model.dynamics.drive_mean.numel() * (1 + config.pose_dim) :] *= 0.1
    return model


def _step_loop(model, speech, style, start, generator, given=None):
    """The reference: MoGlow.step through the FlowStack itself (`StackFrames`) frame by frame,
    speech and given padded with their first frame tau times before and their last r times
    after; (T, Dm) with the given channels first."""
    tau, r = model.config.tau, model.config.lookahead

    def padded(x):
        return torch.cat([x[:1].expand(tau, -1), x, x[-1:].expand(r, -1)])

    g = model.config.given_dim
    external = torch.cat([padded(speech), padded(given)], 1) if g else padded(speech)
    frames = model.frame_flow("reference")
    past, state, poses = start[g:].expand(1, tau, -1), frames.begin(1), []
    with torch.no_grad(), model.sampling():
        for t in range(len(speech)):
            window = model.prepare(external[None, t : t + tau + r + 1], frames).row(0)
            z = model.prior.sample((1,), generator, 1.0, dtype=past.dtype)
            x, _, state = model.step(
                past, window, style[t : t + 1] if model.config.style_dim else None, z, state, frames
            )
            poses.append(x[0])
            past = torch.cat([past[:, 1:], x[:, None]], 1)
    poses = torch.stack(poses)
    return torch.cat([given, poses], 1) if g else poses


@pytest.mark.parametrize(
    "conditioner, scale, given_dim, linear_dynamics, prior, style_dim",
    [
        ("lstm", 0.2, 0, False, "gaussian", 2),
        ("gru", 0.2, 0, False, "gaussian", 2),
        ("mlp", 0.1, 0, False, "gaussian", 2),
        ("lstm", 0.2, 3, False, "gaussian", 2),
        ("lstm", 0.2, 3, True, "gaussian", 2),
        ("lstm", 0.2, 0, False, "student-t", 0),
        ("lstm", 0.2, 0, True, "gaussian", 0),
        ("lstm", 0.2, 3, "speech", "gaussian", 2),
        ("gru", 0.2, 0, "speech", "student-t", 0),
        ("lstm", 0.2, 3, "speech-style", "gaussian", 2),
    ],
)
def test_rollout_equals_the_models_step_loop_per_sample(
    conditioner, scale, given_dim, linear_dynamics, prior, style_dim
):
    from moglow.synthesis.rollout import Rollout, sample

    model = _random_model(
        conditioner, scale=scale, given_dim=given_dim, linear_dynamics=linear_dynamics, prior=prior, style_dim=style_dim
    )
    generator = torch.Generator().manual_seed(5)
    speech, style, start, given = (
        torch.randn(*shape, generator=generator) for shape in ((25, 4), (25, style_dim), (7,), (25, given_dim))
    )
    generators = [torch.Generator().manual_seed(9 + i) for i in range(3)]
    loop = Rollout(
        model,
        model.frame_flow(),
        start,
        generators,
        lambda a, b: style[a:b],
        (lambda a, b: given[a:b]) if given_dim else None,
    )
    got = torch.cat([loop.push(speech[:4]), loop.push(speech[4:]), loop.flush()]).transpose(0, 1)
    assert got.shape == (3, 25, 7) and torch.isfinite(got).all()
    for i in range(3):  # sample i of the batch is the model's step loop alone with its own generator
        expected = _step_loop(
            model, speech, style, start, torch.Generator().manual_seed(9 + i), given if given_dim else None
        )
        torch.testing.assert_close(got[i], expected, rtol=0, atol=1e-5)
    whole = sample(model, speech, style, start, [9, 10, 11], given if given_dim else None)
    # the speech inputs of a chunk are projected in one product, whose rounding depends on the
    # chunk's length on some CPUs (MKL): chunked and whole pushes agree to float32 rounding
    torch.testing.assert_close(whole, got, rtol=0, atol=1e-5)
    assert not torch.allclose(got[0], got[1])


@pytest.mark.parametrize(
    "given_dim, linear_dynamics", [(0, False), (3, False), (0, True), (3, "speech"), (3, "speech-style")]
)
def test_frame_flows_give_the_models_likelihood_and_int8_stays_close(given_dim, linear_dynamics):
    model = _random_model(given_dim=given_dim, linear_dynamics=linear_dynamics)
    generator = torch.Generator().manual_seed(3)
    motion, speech, style = (torch.randn(2, 30, d, generator=generator) for d in (7, 4, 2))
    reference = model.log_likelihood(motion, speech, style)
    for kind in ("reference", "fast"):
        frames = model.frame_flow(kind)
        torch.testing.assert_close(
            model.log_likelihood(motion, speech, style, frames=frames), reference, atol=1e-4, rtol=1e-6
        )
    int8 = model.log_likelihood(motion, speech, style, frames=model.frame_flow("int8"))
    assert (int8 - reference).abs().mean() < 0.01 * reference.abs().mean()
    assert not torch.equal(int8, reference)


@pytest.mark.parametrize("kind", ["reference", "fast"])
@pytest.mark.parametrize("given_dim, linear_dynamics", [(0, False), (3, "speech"), (0, "speech-style")])
def test_the_step_samples_what_the_density_scores(given_dim, linear_dynamics, kind):
    """Frames tau .. W-r-1 of windows sampled by MoGlow.step from noise z score
    log p(z) - log|det dx/dz| under MoGlow.log_likelihood of the finished windows."""
    model = _random_model(given_dim=given_dim, linear_dynamics=linear_dynamics)
    c, generator = model.config, torch.Generator().manual_seed(4)
    speech, given = (torch.randn(1, 16, d, generator=generator).expand(3, -1, -1) for d in (4, given_dim))
    motion = torch.cat([given, torch.randn(3, 16, 7 - given_dim, generator=generator)], -1)
    style = torch.randn(3, 16, 2, generator=generator)
    frames = model.frame_flow(kind)
    external = torch.cat([speech, given], -1)[0]
    state, expected = frames.begin(3), []
    with torch.no_grad(), model.sampling():
        for t in range(c.tau, 16 - c.lookahead):
            window = model.prepare(external[None, t - c.tau : t + c.lookahead + 1], frames).row(0)
            z = model.prior.sample((3,), generator, 1.0)
            x, logdet, state = model.step(motion[:, t - c.tau : t, given_dim:], window, style[:, t], z, state, frames)
            motion[:, t, given_dim:] = x
            expected.append(model.prior.log_prob(z) - logdet)
        scored = model.log_likelihood(motion, speech, style)
    torch.testing.assert_close(scored, torch.stack(expected, 1), atol=2e-4, rtol=1e-5)


def test_rollout_checks_its_given_source_and_survives_a_failed_push():
    from moglow.errors import ConfigError as Uncovered
    from moglow.synthesis.rollout import Rollout

    model = _random_model(given_dim=3)
    generator = torch.Generator().manual_seed(8)
    speech, style, given = (torch.randn(12, d, generator=generator) for d in (4, 2, 3))

    def covered(start, stop):
        if stop > 10:
            raise Uncovered(f"path covers 10 frames, not {stop}")
        return given[start:stop]

    def rollout(source):
        return Rollout(
            model,
            model.frame_flow(),
            torch.zeros(7),
            [torch.Generator().manual_seed(1)],
            lambda a, b: style[a:b],
            source,
        )

    with pytest.raises(ValueError, match="3 given channels"):
        rollout(None)
    loop = rollout(covered)
    first = loop.push(speech[:8])
    with pytest.raises(Uncovered):
        loop.push(speech[8:12])
    assert loop.frames_received == 8
    got = torch.cat([first, loop.push(speech[8:10]), loop.flush()])
    fresh = rollout(covered)
    torch.testing.assert_close(got, torch.cat([fresh.push(speech[:10]), fresh.flush()]), rtol=0, atol=1e-5)


def test_a_checkpoint_whose_given_channels_are_not_root_motion_is_refused(tmp_path):
    from moglow.model.moglow import MoGlow

    ckpt = tiny_checkpoint("upper")  # hip-centric: no root features to give
    config = MoGlowConfig(**{**ckpt.model_config.to_dict(), "given_dim": 3})
    path = save_checkpoint(
        tmp_path / "odd.pt",
        MoGlow(config),
        ckpt.pipeline.to_dict(),
        ckpt.speech_config.to_dict(),
        ckpt.style,
        ckpt.train_config,
        step=0,
    )
    with pytest.raises(CheckpointError, match="odd.pt.*3 of them given.*0 of root motion"):
        Synthesizer(path)


# --- requests that are easy to get wrong from Python -------------------------------------------


def test_style_arrays_must_match_the_frames_and_requests_must_be_mappings(synth):
    clip = speech_clip(seconds=2.0)  # 40 frames
    ramp = np.linspace(-5, 5, 40)
    as_list = synth.generate(clip, seed=1, style={"height": ramp.tolist()})
    np.testing.assert_allclose(as_list.style[:, 0], ramp, atol=1e-6)
    np.testing.assert_array_equal(as_list.motion, synth.generate(clip, seed=1, style={"height": ramp}).motion)
    with pytest.raises(StyleError, match="an array of 120 values for 40 frames of speech at 20 fps"):
        synth.generate(clip, style={"height": np.linspace(-5, 5, 120)})  # a 60 fps curve
    with pytest.raises(StyleError, match="give a mapping of channel to value"):
        synth.generate(clip, style="height=85%")
    with pytest.raises(StyleError, match="not a bool"):
        synth.generate(clip, style={"height": True})


def test_root_requests_from_python_are_checked(root_control, tmp_path):
    from moglow.synthesis import RootPath

    clip = speech_clip("full", seconds=2.0)
    at_60 = RootPath("mine", 60.0, np.zeros((120, 2)), np.zeros(120))
    with pytest.raises(ConfigError, match="root path mine: at 60 fps; give it at the model's 20 fps"):
        root_control.generate(clip, root=at_60)
    with pytest.raises(ConfigError, match="`root=ndarray`: give a CSV or BVH path"):
        root_control.generate(clip, root=np.zeros((10, 4)))
    late = write(tmp_path / "late.csv", "1,0,0,0\n9,10,0,0\n")
    with pytest.raises(ConfigError, match="late.csv: the path starts at 1.00 s; its rows must start at 0 s"):
        root_control.generate(clip, root=str(late))
    reference = read_bvh(TAKE_067.with_suffix(".bvh")).slice(0, 90)
    from moglow.motion.convert import subset_motion

    hips_only = tmp_path / "hips.bvh"  # the root is all a reference path needs
    write_bvh(subset_motion(reference, [0]), hips_only)
    write_bvh(reference, tmp_path / "full.bvh")
    got = root_control.generate(clip, seed=0, root=hips_only).root.trajectory(40)
    want = root_control.generate(clip, seed=0, root=tmp_path / "full.bvh").root.trajectory(40)
    np.testing.assert_allclose(got[0], want[0], atol=1e-6)
    np.testing.assert_allclose(got[1], want[1], atol=1e-9)


def test_threads_and_an_empty_stream(checkpoint_path):
    Synthesizer(checkpoint_path, threads=0)  # torch's default
    with pytest.raises(ConfigError, match="threads=-1"):
        Synthesizer(checkpoint_path, threads=-1)
    with pytest.raises(AudioError, match="no pose frames yet"):
        Synthesizer(checkpoint_path).stream().motions()
