"""Tests of moglow.data: pairing takes, splits, alignment and `prepare_corpus` end to end, on
synthetic BVH + WAV takes written to tmp_path and on the zeggs sample corpora (read in place)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from conftest import ZEGGS_067, ZEGGS_9J

from moglow.audio import SpeechFeatureConfig, load_wav, speech_features
from moglow.audio.features import DEFAULT_LEVEL_RANGE
from moglow.data import Corpus, WindowDataset, describe_corpus, find_takes, parse_split, prepare_corpus
from moglow.data.prepare import _speech_per_phase
from moglow.data.splits import SplitRange, default_split, take_timelines
from moglow.errors import ConfigError, CorpusError
from moglow.motion.bvh import parse_bvh, read_bvh
from moglow.motion.resample import phase_sequences
from moglow.style import style_signals

FPS = 60
JOINTS = [  # name, parent, offset: a symmetric skeleton facing +z, its left at +x, Y up
    ("Hips", -1, (0, 90, 0)),
    ("Spine", 0, (0, 10, 0)),
    ("Neck", 1, (0, 40, 0)),
    ("Head", 2, (0, 10, 0)),
    ("RightArm", 1, (-15, 35, 0)),
    ("RightForeArm", 4, (-25, 0, 0)),
    ("RightHand", 5, (-25, 0, 0)),
    ("LeftArm", 1, (15, 35, 0)),
    ("LeftForeArm", 7, (25, 0, 0)),
    ("LeftHand", 8, (25, 0, 0)),
]


def bvh_text(seconds: float, seed: int, arm_z: float = 0.0) -> str:
    """A take of smooth random joint rotations; arm_z degrees on both arms' Z raises the left
    hand and lowers the right."""
    lines, depth = ["HIERARCHY"], 0

    def close_to(d):
        nonlocal depth
        while depth > d:
            depth -= 1
            lines.append("\t" * depth + "}")

    for j, (name, parent, offset) in enumerate(JOINTS):
        d = _depth(j)
        close_to(d)
        tab = "\t" * d
        lines += [
            f"{tab}{'ROOT' if parent < 0 else 'JOINT'} {name}",
            tab + "{",
            f"{tab}\tOFFSET {offset[0]} {offset[1]} {offset[2]}",
        ]
        pos = "Xposition Yposition Zposition " if parent < 0 else ""
        lines.append(f"{tab}\tCHANNELS {6 if parent < 0 else 3} {pos}Zrotation Yrotation Xrotation")
        depth = d + 1
        if not any(p == j for _, p, _ in JOINTS):
            lines += [f"{tab}\tEnd Site", tab + "\t{", f"{tab}\t\tOFFSET 0 5 0", tab + "\t}"]
    close_to(0)
    T = int(round(seconds * FPS))
    t = np.arange(T)[:, None] / FPS
    rng = np.random.default_rng(seed)
    freq, phase, amp = rng.uniform(0.2, 1.5, (1, 30)), rng.uniform(0, 6, (1, 30)), rng.uniform(5, 25, (1, 30))
    angles = amp * np.sin(2 * np.pi * freq * t + phase)
    angles[:, [12, 21]] += arm_z  # RightArm, LeftArm Zrotation
    root = np.concatenate([2 * np.sin(t), 90 + np.sin(3 * t), np.cos(t)], axis=1)
    values = np.concatenate([root, angles], axis=1)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {1 / FPS:.10f}"]
    lines += [" ".join(f"{v:.5f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def _depth(j: int) -> int:
    return 0 if JOINTS[j][1] < 0 else 1 + _depth(JOINTS[j][1])


def make_take(folder, name, seconds=6.0, audio_seconds=None, seed=0, arm_z=0.0, wav_folder=None):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.bvh").write_text(bvh_text(seconds, seed, arm_z))
    n = int(round((seconds if audio_seconds is None else audio_seconds) * 16000))
    rng = np.random.default_rng(seed + 100)
    audio = 0.3 * np.sin(2 * np.pi * 220 * np.arange(n) / 16000) * (rng.random(n) > 0.3) + 0.01 * rng.normal(size=n)
    wav_folder = wav_folder or folder
    wav_folder.mkdir(parents=True, exist_ok=True)
    sf.write(wav_folder / f"{name}.wav", audio, 16000, subtype="PCM_16")


def prepare(data, out, **kw):
    kw.setdefault("progress", False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # synthetic takes pair and align exactly: no warnings
        return prepare_corpus(data, out, **kw)


@pytest.fixture(scope="module")
def two_takes(tmp_path_factory):
    data = tmp_path_factory.mktemp("two_takes")
    make_take(data, "a_take", seconds=6.0, seed=1)
    make_take(data, "b_take", seconds=5.0, seed=2, arm_z=50.0)
    corpus_dir = prepare(data, data.parent / "two_takes_corpus")
    return data, corpus_dir


# --- pairing --------------------------------------------------------------------------------


def test_takes_pair_by_stem_and_unpaired_files_are_reported(tmp_path):
    make_take(tmp_path, "a", seconds=1.0)
    (tmp_path / "b.bvh").write_text(bvh_text(1.0, 0))
    sf.write(tmp_path / "c.wav", np.zeros(1600), 16000)
    (tmp_path / "notes.txt").write_text("ignored")
    with pytest.warns(UserWarning, match=r"2 file\(s\).*b\.bvh.*c\.wav"):
        takes = find_takes(tmp_path)
    assert [(t.name, t.bvh.name, t.wav.name) for t in takes] == [("a", "a.bvh", "a.wav")]


def test_takes_in_motion_and_audio_subfolders(tmp_path):
    make_take(tmp_path / "motion", "x", seconds=1.0, wav_folder=tmp_path / "audio")
    make_take(tmp_path / "motion", "y", seconds=1.0, wav_folder=tmp_path / "audio")
    (tmp_path / "motion" / "y.csv").write_text("time,energy\n0,1\n")
    takes = find_takes(tmp_path)
    assert [t.name for t in takes] == ["x", "y"]
    assert takes[0].wav.parent.name == "audio" and takes[0].csv is None and takes[1].csv.name == "y.csv"


def test_no_pairs_is_an_error(tmp_path):
    (tmp_path / "a.bvh").write_text(bvh_text(1.0, 0))
    with pytest.warns(UserWarning), pytest.raises(CorpusError, match="no take found.*1 BVH and 0 WAV"):
        find_takes(tmp_path)
    with pytest.raises(CorpusError, match="no such folder"):
        find_takes(tmp_path / "missing")


# --- splits ---------------------------------------------------------------------------------


def test_parse_split():
    assert parse_split("test=003_Neutral_2_x_1_0:90-130,val=003_Neutral_2_x_1_0:70-90") == [
        SplitRange("test", "003_Neutral_2_x_1_0", 90.0, 130.0),
        SplitRange("val", "003_Neutral_2_x_1_0", 70.0, 90.0),
    ]
    assert parse_split(" test = b : 2.5- , val=a") == [SplitRange("test", "b", 2.5, None), SplitRange("val", "a")]
    for bad, match in [
        ("test", "SPLIT=TAKE"),
        ("train=a:0-1", "unknown split"),
        ("test=a:x-2", "seconds"),
        ("test=a:5-2", "START < END"),
        ("test=a:1-2-3", "SPLIT=TAKE"),
    ]:
        with pytest.raises(CorpusError, match=match):
            parse_split(bad)


def test_timelines_hold_out_ranges_and_train_on_the_rest():
    durations = {"a": 10.0, "b": 20.0}
    lines = take_timelines(durations, parse_split("test=b:15-30,val=b:5-10"))
    assert lines == {
        "a": [("train", 0.0, 10.0)],
        "b": [("train", 0.0, 5.0), ("val", 5.0, 10.0), ("train", 10.0, 15.0), ("test", 15.0, 20.0)],
    }
    with pytest.raises(CorpusError, match="no take 'c'.*a, b"):
        take_timelines(durations, parse_split("test=c"))
    with pytest.raises(CorpusError, match="overlap"):
        take_timelines(durations, parse_split("test=b:5-10,val=b:8-12"))
    with pytest.raises(CorpusError, match="only 10.00 s long"):
        take_timelines(durations, parse_split("test=a:12-"))


def test_default_split_holds_out_the_end_of_the_last_take():
    lines = take_timelines({"b": 100.0, "a": 50.0}, default_split({"b": 100.0, "a": 50.0}))
    assert lines["a"] == [("train", 0.0, 50.0)]
    assert [(s, round(x, 6), round(y, 6)) for s, x, y in lines["b"]] == [
        ("train", 0.0, 70.0),
        ("val", 70.0, 80.0),
        ("test", 80.0, 100.0),
    ]


# --- prepare --------------------------------------------------------------------------------


def test_prepared_layout_segments_and_variants(two_takes):
    data, out = two_takes
    m = json.loads((out / "manifest.json").read_text())
    assert m["format_version"] == 1 and m["fps"] == 20.0
    assert {k: m["takes"][k]["frames"] for k in m["takes"]} == {"a_take": 120, "b_take": 100}
    assert m["features"]["style"] == ["height", "speed", "radius", "symmetry"]
    assert len(m["features"]["speech"]) == 27 and m["speech"] == SpeechFeatureConfig.from_settings([]).to_dict()
    assert m["speech"]["level_range"] == DEFAULT_LEVEL_RANGE  # relative to each recording's level
    assert set(m["style"]["percentiles"]["height"]) == {"5", "15", "50", "85", "95"}
    assert set(m["normalisation"]) == {"motion", "speech", "style"}
    held_out = [s for s in m["segments"] if s["split"] != "train"]
    assert {(s["take"], s["variant"], s["split"]) for s in held_out} == {
        ("b_take", "phase0", "val"),
        ("b_take", "phase0", "test"),
    }
    variants = {s["variant"] for s in m["segments"]}
    assert variants == {f"phase{p}{m}" for p in range(3) for m in ("", "-mirrored")}
    for file, info in m["files"].items():  # segments tile each file, in order
        segs = [s for s in m["segments"] if s["file"] == file]
        assert segs[0]["start"] == 0 and segs[-1]["stop"] == info["frames"]
        assert all(x["stop"] == y["start"] for x, y in zip(segs, segs[1:]))
    b0 = [s for s in m["segments"] if s["file"] == "arrays/b_take.phase0.npz"]
    assert [(s["split"], s["stop"] - s["start"]) for s in b0] == [("train", 70), ("val", 10), ("test", 20)]
    assert m["files"]["arrays/b_take.phase0-mirrored.npz"]["frames"] == 70  # mirrored: training only
    corpus = Corpus.load(out)
    assert corpus.dims() == {"motion": corpus.pipeline.num_features, "speech": 27, "style": 4}
    assert sorted(p.name for p in out.iterdir()) == ["arrays", "manifest.json", "pipeline.json"]
    assert not list(out.parent.glob(".two_takes_corpus*"))  # no temporary folder left


def test_speech_matches_what_synthesis_computes_from_the_wav(two_takes):
    data, out = two_takes
    corpus = Corpus.load(out)
    samples, rate = load_wav(data / "a_take.wav")
    expected = speech_features(samples, rate, SpeechFeatureConfig.from_settings([]))  # as synthesis, whole WAV
    assert len(expected) >= 120
    np.testing.assert_allclose(corpus.arrays["arrays/a_take.phase0.npz"]["speech"], expected[:120], atol=1e-5)
    stats = corpus.manifest["normalisation"]["speech"]
    assert len(stats["mean"]) == 27 and min(stats["std"]) > 0


def test_timing_only_speech_features(two_takes, tmp_path):
    data, _ = two_takes
    config = SpeechFeatureConfig(log_mel=False, prosody=True, onset=True)
    corpus = Corpus.load(prepare(data, tmp_path / "timing", speech=config))
    samples, rate = load_wav(data / "a_take.wav")
    expected = speech_features(samples, rate, config, num_frames=120)
    np.testing.assert_allclose(corpus.arrays["arrays/a_take.phase0.npz"]["speech"], expected, atol=1e-5)
    assert "(not features), mfcc 0, prosody True, onset True" in describe_corpus(corpus.directory)
    with pytest.raises(ConfigError, match="onset=True at fps=30"):
        prepare(data, tmp_path / "fast", fps=30.0, speech=SpeechFeatureConfig(fps=30.0, onset=True))


def test_mirrored_copies_get_their_own_style_height_follows_the_left_hand(two_takes):
    _, out = two_takes
    corpus = Corpus.load(out)
    original = corpus.arrays["arrays/b_take.phase0.npz"]["style"][:70]
    mirrored = corpus.arrays["arrays/b_take.phase0-mirrored.npz"]["style"]
    assert mirrored[:, 0].mean() > original[:, 0].mean() + 20  # b_take's left hand is raised
    # speed, radius and symmetry do not change when a symmetric skeleton is mirrored
    np.testing.assert_allclose(mirrored[:, 1:], original[:, 1:], rtol=1e-4, atol=1e-3)
    mirrored = mirrored[:, 0]
    pipeline = corpus.pipeline
    seq = pipeline.to_target_rate(read_bvh(two_takes[0] / "b_take.bvh"))[0]
    right, left = pipeline.hand_joints
    left_height = style_signals(
        pipeline.hip_centric_positions(seq), 20.0, left, right, pipeline.lateral_axis, names=("height",)
    )[:70, 0]
    np.testing.assert_allclose(mirrored, left_height, atol=0.05)


def test_phase_speech_is_centred_on_the_phase_frames_also_with_fewer_frames_than_phases():
    """A 2-frame 60 fps take gives 2 phases at 20 fps, not 3: phase 1 is still at 1/60 s."""
    motion = parse_bvh(bvh_text(1.0, seed=0), "take").slice(0, 2)
    sequences = phase_sequences(motion, 20.0)
    assert len(sequences) == 2
    samples = np.random.default_rng(0).normal(0, 0.1, 1600).astype(np.float32)
    config = SpeechFeatureConfig()
    at_60 = speech_features(samples, 16000, SpeechFeatureConfig(fps=60.0, n_fft=config.resolved_n_fft), num_frames=2)
    phases = _speech_per_phase(samples, 16000, config, sequences, motion.fps, "take.wav")
    np.testing.assert_allclose(np.concatenate(phases), at_60, rtol=1e-6)


def test_csv_and_constant_style_channels(tmp_path):
    data = tmp_path / "data"
    make_take(data, "t1", seconds=3.0, seed=3)
    make_take(data, "t2", seconds=3.0, seed=4)
    for name in ("t1", "t2"):
        (data / f"{name}.csv").write_text("time,clock\n0,0\n100,100\n")
    (data / "metadata.json").write_text(json.dumps({"t1": {"mood": 1}, "t2": {"mood": -1}}))
    out = prepare(data, tmp_path / "corpus", style=["height", "csv:clock", "mood=constant:mood"])
    corpus = Corpus.load(out)
    assert corpus.style_names == ["height", "clock", "mood"]
    for s in corpus.segments("train"):
        style = corpus.arrays[s.file]["style"][s.start : s.stop]
        # the clock channel is the frame's time in the take: frame i of phase p is at i/20 + p/60 s
        assert s.start_seconds == pytest.approx(int(s.variant[5]) / 60)
        np.testing.assert_allclose(style[:, 1], s.start_seconds + np.arange(s.length) / 20.0, atol=1e-4)
        assert np.all(style[:, 2] == (1.0 if s.take == "t1" else -1.0))
    (data / "metadata.json").unlink()
    with pytest.raises(CorpusError, match="metadata.json: not found"):
        prepare(data, tmp_path / "corpus2", style=["mood=constant:mood"])


@pytest.mark.parametrize(
    "preset, problem", [("upper-body", "no right hand joint"), ("full-body", "no left/right joints")]
)
def test_a_skeleton_that_does_not_fit_names_the_bvh(tmp_path, preset, problem):
    make_take(tmp_path / "data", "odd", seconds=1.0)
    bvh = tmp_path / "data" / "odd.bvh"
    bvh.write_text(bvh_text(1.0, 0).replace("Right", "Dexter").replace("Left", "Sinister"))
    with pytest.raises(ConfigError, match=rf"odd\.bvh: .*{problem}"):
        prepare(tmp_path / "data", tmp_path / "corpus", preset=preset)


def test_split_spec_by_take_and_time_range(tmp_path):
    make_take(tmp_path / "data", "a", seconds=4.0, seed=5)
    make_take(tmp_path / "data", "b", seconds=4.0, seed=6)
    out = prepare(tmp_path / "data", tmp_path / "corpus", split="test=a:1-2,val=b:3-")
    corpus = Corpus.load(out)
    assert [(s.take, s.start_seconds, s.end_seconds) for s in corpus.segments("test")] == [("a", 1.0, 2.0)]
    assert [(s.take, s.length) for s in corpus.segments("val")] == [("b", 20)]
    a0 = [s for s in corpus.segments("train") if s.file == "arrays/a.phase0.npz"]
    assert [(s.start, s.stop) for s in a0] == [(0, 20), (40, 80)]
    with pytest.raises(CorpusError, match="no training data"):
        prepare(tmp_path / "data", tmp_path / "none", split="test=a,val=b")


def test_length_mismatch_is_trimmed_with_a_warning_or_refused(tmp_path):
    make_take(tmp_path / "long_audio", "x", seconds=3.0, audio_seconds=3.5)
    with pytest.warns(UserWarning, match="take x: motion lasts 3.000 s, audio 3.500 s"):
        out = prepare_corpus(tmp_path / "long_audio", tmp_path / "c1", progress=False)
    assert json.loads((out / "manifest.json").read_text())["takes"]["x"]["duration_seconds"] == 3.0
    make_take(tmp_path / "short_audio", "y", seconds=3.0, audio_seconds=2.5)
    with pytest.warns(UserWarning, match="cut to 2.500 s"):
        out = prepare_corpus(tmp_path / "short_audio", tmp_path / "c2", progress=False)
    assert Corpus.load(out).manifest["takes"]["y"]["frames"] == 50
    make_take(tmp_path / "far", "z", seconds=3.0, audio_seconds=5.0)
    with pytest.raises(CorpusError, match=r"take z: motion .*z\.bvh lasts 3.000 s but audio .*z\.wav lasts 5.000 s"):
        prepare_corpus(tmp_path / "far", tmp_path / "c3", progress=False)
    assert not (tmp_path / "c3").exists()
    with pytest.warns(UserWarning):
        prepare_corpus(tmp_path / "far", tmp_path / "c3", max_mismatch_seconds=2.5, progress=False)


def test_take_without_a_common_frame_is_refused_naming_it(tmp_path):
    make_take(tmp_path / "data", "blip", seconds=0.5, audio_seconds=0.005)  # 80 samples: no 60 fps frame
    with pytest.raises(CorpusError, match=r"take blip: .*blip\.wav.*less than one motion frame"):
        prepare_corpus(tmp_path / "data", tmp_path / "corpus", progress=False)
    assert not (tmp_path / "corpus").exists()


def test_rerun_gives_byte_identical_files(two_takes, tmp_path):
    data, first = two_takes
    second = prepare(data, tmp_path / "again")
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(second) for p in second.rglob("*") if p.is_file())
    for f in files:
        assert (first / f).read_bytes() == (second / f).read_bytes(), f
    prepare(data, second)  # replacing a corpus in place gives it back unchanged
    assert all((first / f).read_bytes() == (second / f).read_bytes() for f in files)


def test_interrupted_run_leaves_no_corpus_and_keeps_the_old_one(two_takes, tmp_path, monkeypatch):
    data, _ = two_takes
    import moglow.data.prepare as prep

    real_save, calls = prep.save_npz, []

    def interrupted(path, arrays):
        calls.append(path)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real_save(path, arrays)

    monkeypatch.setattr(prep, "save_npz", interrupted)
    with pytest.raises(KeyboardInterrupt):
        prepare(data, tmp_path / "corpus")
    assert list(tmp_path.iterdir()) == []  # neither the corpus nor its temporary folder

    monkeypatch.setattr(prep, "save_npz", real_save)
    out = prepare(data, tmp_path / "corpus")
    before = (out / "manifest.json").read_bytes()
    calls.clear()
    monkeypatch.setattr(prep, "save_npz", interrupted)
    with pytest.raises(KeyboardInterrupt):
        prepare(data, out, split="test=a_take:0-1")
    assert (out / "manifest.json").read_bytes() == before and Corpus.load(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corpus"]


def test_failed_final_rename_puts_the_old_corpus_back(two_takes, tmp_path, monkeypatch):
    data, _ = two_takes
    out = prepare(data, tmp_path / "corpus")
    before = (out / "manifest.json").read_bytes()
    import moglow.data.prepare as prep

    real_replace = prep.os.replace

    def failing(src, dst):
        if Path(src).name.startswith(".corpus.partial-"):
            raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(prep.os, "replace", failing)
    with pytest.raises(OSError):
        prepare(data, out, split="test=a_take:0-1")
    monkeypatch.undo()
    assert (out / "manifest.json").read_bytes() == before and Corpus.load(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corpus"]


def test_a_half_written_folder_is_refused(tmp_path, two_takes):
    _, out = two_takes
    half = tmp_path / "half"
    (half / "arrays").mkdir(parents=True)
    (half / "pipeline.json").write_bytes((out / "pipeline.json").read_bytes())
    with pytest.raises(CorpusError, match="incomplete corpus.*re-run moglow prepare"):
        Corpus.load(half)


def test_refuses_to_overwrite_a_folder_that_is_not_a_corpus(tmp_path, two_takes):
    data, _ = two_takes
    precious = tmp_path / "mine"
    precious.mkdir()
    (precious / "thesis.tex").write_text("keep me")
    with pytest.raises(CorpusError, match="not a moglow corpus"):
        prepare(data, precious)
    assert (precious / "thesis.tex").read_text() == "keep me"
    (tmp_path / "file").write_text("x")
    with pytest.raises(CorpusError, match="not a folder"):
        prepare(data, tmp_path / "file")
    (tmp_path / "empty").mkdir()
    assert Corpus.load(prepare(data, tmp_path / "empty"))


def test_bad_options(tmp_path, two_takes):
    data, _ = two_takes
    with pytest.raises(ConfigError, match="upper-body, full-body"):
        prepare(data, tmp_path / "c", preset="legs")
    with pytest.raises(ConfigError, match="fps"):
        prepare(data, tmp_path / "c", speech=SpeechFeatureConfig(fps=30.0))
    for option, value in [
        ("max_mismatch_seconds", -1.0),
        ("style_window_seconds", 0.0),
        ("percentiles", (50, 101)),
        ("max_mismatch_seconds", float("nan")),
    ]:
        with pytest.raises(ConfigError, match=option):
            prepare(data, tmp_path / "c", **{option: value})
    assert not (tmp_path / "c").exists()


def test_describe_corpus(two_takes):
    text = describe_corpus(two_takes[1])
    for expected in ("a_take", "b_take", "test", "val  ", "height", "95%", "27 log-mel"):
        assert expected in text


# --- the sample corpora (read in place) -----------------------------------------------------


@pytest.mark.parametrize("preset", ["upper-body", "full-body"])
def test_zeggs_067(tmp_path, data_dir, preset):
    out = prepare_corpus(
        ZEGGS_067, tmp_path / "corpus", preset=preset, split="test=067_Speech_2_x_1_0:50-", progress=False
    )
    corpus = Corpus.load(out)
    take = corpus.manifest["takes"]["067_Speech_2_x_1_0"]
    assert take["source_fps"] == 30.0 and take["phases"] == 1 and take["frames"] == 1377
    assert sum(s.length for s in corpus.segments("test")) == 377 and corpus.segments("val") == []
    full = preset == "full-body"
    assert corpus.feature_names["motion"][:3] == (
        ["root.dx", "root.dz", "root.dyaw"] if full else ["Spine.expmap.x", "Spine.expmap.y", "Spine.expmap.z"]
    )
    assert not any("Index" in n or "Thumb" in n for n in corpus.feature_names["motion"])
    item = WindowDataset(corpus, "train", 80, seed=0)[0]
    assert item["motion"].shape == (80, corpus.dims()["motion"]) and item["style"].shape == (80, 4)
    pct = corpus.manifest["style"]["percentiles"]
    assert 0 < pct["speed"]["50"] < 500 and -1 <= pct["symmetry"]["5"] < pct["symmetry"]["95"] <= 1


def test_zeggs_9j_with_the_suggested_split(tmp_path, data_dir):
    split = "test=003_Neutral_2_x_1_0:90-130,val=003_Neutral_2_x_1_0:70-90"
    corpus = Corpus.load(prepare_corpus(ZEGGS_9J, tmp_path / "corpus", split=split, progress=False))
    assert {k: t["frames"] for k, t in corpus.manifest["takes"].items()} == {
        "001_Neutral_0_x_1_0": 2429,
        "003_Neutral_2_x_1_0": 2600,
    }
    assert sum(s.length for s in corpus.segments("val")) == 400
    assert sum(s.length for s in corpus.segments("test")) == 800
    assert len({s.variant for s in corpus.segments("train")}) == 6


def test_band_limited_takes_warn_once_each_naming_the_file(tmp_path, data_dir):
    import soundfile
    from scipy.signal import resample_poly

    from moglow.audio import load_wav

    for name in ("001_Neutral_0_x_1_0", "003_Neutral_2_x_1_0"):
        (tmp_path / f"{name}.bvh").symlink_to(data_dir / "zeggs-9j" / f"{name}.bvh")
        samples, rate = load_wav(data_dir / "zeggs-9j" / f"{name}.wav")
        soundfile.write(tmp_path / f"{name}.wav", resample_poly(samples, 8000, rate).astype(np.float32), 8000)
    with pytest.warns(UserWarning, match="at 8000 Hz") as caught:
        prepare_corpus(tmp_path, tmp_path / "corpus", progress=False)
    named = sorted(str(w.message).split(":")[0] for w in caught if "8000 Hz" in str(w.message))
    assert named == [str(tmp_path / f"{n}.wav") for n in ("001_Neutral_0_x_1_0", "003_Neutral_2_x_1_0")]
