"""`moglow experiment` with the tiny preset: conditions, training, samples, evaluation, report; resume."""

import json

import numpy as np
import pytest
import soundfile as sf

from moglow.cli import PRESET_NAMES, main
from moglow.errors import ConfigError
from moglow.evaluation.report import fmt
from moglow.experiment import select_systems
from moglow.training.presets import PRESETS

SPLIT = "val=003_Neutral_2_x_1_0:70-90,test=003_Neutral_2_x_1_0:120-130"


def test_systems_are_the_papers():
    assert [s.name for s in select_systems(False)] == ["MG", "MG-H", "MG-V", "MG-R", "MG-S", "LSTM", "CVAE", "ARP"]
    assert [s.name for s in select_systems(True)] == ["FB-U", "FB-C"]
    assert [s.style for s in select_systems(False, ["mg-h", "MG-S"])] == ["height", "symmetry"]
    with pytest.raises(ConfigError, match="unknown FB-C"):
        select_systems(False, ["FB-C"])
    assert sorted(PRESET_NAMES) == sorted(PRESETS)
    full = PRESETS["paper-full-body"]
    assert (full.moglow.num_steps, full.moglow.hidden, full.lr, full.lr_floor, full.max_steps) == (
        16,
        512,
        2e-3,
        5e-4,
        80_000,
    )


def test_tiny_experiment_runs_and_resumes(data_dir, tmp_path, capsys, monkeypatch):
    from moglow.data.prepare import prepare_corpus

    corpus = prepare_corpus(data_dir / "zeggs-9j", tmp_path / "corpus", split=SPLIT, progress=False)
    out = tmp_path / "exp"
    args = [
        "experiment",
        str(corpus),
        "--data",
        str(data_dir / "zeggs-9j"),
        "--out",
        str(out),
        "--preset",
        "tiny",
        "--systems",
        "MG,MG-H",
        "--variant",
        "MG-F=MG:train_dynamics=false,linear_dynamics=true",
        "--samples",
        "2",
        "--set",
        "progress_bar=false",
        "--set",
        "dev_samples=0",
    ]
    assert main(args) == 0, capsys.readouterr().err
    state = json.loads((out / "experiment.json").read_text())
    assert set(state["systems"]) == {"MG", "MG-H", "MG-F"}
    assert state["systems"]["MG"]["parameters"] > 0 and "test_nll" in state["systems"]["MG"]
    variant = json.loads((out / "runs" / "MG-F" / "config.json").read_text())
    assert variant["train"]["train_dynamics"] is False and variant["train"]["moglow"]["linear_dynamics"] is True
    assert {p.name for p in (out / "samples").iterdir()} == {"MG", "MG-F", "MG-H_15", "MG-H_50", "MG-H_85"}
    report = json.loads((out / "evaluation" / "report.json").read_text())
    assert set(report["groups"]) == {"MG", "MG-F", "MG-H_15", "MG-H_50", "MG-H_85", "GT", "MM", "mean-pose"}
    assert report["kinematics"]["groups"]["GT"]["ratio"]["hip-centric"]["hands"]["speed"] == pytest.approx(1.0)
    assert report["kinematics"]["groups"]["mean-pose"]["stats"]["hip-centric"]["hands"]["speed"] == pytest.approx(0.0)
    [style] = report["style"]
    assert style["channel"] == "height" and list(style["levels"]) == ["15%", "50%", "85%"]
    table = (out / "report.md").read_text()
    assert "| MG-H |" in table and "| MM |" in table and "height control" in table and "beat p (shifted)" in table
    fgd = report["fgd"]
    assert fgd["groups"]["mean-pose"]["fgd"] > fgd["floor"]["fgd"] > fgd["groups"]["GT"]["fgd"]
    assert "FGD floor" in table and f"| {fmt(fgd['floor']['fgd'])} |" in table  # the floor, real against real

    def no_training(*a, **k):
        raise AssertionError("a finished system was trained again")

    monkeypatch.setattr("moglow.experiment.run.train", no_training)
    assert main(args) == 0, capsys.readouterr().err  # everything done: nothing is redone
    assert json.loads((out / "evaluation" / "report.json").read_text()) == report


def test_a_variant_is_its_base_with_settings_and_bad_ones_name_the_argument(data_dir, tmp_path, capsys):
    [mg, variant] = select_systems(False, ["MG-H"], ["MG-H-D=mg-h:flow_speech=none, train_dynamics=false"])
    assert (variant.name, variant.style, variant.model) == ("MG-H-D", "height", "moglow")
    assert variant.overrides() == ["flow_speech=none", "train_dynamics=false"] and not mg.settings
    for text, says in (
        ("MG-X=MG", "NAME=BASE:KEY=VALUE"),
        ("MG-X=MG:hidden", "NAME=BASE:KEY=VALUE"),
        ("MG X=MG:hidden=8", "NAME=BASE:KEY=VALUE"),
        ("MG-X=GPT:hidden=8", "variant MG-X=GPT:hidden=8`: unknown base GPT"),
        ("mg-h=MG:hidden=8", "name mg-h is taken"),
        ("MG-V=MG:hidden=8", "name MG-V is taken"),  # a study system's runs/MG-V, chosen or not
        ("GT=MG:hidden=8", "name GT is taken"),  # the report's truth group
    ):
        with pytest.raises(ConfigError, match=says):
            select_systems(False, ["MG-H"], [text])
    from moglow.data.prepare import prepare_corpus

    corpus = prepare_corpus(data_dir / "zeggs-9j", tmp_path / "corpus", split=SPLIT, progress=False)
    args = ["experiment", str(corpus), "--data", str(data_dir / "zeggs-9j"), "--out", str(tmp_path / "exp")]
    assert main(args + ["--systems", "MG", "--variant", "MG-X=MG:no_such_key=1"]) == 2  # before any training
    assert "no_such_key" in capsys.readouterr().err and not (tmp_path / "exp" / "runs").exists()


