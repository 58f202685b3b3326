"""Cross-validation folds over a corpus's takes, and the gap that keeps training windows away
from held-out intervals."""

import re

import numpy as np
import pytest

from moglow.data.corpus import Corpus, WindowDataset
from moglow.data.folds import MIN_TEST_SECONDS, VAL_FRACTION, fold_ranges, parts_per_take, split_spec
from moglow.data.splits import parse_split, take_timelines
from moglow.errors import ConfigError

DURATIONS = {"001_Neutral_0_x_1_0": 121.4, "003_Neutral_2_x_1_0": 130.0, "b": 47.25}


def _tests(folds):
    """[(take, start, end)] of each fold's test interval (end resolved to the take's)."""
    return [
        [(r.take, r.start, DURATIONS[r.take] if r.end is None else r.end) for r in f if r.split == "test"]
        for f in folds
    ]


@pytest.mark.parametrize("k", [3, 4, 7, 12])
def test_each_fold_tests_one_interval_and_the_folds_test_every_second_once(k):
    folds = fold_ranges(DURATIONS, k)
    tests = _tests(folds)
    assert len(folds) == k and all(len(t) == 1 for t in tests)
    for take, seconds in DURATIONS.items():
        pieces = sorted((a, b) for [(t, a, b)] in tests if t == take)
        edges = np.array(pieces).ravel()
        assert edges[0] == 0 and edges[-1] == pytest.approx(seconds)
        assert np.allclose(edges[1:-1:2], edges[2:-1:2])  # contiguous: no gap, no overlap
    assert sum(parts_per_take(DURATIONS, k).values()) == k


@pytest.mark.parametrize("k", [3, 5, 9])
def test_validation_is_the_interval_just_before_the_test_on_the_circular_timeline(k):
    takes = sorted(DURATIONS)
    starts = dict(zip(takes, np.cumsum([0.0] + [DURATIONS[t] for t in takes])))
    total = sum(DURATIONS.values())
    for fold in fold_ranges(DURATIONS, k):
        [test] = [r for r in fold if r.split == "test"]
        val = [r for r in fold if r.split == "val"]
        seconds = sum((DURATIONS[r.take] if r.end is None else r.end) - r.start for r in val)
        assert seconds == pytest.approx(VAL_FRACTION * total, abs=1e-5)
        ends = [(starts[r.take] + (DURATIONS[r.take] if r.end is None else r.end)) % total for r in val]
        assert min(abs(e - starts[test.take] - test.start) for e in ends) == pytest.approx(0, abs=1e-5)
        timelines = take_timelines(DURATIONS, parse_split(split_spec(fold)))  # a valid split: nothing overlaps
        assert sum(b - a for pieces in timelines.values() for s, a, b in pieces if s == "train") > 0


def test_impossible_fold_counts_name_the_argument_and_the_fix():
    with pytest.raises(ConfigError, match=r"`folds=2`.*3 takes.*`folds=3` or more"):
        fold_ranges(DURATIONS, 2)
    with pytest.raises(ConfigError, match=r"`folds=40`.*under the 10 s minimum; give `folds=(\d+)` or fewer") as error:
        fold_ranges(DURATIONS, 40)
    most = int(re.search(r"`folds=(\d+)` or fewer", str(error.value))[1])
    tests = _tests(fold_ranges(DURATIONS, most))
    assert min(b - a for [(_, a, b)] in tests) >= MIN_TEST_SECONDS
    with pytest.raises(ConfigError, match="under the 10 s minimum"):
        fold_ranges(DURATIONS, most + 1)
    with pytest.raises(ConfigError, match="use `folds=1`"):
        fold_ranges({"a": 12.0, "b": 9.0}, 2)


@pytest.fixture(scope="module")
def corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    split = "val=003_Neutral_2_x_1_0:70-90,test=003_Neutral_2_x_1_0:100-110,test=001_Neutral_0_x_1_0:30-40"
    return Corpus.load(
        prepare_corpus(data_dir / "zeggs-9j", tmp_path_factory.mktemp("c") / "c", split=split, progress=False)
    )


@pytest.mark.parametrize("gap", [0, 7, 25])
def test_no_training_window_comes_within_the_gap_of_a_held_out_interval(corpus, gap):
    """No training frame lies in the gap frames before a held-out interval or the gap frames
    after it, and no more is cut than that (a phase's frames sit a third of a frame off)."""
    window, fps = 40, corpus.fps
    data = WindowDataset(corpus, "train", window, seed=0, gap_frames=gap)
    closest = np.inf
    for segment in data._segments:  # every window lies inside one of these
        times = segment.start_seconds + np.arange(segment.length) / fps
        a, b = corpus.held_out(segment.take).T
        before, after = (a - times[:, None]) * fps, (times[:, None] - b) * fps
        assert np.all((before > gap + 1e-6) | (after >= gap - 1e-6))
        closest = min(closest, float(np.maximum(before, after).min()))
    assert gap - 1e-6 <= closest <= gap + 1 + 1e-6
    edges = {"001_Neutral_0_x_1_0": 2, "003_Neutral_2_x_1_0": 4}  # held-out ends that touch training
    files = {(s.file, s.take) for s in corpus.segments("train")}
    cut = sum(s.length for s in corpus.segments("train")) - sum(s.length for s in corpus.segments("train", gap))
    assert abs(cut - gap * sum(edges[t] for _, t in files)) <= sum(edges[t] for _, t in files) * (gap > 0)
    assert len(data) == sum(s.length for s in corpus.segments("train", gap)) // window
    assert data[len(data) - 1]["motion"].shape[0] == window
