"""K contiguous cross-validation folds over a corpus's takes, as split specs for `prepare`.

The takes, in name order, make one timeline of D seconds. Each take is cut into equal
contiguous parts, n_i for take i (every take at least one, the rest given one by one to the
take whose parts are longest), so that the K parts tile the timeline and none crosses a take.
Fold k tests part k and validates on the `VAL_FRACTION` * D seconds before it on the timeline
(circularly: fold 0's validation is the end of the last take; it may span two takes). The rest
is training; `moglow.data.corpus.Corpus.segments` keeps training windows tau + r frames away
from both held-out intervals.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from moglow.data.splits import SplitRange
from moglow.errors import ConfigError

VAL_FRACTION = 0.1
MIN_TEST_SECONDS = 10.0


def _counts(seconds: np.ndarray, folds: int) -> np.ndarray:
    """Parts per take (one each, then one by one to the take whose parts are longest)."""
    counts = np.ones(len(seconds), dtype=np.int64)
    for _ in range(folds - len(seconds)):
        counts[np.argmax(seconds / counts)] += 1
    return counts


def parts_per_take(durations: Mapping[str, float], folds: int) -> dict[str, int]:
    """{take: number of test parts} summing to `folds` (ConfigError naming `folds` if it is
    below the number of takes or makes parts under `MIN_TEST_SECONDS`)."""
    takes = sorted(durations)
    if folds < len(takes):
        raise ConfigError(
            f"`folds={folds}`: the corpus has {len(takes)} takes and a fold's test interval lies in one take; "
            f"give `folds={len(takes)}` or more (or `folds=1` for the corpus's own split)"
        )
    seconds = np.array([durations[t] for t in takes], dtype=np.float64)
    counts = _counts(seconds, folds)
    shortest = float((seconds / counts).min())
    if shortest < MIN_TEST_SECONDS:
        fits = [k for k in range(len(takes), folds) if (seconds / _counts(seconds, k)).min() >= MIN_TEST_SECONDS]
        fix = f"give `folds={fits[-1]}` or fewer" if fits else "use `folds=1` (the corpus's own split)"
        raise ConfigError(
            f"`folds={folds}`: makes test intervals of {shortest:.1f} s, under the {MIN_TEST_SECONDS:g} s minimum; {fix}"
        )
    return dict(zip(takes, counts.tolist()))


def fold_ranges(durations: Mapping[str, float], folds: int) -> list[list[SplitRange]]:
    """Per fold, its held-out ranges: one `test` range and the `val` ranges before it (see the
    module doc). durations: {take: seconds}."""
    takes = sorted(durations)
    seconds = np.array([durations[t] for t in takes], dtype=np.float64)
    starts = np.concatenate([[0.0], np.cumsum(seconds)])
    total, val = float(starts[-1]), VAL_FRACTION * float(starts[-1])
    out = []
    for i, (take, n) in enumerate(parts_per_take(durations, folds).items()):
        edges = np.linspace(0.0, seconds[i], n + 1)
        if edges[1] + val >= total:
            raise ConfigError(
                f"`folds={folds}`: the test interval of {take} ({edges[1]:.1f} s) and its validation leave no "
                "training data; give more folds"
            )
        for a, b in zip(edges[:-1], edges[1:]):
            test = SplitRange("test", take, round(float(a), 6), None if b >= seconds[i] else round(float(b), 6))
            out.append([*_timeline_ranges("val", starts[i] + a - val, starts[i] + a, takes, starts, total), test])
    return out


def _timeline_ranges(
    split: str, lo: float, hi: float, takes: list[str], starts: np.ndarray, total: float
) -> list[SplitRange]:
    """[lo, hi) seconds of the circular timeline (`starts`: each take's start, then the end) as
    ranges of the takes it crosses."""
    spans = [(lo + total, total), (0.0, hi)] if lo < 0 else [(lo, hi)]
    ranges = []
    for a, b in spans:
        first = np.maximum(a, starts[:-1])
        last = np.minimum(b, starts[1:])
        for k in np.flatnonzero(last - first > 1e-9):
            end = None if last[k] >= starts[k + 1] else round(float(last[k] - starts[k]), 6)
            ranges.append(SplitRange(split, takes[k], round(float(first[k] - starts[k]), 6), end))
    return ranges


def split_spec(ranges: list[SplitRange]) -> str:
    """The `moglow prepare` split spec of `ranges` (seconds to 6 decimals; no END: to the take's end)."""
    return ",".join(f"{r.split}={r.take}:{r.start:.6f}-" + ("" if r.end is None else f"{r.end:.6f}") for r in ranges)
