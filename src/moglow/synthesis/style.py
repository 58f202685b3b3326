"""Style requests -> per-frame style values (T, S) in the training signals' units.

A request maps a channel name to one of:
- a percentile of the training data, `"85%"` (between two saved percentiles it is interpolated
  linearly; outside the saved range it is refused, since it was never seen in training);
- a raw value in the signal's units, `12.5` or `"12.5"`;
- a curve, a path to a CSV of `time,value` rows (seconds; header optional), interpolated
  linearly to the frame times and held at the ends;
- a per-frame array of shape (T,).
Channels not requested are held at their 50th percentile.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from moglow.errors import StyleError
from moglow.formats.tables import check_coverage, read_table, sample_table

StyleValue = float | str | Path | np.ndarray
MAX_STYLE_VALUE = 1e12  # in the signals' units (cm, cm/s, ...): far past any take, well within float32


def percentile_value(name: str, q: float, saved: Mapping[str, float]) -> float:
    """The q-th training percentile of channel `name`, interpolated between the saved ones
    (`saved`: {str(percentile): value})."""
    qs = np.array(sorted(float(k) for k in saved))
    if len(qs) == 0:
        raise StyleError(f"style {name!r}: the checkpoint saved no percentiles; give a raw value instead")
    if not qs[0] <= q <= qs[-1]:
        listed = ", ".join(f"{k:g}%" for k in qs)
        raise StyleError(
            f"style {name}={q:g}%: outside the percentiles saved in the checkpoint ({listed}); "
            f"use a percentile between {qs[0]:g}% and {qs[-1]:g}% or a raw value"
        )
    values = np.array([saved[k] for k in sorted(saved, key=float)], dtype=np.float64)
    return float(np.interp(q, qs, values))


class StylePlan:
    """A checked style request for a model's channels `names` (in order), given their saved
    training percentiles {name: {str(q): value}}, for frames at `fps`. Curves are read once;
    `frames(start, stop)` gives the values of any frame range (streaming asks frame by frame)."""

    def __init__(
        self,
        request: Mapping[str, StyleValue] | None,
        names: Sequence[str],
        percentiles: Mapping[str, Mapping[str, float]],
        fps: float,
    ):
        if request is not None and not isinstance(request, Mapping):
            raise StyleError(f"style={request!r}: give a mapping of channel to value, e.g. {{'height': '85%'}}")
        request = {
            k: np.asarray(v, dtype=np.float64) if isinstance(v, (list, tuple)) else v
            for k, v in (request or {}).items()
        }
        unknown = sorted(set(request) - set(names))
        if unknown:
            known = ", ".join(names) if names else "none (the model has no style input)"
            raise StyleError(f"style {', '.join(unknown)}: unknown channel; this checkpoint has: {known}")
        self.names = list(names)
        self.fps = float(fps)
        self._curves = [self._parse(name, request.get(name, "50%"), percentiles.get(name, {})) for name in self.names]
        self._arrays = {name: len(v) for name, v in request.items() if isinstance(v, np.ndarray)}

    def check_arrays(self, num_frames: int) -> None:
        """StyleError unless every per-frame array request holds exactly `num_frames` values
        (a longer one is most likely at another frame rate)."""
        for name, length in self._arrays.items():
            if length != num_frames:
                raise StyleError(
                    f"style {name!r}: an array of {length} values for {num_frames} frames of speech at {self.fps:g} "
                    "fps; give one value per model frame (or a CSV curve of time,value rows)"
                )

    def _parse(self, name: str, value: StyleValue, saved: Mapping[str, float]):
        """One channel's request -> (source, times (N,) seconds or None, values (N,) finite)."""
        source, times, values = self._values(name, value, saved)
        if not np.all(np.isfinite(values)):
            raise StyleError(f"style {name}={_shown(value)}: holds NaN or infinite values; give finite values")
        if np.abs(values).max() > MAX_STYLE_VALUE:
            raise StyleError(
                f"style {name}={_shown(value)}: {np.abs(values).max():.3g} is beyond +-{MAX_STYLE_VALUE:g}, far past "
                "any style a take can have; give values in the signal's units or a percentile (85%)"
            )
        _warn_if_far_outside(name, value, values, saved)
        return source, times, values

    def _values(self, name: str, value: StyleValue, saved: Mapping[str, float]):
        if isinstance(value, np.ndarray):
            if value.ndim != 1 or len(value) == 0:
                raise StyleError(f"style {name!r}: array of shape {value.shape}; give one value per frame, shape (T,)")
            return f"style {name!r} array", np.arange(len(value)) / self.fps, value.astype(np.float64)
        if isinstance(value, bool):
            raise StyleError(f"style {name}={value}: give a number, a percentile (85%) or a CSV curve, not a bool")
        if isinstance(value, (int, float)):
            return None, None, np.array([float(value)])
        text = str(value).strip()
        if text.endswith("%"):
            try:
                q = float(text[:-1])
            except ValueError:
                raise StyleError(f"style {name}={text}: not a percentile; write e.g. {name}=85%") from None
            return None, None, np.array([percentile_value(name, q, saved)])
        try:
            return None, None, np.array([float(text)])
        except ValueError:
            pass
        if not text.lower().endswith(".csv") and not Path(text).is_file():
            raise StyleError(f"style {name}={text}: not a number, a percentile (85%) or a CSV curve (time,value rows)")
        table = read_table(text, ("time", "value"), StyleError)[1]
        return text, table[:, 0], table[:, 1]

    def frames(self, start: int, stop: int) -> np.ndarray:
        """Style values of frames [start, stop): (stop - start, S) float32, in signal units.
        Raises StyleError if a curve does not cover these frames."""
        columns = []
        for source, times, values in self._curves:
            if times is None:
                columns.append(np.full(stop - start, values[0]))
                continue
            check_coverage(source, times, start, stop, self.fps, StyleError)
            columns.append(sample_table(times, values, np.arange(start, stop) / self.fps)[:, 0])
        if not columns:
            return np.zeros((stop - start, 0), np.float32)
        return np.stack(columns, axis=1).astype(np.float32)


def _warn_if_far_outside(name: str, value: StyleValue, values: np.ndarray, saved: Mapping[str, float]) -> None:
    """Warn when requested values lie beyond the saved percentile range by more than half its
    width: the model never saw such a style and extrapolates."""
    if not saved:
        return
    qs = sorted(saved, key=float)
    low, high = float(saved[qs[0]]), float(saved[qs[-1]])
    margin = 0.5 * (high - low)
    if values.min() < low - margin or values.max() > high + margin:
        reach = f"{values.min():.4g}" if values.min() == values.max() else f"{values.min():.4g}..{values.max():.4g}"
        warnings.warn(
            f"style {name}={_shown(value)}: {reach} is far outside the training range {low:.4g} ({qs[0]}%) "
            f"to {high:.4g} ({qs[-1]}%); the model extrapolates there",
            stacklevel=4,
        )


def _shown(value: StyleValue) -> str:
    return f"array of shape {value.shape}" if isinstance(value, np.ndarray) else str(value)


def resolve_style(
    request: Mapping[str, StyleValue] | None,
    names: Sequence[str],
    percentiles: Mapping[str, Mapping[str, float]],
    num_frames: int,
    fps: float,
) -> np.ndarray:
    """Per-frame style values (num_frames, len(names)) float32 of a whole take (see StylePlan)."""
    return StylePlan(request, names, percentiles, fps).frames(0, num_frames)
