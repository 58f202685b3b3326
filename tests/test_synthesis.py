"""Tests of moglow.synthesis: style requests, root paths, outputs, and synthesis end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from moglow.errors import StyleError
from moglow.synthesis.style import StylePlan, percentile_value, resolve_style

FPS = 20.0
PERCENTILES = {"height": {"5": 1.0, "15": 2.0, "50": 5.0, "85": 8.0, "95": 9.0},
               "speed": {"5": 0.1, "50": 0.5, "95": 0.9}}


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


@pytest.mark.parametrize("text, match", [
    ("time,value\n0,1\n", "at least 2 rows"),
    ("time,value\n0,1\n0.5\n1,2\n", "line 3"),
    ("time,value\n0,1\n0.5,x\n", "line 3"),
    ("t,v\n0,1\n1,2\n", "line 1: header"),
    ("time,value\n0,1\n1,2\n0.5,3\n", "line 4: time does not increase"),
    ("time,value\n0,1\n0.5,2\n", r"cover 0.00-0.50 s.*0.00-1.00 s"),
    ("time,value\n0.3,1\n1,2\n", "cover"),
])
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


def test_missing_curve_file(tmp_path):
    with pytest.raises(StyleError, match="not found"):
        resolve_style({"height": str(tmp_path / "none.csv")}, ["height"], PERCENTILES, 5, FPS)
