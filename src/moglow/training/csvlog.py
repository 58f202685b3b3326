"""A CSV log that survives resuming: fixed columns, rows appended as they are logged.

Lightning's CSVLogger deletes an existing metrics.csv when a run restarts; this one keeps it and
drops only the rows logged after the resumed step (the interrupted session's tail, which the
resumed run logs again), so the file reads as one uninterrupted run. Each row is flushed and
synced to disk as it is written, and a row cut short by a kill is dropped on resume.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from lightning.pytorch.loggers import Logger
from lightning.pytorch.utilities import rank_zero_only

from moglow.formats.atomic import writing

COLUMNS = (
    "step",
    "loss",
    "train/nll_frame",
    "train/grad_norm",
    "lr",
    "val/nll_frame",
    "val/nll_dim",
    "val/motion_worst_ratio",  # select_by=motion (motion_check)
    "val/motion_ordered",
    "val/motion_iqr_narrower",
)


class RunCSVLogger(Logger):
    """Writes `path` with `columns` (default COLUMNS); metric rows of steps >= `start_step` already there are dropped.
    `step` is the 0-based index of the optimiser step after which the value was logged (as
    Lightning counts): training values of step s, validation after s + 1 updates."""

    def __init__(self, path: Path, start_step: int = 0, columns: tuple[str, ...] = COLUMNS):
        super().__init__()
        self.path = Path(path)
        self.columns = tuple(columns)
        self._start(start_step)

    @rank_zero_only
    def _start(self, start_step: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rows = []
        if self.path.is_file():
            text = self.path.read_text()
            if not text.endswith("\n"):  # a row cut short by a kill: logged again by the resumed run
                text = text[: text.rfind("\n") + 1]
            rows = [r for r in csv.DictReader(io.StringIO(text)) if int(r["step"]) < start_step]
        with writing(self.path), open(self.path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(rows)
            _sync(f)
        self._steps = {int(r["step"]) for r in rows if r["loss"]}  # steps with a training row

    @property
    def name(self) -> str:
        return "csv"

    @property
    def version(self) -> str:
        return ""

    @property
    def log_dir(self) -> str:
        return str(self.path.parent)

    @rank_zero_only
    def log_hyperparams(self, params, *args, **kwargs) -> None:
        """The run's config is in config.json; nothing to add here."""

    @rank_zero_only
    def log_metrics(self, metrics: dict, step: int | None = None) -> None:
        row = {k: float(v) for k, v in metrics.items() if k in self.columns and k != "step"}
        if not row:
            return
        with writing(self.path), open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns).writerow({**row, "step": int(step or 0)})
            _sync(f)  # each row is on disk before training goes on: a kill loses none
        if "loss" in row:
            self._steps.add(int(step or 0))

    @rank_zero_only
    def restore(self, row: dict) -> None:
        """Append the training row {'step', values...} unless the log holds that step's: the row
        of a checkpoint's step, which Lightning logs only after the checkpoint is saved, so a run
        killed in between lacks it and resume.pt carries it (RunMonitor)."""
        if row and int(row["step"]) not in self._steps:
            self.log_metrics({k: v for k, v in row.items() if k != "step"}, step=int(row["step"]))


def _sync(f) -> None:
    f.flush()
    os.fsync(f.fileno())
