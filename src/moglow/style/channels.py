"""Style channels: the per-frame control inputs of a corpus, defined by configuration.

A `StyleChannel(name, source)` takes its values from one of three sources:
- a computed signal: source is its name (`height`, `speed`, `radius`, `symmetry`; see
  `moglow.style.signals`), computed from the motion (mirrored copies get their own);
- `csv:COLUMN`: column COLUMN of the take's CSV (`<take>.csv` next to its BVH; a header row
  with a `time` column in seconds, then one column per signal), linearly interpolated to the
  frame times and held constant beyond the first and last rows;
- `constant:FIELD`: the number in field FIELD of the take's row of a metadata file (JSON
  `{take: {field: value}}` or CSV with a `take` column), e.g. a speaker or mood code.
Text form: `NAME=SOURCE`, or just a signal name (`height`) or `csv:COLUMN` (named COLUMN).
"""

from __future__ import annotations

import csv
import json
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from moglow.errors import StyleError
from moglow.formats.jsonfile import loads
from moglow.formats.reading import read_bytes
from moglow.formats.tables import read_table
from moglow.style.signals import STYLE_SIGNALS, style_signals


@dataclass(frozen=True)
class StyleChannel:
    """One style channel: its `name` (as the model and `--style` see it) and `source`."""

    name: str
    source: str

    def __post_init__(self) -> None:
        if not self.name or "=" in self.name or "," in self.name:
            raise StyleError(f"style channel name {self.name!r} must be non-empty, without '=' or ','")
        prefix, _, key = self.source.partition(":")
        if self.source in STYLE_SIGNALS or (prefix in ("csv", "constant") and key):
            return
        raise StyleError(
            f"style channel {self.name!r}: unknown source {self.source!r}; use one of "
            f"{', '.join(STYLE_SIGNALS)}, csv:COLUMN or constant:FIELD"
        )

    @property
    def kind(self) -> str:
        """'signal', 'csv' or 'constant'."""
        return "signal" if self.source in STYLE_SIGNALS else self.source.partition(":")[0]

    @property
    def key(self) -> str:
        """The signal name, CSV column or metadata field."""
        return self.source.partition(":")[2] or self.source

    def to_dict(self) -> dict:
        return {"name": self.name, "source": self.source}

    @classmethod
    def from_dict(cls, d: Mapping) -> StyleChannel:
        return cls(str(d["name"]), str(d["source"]))


DEFAULT_CHANNELS = tuple(StyleChannel(name, name) for name in STYLE_SIGNALS)


def parse_channel(text: str) -> StyleChannel:
    """'height', 'csv:energy' or 'mood=constant:mood' -> StyleChannel."""
    name, sep, source = (part.strip() for part in text.partition("="))
    if not sep:
        source, name = name, name.partition(":")[2] or name
    return StyleChannel(name, source)


def parse_channels(specs: Iterable[str | StyleChannel]) -> list[StyleChannel]:
    """Channel definitions from StyleChannels or text forms; names must be unique."""
    channels = [s if isinstance(s, StyleChannel) else parse_channel(s) for s in specs]
    names = [c.name for c in channels]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise StyleError(f"style channel(s) {twice} defined twice: give each channel one definition")
    return channels


@dataclass(frozen=True)
class StyleCSV:
    """A take's style CSV: `times` (N,) seconds, increasing, and `columns` name -> (N,)."""

    path: Path
    times: np.ndarray
    columns: dict[str, np.ndarray]

    def at(self, column: str, times: np.ndarray) -> np.ndarray:
        """Column `column` linearly interpolated at `times` (seconds, evenly spaced), held at its
        first and last rows outside them, with a warning naming the file if more than half a
        frame of `times` lies outside its rows."""
        if column not in self.columns:
            raise StyleError(
                f"{self.path}: no column {column!r} (it has {', '.join(self.columns)}); "
                "add it or change the style channel's csv:COLUMN"
            )
        slack = 0.5 * (times[1] - times[0]) if len(times) > 1 else 0.0
        outside = (times < self.times[0] - slack) | (times > self.times[-1] + slack)
        if outside.any():
            warnings.warn(
                f"{self.path}: its rows cover {self.times[0]:.2f}-{self.times[-1]:.2f} s but the take runs "
                f"{times[0]:.2f}-{times[-1]:.2f} s; {column!r} is held flat at its first or last value for "
                f"{outside.mean():.0%} of the take: add rows that cover the whole take",
                stacklevel=2,
            )
        return np.interp(times, self.times, self.columns[column])


