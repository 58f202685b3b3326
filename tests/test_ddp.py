"""Lightning DDP on two CPU processes (gloo): the same training as one process with twice the batch.

Each run is `python -m moglow train ... --set accelerator=cpu --set devices=2`, which Lightning
runs as two processes (the second re-runs the command). Two processes with batch B train on the
items one process with batch 2B does, with the same data-dropout masks (seeded per item) and the
same ActNorm initialisation (the first step's batches of all ranks), and DDP averages their
gradients, so the two follow one loss curve up to the order of float32 sums.
"""

import csv
import os
import subprocess
import sys

import pytest
import torch

from moglow.synthesis.checkpoint import load_checkpoint

COMMON = ["progress_bar=false", "log_every=1", "val_every=5", "checkpoint_every=10", "seed=3"]
DDP = ["accelerator=cpu", "devices=2"]
TOLERANCE = {"rtol": 1e-4, "atol": 1e-5}  # float32 sums in another order, over 20 Adam steps


@pytest.fixture(scope="module")
def corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    return prepare_corpus(data_dir / "zeggs-9j", tmp_path_factory.mktemp("corpus") / "zeggs-9j", progress=False)


def _train(corpus, run, settings, resume=False):
    """`moglow train` in a new Python process; its stderr on failure."""
    command = [sys.executable, "-m", "moglow", "train", str(corpus), "--out", str(run)]
    command += ["--resume"] if resume else ["--preset", "tiny"]
    for item in settings:
        command += ["--set", item]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def _rows(run, column):
    """{step: value} of a metrics.csv column; each step's row appears once."""
    with open(run / "logs" / "metrics.csv") as f:
        rows = [(int(r["step"]), float(r[column])) for r in csv.DictReader(f) if r[column]]
    assert len({step for step, _ in rows}) == len(rows), f"{column}: a step logged twice"
    return dict(rows)


def _state(path):
    return torch.load(path, weights_only=True)["state_dict"]


@pytest.fixture(scope="module")
def ddp_run(corpus, tmp_path_factory):
    run = tmp_path_factory.mktemp("ddp") / "run"
    done = _train(corpus, run, COMMON + DDP + ["batch_size=2", "max_steps=20"])
    assert done.stdout.count("best checkpoint") == 1  # the second process says nothing
    return run


def test_two_processes_with_batch_b_follow_one_with_batch_2b(corpus, ddp_run, tmp_path):
    one = tmp_path / "one"
    _train(corpus, one, COMMON + ["accelerator=cpu", "batch_size=4", "micro_batch=2", "max_steps=20"])
    for column in ("val/nll_frame", "train/grad_norm", "train/nll_frame"):
        a, b = _rows(ddp_run, column), _rows(one, column)
        assert sorted(a) == sorted(b) and a, column
        for step in a:
            assert a[step] == pytest.approx(b[step], rel=TOLERANCE["rtol"]), (column, step)
    for name in ("best.pt", "last.pt"):
        for key, value in _state(one / name).items():
            torch.testing.assert_close(_state(ddp_run / name)[key], value, **TOLERANCE)
    checkpoint = load_checkpoint(ddp_run / "best.pt")
    assert checkpoint.step == load_checkpoint(one / "best.pt").step
    assert sorted(p.name for p in (ddp_run / "samples").iterdir()) == sorted(
        p.name for p in (one / "samples").iterdir()
    )


def test_ddp_resumes_exactly(corpus, ddp_run, tmp_path):
    """10 steps, then --resume to 20, both on two processes, equal 20 in one go."""
    split = tmp_path / "split"
    _train(corpus, split, COMMON + DDP + ["batch_size=2", "max_steps=10"])
    _train(corpus, split, ["max_steps=20"], resume=True)
    for key, value in _state(ddp_run / "last.pt").items():
        torch.testing.assert_close(_state(split / "last.pt")[key], value, rtol=1e-5, atol=1e-6)
    assert _rows(split, "val/nll_frame") == pytest.approx(_rows(ddp_run, "val/nll_frame"), rel=1e-5)


def test_ddp_stops_early_on_both_processes(corpus, tmp_path):
    """A validation NLL that stops improving ends both processes at the same step (a rank that
    went on alone would wait forever for the other in its next all-reduce)."""
    run = tmp_path / "early"
    settings = COMMON + DDP + ["batch_size=2", "max_steps=200", "val_every=2", "patience=1", "lr=0.05"]
    done = _train(corpus, run, settings)
    assert "stopping early" in done.stderr
    stop = max(_rows(run, "val/nll_frame"))
    assert stop < 199
    assert load_checkpoint(run / "last.pt").step == stop + 1
