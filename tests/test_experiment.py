"""`moglow experiment` with the tiny preset: conditions, training, samples, evaluation, report; resume."""

import json

import pytest

from moglow.cli import PRESET_NAMES, main
from moglow.errors import ConfigError
from moglow.evaluation.systems import select_systems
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
        "--samples",
        "2",
        "--set",
        "progress_bar=false",
        "--set",
        "dev_samples=0",
    ]
    assert main(args) == 0, capsys.readouterr().err
    state = json.loads((out / "experiment.json").read_text())
    assert set(state["systems"]) == {"MG", "MG-H"}
    assert state["systems"]["MG"]["parameters"] > 0 and "test_nll" in state["systems"]["MG"]
    assert {p.name for p in (out / "samples").iterdir()} == {"MG", "MG-H_15", "MG-H_50", "MG-H_85"}
    report = json.loads((out / "evaluation" / "report.json").read_text())
    assert set(report["groups"]) == {"MG", "MG-H_15", "MG-H_50", "MG-H_85", "GT", "MM", "mean-pose"}
    assert report["kinematics"]["groups"]["GT"]["ratio"]["hip-centric"]["hands"]["speed"] == pytest.approx(1.0)
    assert report["kinematics"]["groups"]["mean-pose"]["stats"]["hip-centric"]["hands"]["speed"] == pytest.approx(0.0)
    [style] = report["style"]
    assert style["channel"] == "height" and list(style["levels"]) == ["15%", "50%", "85%"]
    table = (out / "report.md").read_text()
    assert "| MG-H |" in table and "| MM |" in table and "height control" in table and "beat p (shifted)" in table

    def no_training(*a, **k):
        raise AssertionError("a finished system was trained again")

    monkeypatch.setattr("moglow.training.train.train", no_training)
    assert main(args) == 0, capsys.readouterr().err  # everything done: nothing is redone
    assert json.loads((out / "evaluation" / "report.json").read_text()) == report