def _read_text(path: Path) -> str:
    """The text of a metadata file (UTF-8, a byte order mark allowed)."""
    try:
        return read_bytes(path, StyleError, what="metadata file").decode("utf-8-sig")
    except UnicodeDecodeError:
        raise StyleError(f"{path}: is not a UTF-8 text file; save it as CSV or JSON text") from None


def read_style_csv(path: Path) -> StyleCSV:
    """Read a take's style CSV (a header with a `time` column in seconds, numeric rows) with
    `moglow.formats.tables.read_table`."""
    names, table = read_table(path, None, StyleError, min_rows=1)
    columns = {h: table[:, i] for i, h in enumerate(names) if h != "time"}
    return StyleCSV(Path(path), table[:, names.index("time")], columns)


def read_metadata(path: Path) -> dict[str, dict[str, float]]:
    """Per-take constants from a JSON (`{take: {field: number}}`) or CSV (`take` column plus
    one column per field) metadata file: {take: {field: value}}."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        try:
            raw = loads(_read_text(path))
        except json.JSONDecodeError as e:
            raise StyleError(f"{path}: not valid JSON ({e}); write {{take: {{field: number}}}}") from None
        if not isinstance(raw, dict) or not all(isinstance(v, dict) for v in raw.values()):
            raise StyleError(f"{path}: expected an object {{take: {{field: number}}}}")
    else:
        rows = list(csv.DictReader(_read_text(path).splitlines()))
        if not rows or "take" not in rows[0]:
            raise StyleError(f"{path}: line 1 must be a header with a 'take' column, then one row per take")
        raw = {row.pop("take"): row for row in rows}
    table: dict[str, dict[str, float]] = {}
    for take, fields in raw.items():
        table[take] = {}
        for field, value in fields.items():
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise StyleError(
                    f"{path}: take {take!r}, field {field!r}: {value!r} is not a number; "
                    "style constants must be numeric (code labels as numbers, or one 0/1 field per label)"
                ) from None
            if not np.isfinite(number):
                raise StyleError(f"{path}: take {take!r}, field {field!r}: {value!r}; give a finite number")
            table[take][field] = number
    return table


def channel_values(
    channels: Sequence[StyleChannel],
    positions: np.ndarray,
    fps: float,
    right_hand: int,
    left_hand: int,
    lateral_axis: int,
    *,
    take: str,
    time_offset: float = 0.0,
    time_scale: float = 1.0,
    csv_table: StyleCSV | None = None,
    metadata: Mapping[str, Mapping[str, float]] | None = None,
    metadata_path: Path | None = None,
    window_seconds: float = 4.0,
) -> np.ndarray:
    """Values (T, S) float32 of `channels` for one take: computed signals from hip-centric
    positions (T, J, 3) at `fps`; CSV columns at the take times time_offset + time_scale * t /
    fps seconds (time_scale: take seconds per second of `positions`, a stretched copy's speed);
    constants from `metadata[take]`."""
    T = positions.shape[0]
    signal_names = [c.key for c in channels if c.kind == "signal"]
    signals = style_signals(positions, fps, right_hand, left_hand, lateral_axis, signal_names, window_seconds)
    times = time_offset + time_scale * np.arange(T) / fps
    out = np.empty((T, len(channels)), dtype=np.float32)
    for i, channel in enumerate(channels):
        if channel.kind == "signal":
            out[:, i] = signals[:, signal_names.index(channel.key)]
        elif channel.kind == "csv":
            if csv_table is None:
                raise StyleError(
                    f"take {take!r}: style channel {channel.name!r} reads {channel.source} but there "
                    f"is no {take}.csv next to the take's BVH; add one (header: time,{channel.key})"
                )
            out[:, i] = csv_table.at(channel.key, times)
        else:
            value = (metadata or {}).get(take, {}).get(channel.key)
            if value is None:
                raise StyleError(
                    f"{metadata_path or 'metadata file'}: no field {channel.key!r} for take {take!r} "
                    f"(style channel {channel.name!r}); add it to the metadata file"
                )
            out[:, i] = value
    return out
