"""Small numeric CSV tables given by users (style curves, root paths), checked line by line."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from moglow.errors import MoglowError


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_table(path: str | Path, columns: tuple[str, ...], error: type[MoglowError]) -> np.ndarray:
    """Rows of a comma-separated file with `columns` (the first is time in seconds), as an
    (N, len(columns)) float64 array. A header line is optional; when present it must name the
    columns. Times must increase strictly. Raises `error` naming the file, the line and the fix."""
    path = Path(path)
    layout = ",".join(columns)
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except FileNotFoundError:
        raise error(f"{path}: file not found; give a CSV with columns {layout}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot be read as text ({exc}); give a CSV with columns {layout}") from None
    rows = [(number, line.strip()) for number, line in enumerate(lines, 1) if line.strip()]
    if rows and not all(_is_number(cell) for cell in rows[0][1].split(",")):
        number, header = rows.pop(0)
        names = [cell.strip().lower() for cell in header.split(",")]
        if names != list(columns):
            raise error(f"{path}, line {number}: header {header!r} should be {layout!r} (or no header)")
    if len(rows) < 2:
        raise error(f"{path}: needs at least 2 rows of {layout}, found {len(rows)}")
    values = np.empty((len(rows), len(columns)))
    for i, (number, line) in enumerate(rows):
        cells = line.split(",")
        if len(cells) != len(columns) or not all(_is_number(c) for c in cells):
            raise error(f"{path}, line {number}: {line!r} is not {len(columns)} numbers ({layout})")
        values[i] = [float(c) for c in cells]
        if not np.all(np.isfinite(values[i])):
            raise error(f"{path}, line {number}: {line!r} holds a non-finite number; use finite values")
    steps = np.diff(values[:, 0])
    if np.any(steps <= 0):
        bad = rows[int(np.argmax(steps <= 0)) + 1][0]
        raise error(f"{path}, line {bad}: time does not increase; sort the rows by time, without repeats")
    return values


def check_coverage(source: str | Path, times: np.ndarray, start: int, stop: int, fps: float,
                   error: type[MoglowError]) -> None:
    """Raise `error` unless `times` (seconds) span the times of frames [start, stop) at `fps`,
    allowing half a frame at either end."""
    first, last = start / fps, (stop - 1) / fps
    slack = 0.5 / fps
    if times[0] > first + slack or times[-1] < last - slack:
        raise error(
            f"{source}: the rows cover {times[0]:.2f}-{times[-1]:.2f} s but the speech needs "
            f"{first:.2f}-{last:.2f} s; add rows so that time runs from {min(first, times[0]):.2f} "
            f"to at least {last:.2f} s"
        )


def sample_table(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(N, C) values at `times` (seconds), linearly interpolated to the times `at` (seconds) and
    held constant past either end: (len(at), C) float64."""
    values = np.asarray(values, dtype=np.float64).reshape(len(times), -1)
    return np.stack([np.interp(at, times, v) for v in values.T], axis=1)
