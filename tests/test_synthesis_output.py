"""Synthesis output folders: complete or absent, and never over anyone's files."""

import json

import numpy as np
import pytest
from synthetic_motion import random_motion, symmetric_skeleton

from moglow.errors import ConfigError
from moglow.motion.bvh import read_bvh
from moglow.synthesis.output import write_outputs


def _write(out):
    motions = [random_motion(symmetric_skeleton(), 5, 20.0, seed) for seed in (0, 1)]
    return write_outputs(out, motions, {"motion": np.zeros((2, 5, 3))}, {"seed": 0})


def test_a_new_or_empty_folder_receives_the_samples(tmp_path):
    for out in (tmp_path / "new" / "takes", tmp_path / "empty"):
        if out.name == "empty":
            out.mkdir()
        paths = _write(out)
        assert [p.name for p in paths] == ["sample_000.bvh", "sample_001.bvh", "features.npz", "settings.json"]
        assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)
        assert read_bvh(out / "sample_001.bvh").num_frames == 5
        assert json.loads((out / "settings.json").read_text()) == {"seed": 0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "new"]  # no staging folder left


def test_a_folder_with_files_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "takes"
    _write(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(
        ConfigError,
        match=r"takes`: the folder already holds features.npz, sample_000.bvh, "
        r"sample_001.bvh and 1 more; give a new or empty folder",
    ):
        _write(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "sample_007.bvh").write_text("my take")
    with pytest.raises(ConfigError, match="sample_007.bvh"):
        _write(mine)
    assert (mine / "sample_007.bvh").read_text() == "my take"
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        _write(tmp_path / "file")
