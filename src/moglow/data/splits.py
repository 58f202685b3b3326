"""Train / validation / test splits by take and time range.

A split spec is a comma-separated list of `SPLIT=TAKE[:START-END]` with SPLIT `val` or `test`
and START, END in seconds (END may be left out: to the end of the take), e.g.
`test=003_Neutral_2_x_1_0:90-130,val=003_Neutral_2_x_1_0:70-90`. Whatever no range claims is
training data. Without a spec, the last take by name is held out: its last 20 % as test and
the 10 % before that as validation.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from moglow.errors import CorpusError

SPLITS = ("train", "val", "test")
HELD_OUT = ("val", "test")
DEFAULT_VAL_FRACTION = 0.1
DEFAULT_TEST_FRACTION = 0.2

_ITEM = re.compile(r"^(?P<split>[^=]+)=(?P<take>[^:]+)(?::(?P<start>[^-]+)-(?P<end>[^-]*))?$")
_EXAMPLE = "test=003_Neutral_2_x_1_0:90-130,val=003_Neutral_2_x_1_0:70-90"


@dataclass(frozen=True)
class SplitRange:
    """Seconds [start, end) of a take assigned to `split`; end None: to the end of the take."""

    split: str
    take: str
    start: float = 0.0
    end: float | None = None


def parse_split(spec: str) -> list[SplitRange]:
    """Parse a split spec (see the module doc) into held-out ranges."""
    ranges = []
    for item in (part.strip() for part in spec.split(",")):
        match = _ITEM.match(item)
        if not match:
            raise CorpusError(f"`split`: {item!r} is not SPLIT=TAKE[:START-END] (e.g. {_EXAMPLE})")
        split, take = match["split"].strip(), match["take"].strip()
        if split not in HELD_OUT:
            raise CorpusError(f"`split`: unknown split {split!r} in {item!r}; name val or test (the rest is train)")
        try:
            start = float(match["start"]) if match["start"] is not None else 0.0
            end = float(match["end"]) if match["end"] else None
        except ValueError:
            raise CorpusError(f"`split`: {item!r}: START and END must be seconds, e.g. {_EXAMPLE}") from None
        if not 0 <= start < math.inf or (end is not None and not start < end < math.inf):  # NaN fails
            raise CorpusError(f"`split`: {item!r}: need 0 <= START < END (seconds)")
        ranges.append(SplitRange(split, take, start, end))
    return ranges


def default_split(durations: Mapping[str, float]) -> list[SplitRange]:
    """The last take by name: its last 20 % test, the 10 % before validation."""
    take = sorted(durations)[-1]
    d = durations[take]
    test_start = d * (1.0 - DEFAULT_TEST_FRACTION)
    val_start = d * (1.0 - DEFAULT_TEST_FRACTION - DEFAULT_VAL_FRACTION)
    return [SplitRange("val", take, val_start, test_start), SplitRange("test", take, test_start, None)]


def check_takes(ranges: list[SplitRange], takes: Iterable[str]) -> None:
    """CorpusError if a range names a take that is not among `takes`."""
    takes = sorted(takes)
    for r in ranges:
        if r.take not in takes:
            raise CorpusError(f"`split`: no take {r.take!r} in the data folder; takes are {', '.join(takes)}")


def take_timelines(
    durations: Mapping[str, float], ranges: list[SplitRange]
) -> dict[str, list[tuple[str, float, float]]]:
    """Cut each take's [0, duration) seconds into contiguous (split, start, end) pieces in time
    order: the held-out `ranges` (ends past the take are cut to it), training elsewhere."""
    check_takes(ranges, durations)
    held: dict[str, list[tuple[float, float, str]]] = {take: [] for take in durations}
    for r in ranges:
        d = durations[r.take]
        if r.start >= d:
            raise CorpusError(f"`split`: {r.split}={r.take}:{r.start:g}-: the take is only {d:.2f} s long")
        held[r.take].append((r.start, d if r.end is None else min(r.end, d), r.split))
    timelines = {}
    for take, pieces in held.items():
        pieces.sort()
        timeline, t = [], 0.0
        for start, end, split in pieces:
            if start < t:
                raise CorpusError(
                    f"`split`: ranges of take {take!r} overlap near {start:g} s; give each second one split"
                )
            if start > t:
                timeline.append(("train", t, start))
            timeline.append((split, start, end))
            t = end
        if t < durations[take]:
            timeline.append(("train", t, durations[take]))
        timelines[take] = timeline
    return timelines
