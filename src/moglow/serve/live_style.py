"""Style that changes while a stream plays: the open message's values and curves, then updates.

An update at frame f (the next frame to be sampled) ramps each named channel linearly from its
value at frame f - 1 to the new value over `ramp_seconds` (frame f already moves towards it;
a ramp of 0 gives the new value from frame f), then holds it, as a curve through those two
points would. Curves of the open message are interpolated linearly and held past their ends.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from moglow.errors import StyleError
from moglow.formats.tables import sample_table
from moglow.synthesis.style import StylePlan, percentile_value


class LiveStyle(StylePlan):
    """A StylePlan for a stream: request {channel: number | "85%" | rows (N, 2) of (seconds,
    value)}; `update` changes it from a given frame on."""

    def __init__(
        self,
        request: Mapping[str, object],
        names: Sequence[str],
        percentiles: Mapping[str, Mapping[str, float]],
        fps: float,
    ):
        curves = {k: v for k, v in request.items() if isinstance(v, np.ndarray)}
        super().__init__({k: v for k, v in request.items() if k not in curves}, names, percentiles, fps)
        self._percentiles = percentiles
        for name, rows in curves.items():
            i = self.names.index(name)
            self._curves[i] = (f"style {name!r} curve", rows[:, 0], rows[:, 1])
        self._ramps: dict[int, list[tuple[int, float, float, int]]] = {}  # channel -> [(frame, from, to, frames)]

    def _channel(self, i: int, at: np.ndarray) -> np.ndarray:
        """Channel i's values (len(at),) at frames `at`."""
        for start, low, high, frames in reversed(self._ramps.get(i, [])):
            if len(at) and at[0] >= start:
                progress = np.minimum(1.0, (at - start + 1) / max(frames, 1))
                return low + (high - low) * progress
        _, times, values = self._curves[i]
        if times is None:
            return np.full(len(at), values[0])
        return sample_table(times, values, at / self.fps)[:, 0]

    def frames(self, start: int, stop: int) -> np.ndarray:
        """Style values of frames [start, stop): (stop - start, S) float32, signal units."""
        at = np.arange(start, stop)
        if not self.names:
            return np.zeros((stop - start, 0), np.float32)
        return np.stack([self._channel(i, at) for i in range(len(self.names))], axis=1).astype(np.float32)

    def check_arrays(self, num_frames: int) -> None:
        """Nothing to check: a stream's curves are held past their ends."""

    def update(self, values: Mapping[str, float | str], frame: int, ramp_seconds: float) -> None:
        """Move the named channels to `values` (numbers or "85%") from `frame` on (frames
        before it are sampled already), over `ramp_seconds`."""
        unknown = sorted(set(values) - set(self.names))
        if unknown:
            known = ", ".join(self.names) if self.names else "none (the model has no style input)"
            raise StyleError(f"style {', '.join(unknown)}: unknown channel; this checkpoint has: {known}")
        targets = {}
        for name, value in values.items():
            if isinstance(value, str):
                value = percentile_value(name, float(value.rstrip("%")), self._percentiles.get(name, {}))
            targets[self.names.index(name)] = float(value)
        for i, target in targets.items():
            before = float(self._channel(i, np.array([max(frame - 1, 0)]))[0])
            kept = [r for r in self._ramps.get(i, []) if r[0] < frame][-1:]  # what frame - 1 reads
            self._ramps[i] = [*kept, (frame, before, target, round(ramp_seconds * self.fps))]