def test_a_systems_settings_reach_its_training(tmp_path, monkeypatch):
    from moglow.experiment.run import _train
    from moglow.experiment.systems import System

    seen = {}

    class Stop(Exception):
        pass

    def fake_train(corpus, run, **kwargs):
        seen.update(kwargs)
        raise Stop

    monkeypatch.setattr("moglow.experiment.run.train", fake_train)
    system = System("MG-X", style="radius", settings={"style.radius.speech_dynamics": "true"})
    assert all(not s.settings for s in select_systems(False) + select_systems(True))  # the paper's: the preset's
    with pytest.raises(Stop):
        _train(system, tmp_path, tmp_path, "tiny", ["seed=1"])
    assert seen["overrides"] == ["style.radius.speech_dynamics=true", "seed=1"]
    assert (seen["style"], seen["model"], seen["preset"]) == (["radius"], "moglow", "tiny")
    (tmp_path / "MG-X.done.json").write_text(json.dumps({"step": 5, "settings": {"hidden": "8"}}))
    with pytest.raises(ConfigError, match="MG-X was trained with"):  # a variant renamed to another recipe
        _train(system, tmp_path, tmp_path, "tiny", ["seed=1"])
    (tmp_path / "MG-X.done.json").write_text(json.dumps({"step": 5}))  # a record from before: kept
    assert _train(system, tmp_path, tmp_path, "tiny", ["seed=1"]) == {"step": 5}


def test_intervals_are_the_mean_and_t_interval_of_the_per_run_values():
    from scipy import stats

    from moglow.experiment.summary import cell, interval

    summary = interval([1.0, 2.0, None, 3.0, float("nan")])
    half = stats.t.ppf(0.975, 2) * 1.0 / np.sqrt(3)
    assert (summary["n"], summary["mean"]) == (3, 2.0)
    assert (summary["low"], summary["high"]) == pytest.approx((2 - half, 2 + half))
    assert cell(summary) == "2 [-0.484, 4.484]"
    one = interval([0.93])
    assert (one["low"], one["high"], cell(one)) == (None, None, "0.93")
    assert cell(interval([None])) == "-" and cell(interval([20, 20])) == "20"


def test_bad_folds_seeds_and_speech_name_the_argument(tmp_path, capsys):
    (tmp_path / "speech").mkdir()
    args = ["experiment", str(tmp_path / "corpus"), "--data", str(tmp_path), "--out", str(tmp_path / "exp")]
    assert main(args + ["--speech", str(tmp_path / "speech")]) == 2
    assert "--speech" in (err := capsys.readouterr().err) and "holds no WAV file" in err
    assert main(args + ["--seeds", "0"]) == 2
    assert "--seeds 0" in (err := capsys.readouterr().err) and "give 1 or more" in err


def _short_takes(data_dir, folder, seconds):
    """zeggs-9j's takes cut to their first `seconds` (in code: the sample data stays as it is)."""
    from moglow.audio import load_wav
    from moglow.data.takes import find_takes
    from moglow.motion.bvh import read_bvh, write_bvh

    folder.mkdir()
    for take in find_takes(data_dir / "zeggs-9j"):
        motion = read_bvh(take.bvh)
        write_bvh(motion.slice(0, round(seconds * motion.fps)), folder / take.bvh.name)
        samples, rate = load_wav(take.wav)
        sf.write(folder / take.wav.name, samples[: round(seconds * rate)], rate)
    return folder


