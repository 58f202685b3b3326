"""The one CSV reader: time-indexed numeric tables given by users (a take's style columns, style
curves, root paths), checked line by line; their coverage and interpolation to frame times."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from moglow.errors import MoglowError
from moglow.formats.reading import read_bytes


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_table(
    path: str | Path, columns: tuple[str, ...] | None, error: type[MoglowError], min_rows: int = 2
) -> tuple[list[str], np.ndarray]:
    """(column names, rows (N, C) float64) of a comma-separated file of time-indexed numbers.

    columns: the expected columns, the first the time in seconds; a header line is optional
    and when present must name them. None: any columns, named by a required header line that
    holds a `time` column (seconds). Every value must be a finite number, time must increase
    strictly, at least `min_rows` rows. Raises `error` naming the file, the line and the fix."""
    path = Path(path)
    layout = ",".join(columns) if columns else "time,..."
    data = read_bytes(path, error, what="CSV table", fix=f"give a CSV with columns {layout}")
    try:
        lines = data.decode("utf-8-sig").splitlines()
    except UnicodeDecodeError:
        raise error(f"{path}: is not a UTF-8 text file; save it as CSV text with columns {layout}") from None
    rows = [(number, line.strip()) for number, line in enumerate(lines, 1) if line.strip()]
    names = list(columns or ())
    if rows and not all(_is_number(cell) for cell in rows[0][1].split(",")):
        number, header = rows.pop(0)
        found = [cell.strip() for cell in header.split(",")]
        if columns and [n.lower() for n in found] != names:
            raise error(f"{path}, line {number}: header {header!r} should be {layout!r} (or no header)")
        names = names or found
    if not columns and ("time" not in names or len(names) < 2):
        raise error(
            f"{path}: line 1 must be a header with a 'time' column (seconds) and at least one "
            f"signal column, got {names}"
        )
    if len(rows) < min_rows:
        raise error(f"{path}: needs at least {min_rows} row{'s' * (min_rows != 1)} of {layout}, found {len(rows)}")
    values = np.empty((len(rows), len(names)))
    for i, (number, line) in enumerate(rows):
        cells = line.split(",")
        if len(cells) != len(names) or not all(_is_number(c) for c in cells):
            raise error(f"{path}, line {number}: {line!r} is not {len(names)} numbers ({','.join(names)})")
        values[i] = [float(c) for c in cells]
        bad = ~np.isfinite(values[i])
        if bad.any():
            column = names[int(np.argmax(bad))]
            raise error(
                f"{path}, line {number}: column {column!r} is {cells[int(np.argmax(bad))].strip()}; "
                "every value must be a finite number (fill or drop the row)"
            )
    steps = np.diff(values[:, names.index("time") if not columns else 0])
    if np.any(steps <= 0):
        bad = rows[int(np.argmax(steps <= 0)) + 1][0]
        raise error(f"{path}, line {bad}: time does not increase; sort the rows by time, without repeats")
    return names, values


def check_coverage(
    source: str | Path, times: np.ndarray, start: int, stop: int, fps: float, error: type[MoglowError]
) -> None:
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