@pytest.mark.slow
def test_folds_and_seeds_resume_after_an_interruption_and_report_intervals(data_dir, tmp_path, monkeypatch):
    from moglow.data.fingerprint import corpus_fingerprint
    from moglow.data.folds import fold_ranges, split_spec
    from moglow.data.prepare import prepare_corpus
    from moglow.experiment import run_experiment
    from moglow.experiment.run import _prepare_options
    from moglow.experiment.summary import interval
    from moglow.training.train import train

    takes = _short_takes(data_dir, tmp_path / "takes", 24.0)
    split = "val=003_Neutral_2_x_1_0:12-18,test=003_Neutral_2_x_1_0:18-24"
    corpus = prepare_corpus(takes, tmp_path / "corpus", split=split, progress=False)
    manifest = json.loads((corpus / "manifest.json").read_text())
    again = prepare_corpus(takes, tmp_path / "again", split=split, progress=False, **_prepare_options(manifest))
    assert corpus_fingerprint(again) == corpus_fingerprint(corpus)  # a fold's corpus is prepared like the corpus
    speech = tmp_path / "speech"
    speech.mkdir()
    samples, rate = sf.read(data_dir / "speech" / "beat_2_scott_0_2_2.wav")
    sf.write(speech / "scott.wav", samples[: 10 * rate], rate)
    out = tmp_path / "exp"
    kwargs = dict(preset="tiny", systems=["MG", "MG-H"], samples=1, seed=3, folds=2, seeds=2, speech=speech)
    kwargs["overrides"] = ["progress_bar=false", "dev_samples=0"]
    calls, stop_at = [], [3]

    class Interrupted(Exception):  # as Ctrl-C would (nothing in the experiment catches either)
        pass

    def interrupted(*a, **k):
        calls.append(k["overrides"][-1])
        if len(calls) == stop_at[0]:
            raise Interrupted
        return train(*a, **k)

    monkeypatch.setattr("moglow.experiment.run.train", interrupted)
    with pytest.raises(Interrupted):
        run_experiment(corpus, out, takes, **kwargs)
    assert calls == ["seed=3", "seed=3", "seed=4"]
    calls.clear()
    stop_at[0] = 0
    run_experiment(corpus, out, takes, **kwargs)
    assert calls == ["seed=4"] * 2 + ["seed=3", "seed=3", "seed=4", "seed=4"]  # what was done is kept

    state = json.loads((out / "experiment.json").read_text())
    runs = state["runs"]
    assert [(r["fold"], r["seed"]) for r in runs] == [(0, 3), (0, 4), (1, 3), (1, 4)]
    durations = {t: i["duration_seconds"] for t, i in manifest["takes"].items()}
    for k, ranges in enumerate(fold_ranges(durations, 2)):
        fold = json.loads((out / f"fold{k}" / "corpus" / "manifest.json").read_text())
        assert fold["source"]["split"] == split_spec(ranges)
    tested = sorted((r["test"]["take"], r["test"]["start_seconds"], r["test"]["end_seconds"]) for r in runs[::2])
    assert [(t, a) for t, a, _ in tested] == [("001_Neutral_0_x_1_0", 0), ("003_Neutral_2_x_1_0", 0)]
    assert all(b == pytest.approx(durations[t], abs=0.05) for t, _, b in tested)
    values = [r["rows"]["MG"]["hand speed x"] for r in runs]
    assert state["summary"]["MG"]["hand speed x"] == interval(values) and len(set(values)) == 4
    assert set(state["summary"]) == {"MG", "MG-H", "GT", "MM", "mean-pose"}
    [style] = state["style"]
    assert style["system"] == "MG-H" and all(len(v["run_medians"]) == 4 for v in style["levels"].values())
    assert set(state["speech_summary"]["scott.wav"]) == {"MG", "MG-H"}
    assert state["speech_summary"]["scott.wav"]["MG"]["beat p (shifted)"]["n"] == 4
    assert (out / "figures" / "style_MG-H.png").is_file() and (out / "figures" / "style_MG-H_scott.png").is_file()
    report = (out / "report.md").read_text()
    assert "2 fold(s) x 2 seed(s) = 4 run(s)" in report and "| MG | scott.wav |" in report
    assert "height control (MG-H, scott.wav)" in report and " [" in report
    with pytest.raises(ConfigError, match="number of folds or of seeds"):
        run_experiment(corpus, out, takes, **{**kwargs, "seeds": 3})


def test_jobs_run_the_folds_side_by_side_with_the_same_results(data_dir, tmp_path):
    """`jobs=2` makes the runs in two worker processes; with the same threads per training the
    results equal one job's, and a bad value names the argument."""
    from moglow.data.prepare import prepare_corpus
    from moglow.experiment import run_experiment

    takes = _short_takes(data_dir, tmp_path / "takes", 24.0)
    split = "val=003_Neutral_2_x_1_0:12-18,test=003_Neutral_2_x_1_0:18-24"
    corpus = prepare_corpus(takes, tmp_path / "corpus", split=split, progress=False)
    kwargs = dict(preset="tiny", systems=["MG"], samples=1, folds=2, seeds=1)
    kwargs["overrides"] = ["progress_bar=false", "dev_samples=0", "threads=1"]
    states = []
    for jobs in (1, 2):
        run_experiment(corpus, tmp_path / f"jobs{jobs}", takes, jobs=jobs, **kwargs)
        states.append(json.loads((tmp_path / f"jobs{jobs}" / "experiment.json").read_text()))
    assert [r["fold"] for r in states[1]["runs"]] == [0, 1]

    def results(state):  # every figure but the training's wall time
        return [
            {n: {k: v for k, v in row.items() if k != "train s"} for n, row in r["rows"].items()} for r in state["runs"]
        ]

    assert results(states[0]) == results(states[1]) and states[0]["notes"] == states[1]["notes"]
    with pytest.raises(ConfigError, match="jobs=0"):
        run_experiment(corpus, tmp_path / "jobs0", takes, jobs=0, **kwargs)
