"""A given root motion for full-body synthesis (the paper's FB-C): a floor path at the model rate.

Sources:
- a CSV of `time,x,z,heading` rows (seconds, BVH length units on the floor plane, heading in
  degrees about +Y measured from +Z, as in `moglow.motion.root`; header optional), linearly
  interpolated to the frame times (heading unwrapped first);
- a BVH, whose hips' smoothed floor trajectory is taken exactly as in training, after
  resampling the take to the model rate, and held one frame past its end (so the reference
  take of a WAV covers its speech, whose frame count may round up). Its root joint must be
  the model's (same name, so the same rig convention); the other joints are not read.
The path's per-frame deltas (dx, dz, dyaw) are the root features the model is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from moglow.errors import ConfigError
from moglow.formats.tables import check_coverage, read_table, sample_table
from moglow.motion.bvh import read_bvh, written_joint_names
from moglow.motion.describe import check_y_up
from moglow.motion.pipeline import MotionPipeline
from moglow.motion.resample import resample
from moglow.motion.root import root_deltas

ROOT_COLUMNS = ("time", "x", "z", "heading")
MAX_ROOT_VALUE = 1e6  # |x|, |z| in BVH units and |heading| in degrees: beyond it a path is a mistake


@dataclass
class RootPath:
    """A floor trajectory at `fps`: positions_xz (T, 2) BVH units, heading (T,) radians, from
    the file `source`."""

    source: str
    fps: float
    positions_xz: np.ndarray
    heading: np.ndarray

    @property
    def num_frames(self) -> int:
        return len(self.heading)

    def deltas(self) -> np.ndarray:
        """(T, 3) raw root features dx, dz (per frame, in the heading frame) and dyaw (radians)."""
        return root_deltas(self.positions_xz, self.heading)

    def check_covers(self, num_frames: int) -> None:
        """ConfigError unless the path lasts at least `num_frames` frames."""
        if Path(self.source).suffix.lower() == ".bvh":
            if num_frames > self.num_frames:
                raise ConfigError(
                    f"{self.source}: its root path lasts {self.num_frames} frames ({self.num_frames / self.fps:.2f} s "
                    f"at {self.fps:g} fps) but the speech needs {num_frames} ({num_frames / self.fps:.2f} s); "
                    "give a reference take at least as long as the speech"
                )
            return
        times = np.arange(self.num_frames) / self.fps
        check_coverage(self.source, times, 0, num_frames, self.fps, ConfigError)

    def trajectory(self, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
        """The first `num_frames` frames: positions_xz (num_frames, 2), heading (num_frames,)."""
        self.check_covers(num_frames)
        return self.positions_xz[:num_frames], self.heading[:num_frames]


def read_root_csv(path: str | Path, fps: float) -> RootPath:
    """The path of a `time,x,z,heading` CSV, sampled at frames t / fps from 0 to its last row."""
    return root_path_of_rows(read_table(path, ROOT_COLUMNS, ConfigError)[1], fps, str(path))


def root_path_of_rows(table: np.ndarray, fps: float, path: str) -> RootPath:
    """The path of `time,x,z,heading` rows (N, 4) (seconds, BVH units, degrees; times
    increasing) from the source `path`, sampled at frames t / fps from 0 to its last row."""
    too_far = np.abs(table[:, 1:]) > MAX_ROOT_VALUE
    if too_far.any():
        row, column = np.argwhere(too_far)[0]
        raise ConfigError(
            f"{path}: column {ROOT_COLUMNS[column + 1]} holds {table[row, column + 1]:g} (data row {row + 1}), beyond "
            f"+-{MAX_ROOT_VALUE:g} (10 km in cm; degrees for heading); give positions in the units of the model's "
            "takes (as `moglow inspect` shows them) and headings in degrees"
        )
    times = table[:, 0]
    if times[0] > 0.5 / fps:
        raise ConfigError(
            f"{path}: the path starts at {times[0]:.2f} s; its rows must start at 0 s or before, "
            "where the speech starts"
        )
    at = np.arange(int(np.floor(times[-1] * fps + 0.5)) + 1) / fps
    xz = sample_table(times, table[:, 1:3], at)
    heading = sample_table(times, np.unwrap(np.radians(table[:, 3])), at)[:, 0]
    return RootPath(path, fps, xz, heading)


def read_root_bvh(path: str | Path, pipeline: MotionPipeline) -> RootPath:
    """The smoothed hip trajectory of a BVH whose root joint is the model's (same name; any
    of the other joints may differ or be missing), at the model rate."""
    motion = read_bvh(path)
    check_y_up(motion, str(path), ConfigError)
    root, expected = motion.skeleton.names[0], pipeline.skeleton.names[0]
    if written_joint_names([root]) != written_joint_names([expected]):  # 'My Hips' is written 'My_Hips'
        raise ConfigError(
            f"{path}: its root joint is {root!r}, the model's {expected!r}; give a take of the model's rig "
            f"(its root is what is read) or a CSV of {','.join(ROOT_COLUMNS)} rows"
        )
    fps = pipeline.config.fps
    if abs(motion.fps - fps) > 1e-9 * fps:
        motion = resample(motion, fps)
    xz, heading = pipeline.root_trajectory(motion)
    return RootPath(str(path), fps, np.concatenate([xz, xz[-1:]]), np.concatenate([heading, heading[-1:]]))


def read_root_path(path: str | Path, pipeline: MotionPipeline) -> RootPath:
    """A root path from a CSV or a BVH file (by its suffix), at the pipeline's rate."""
    suffix = Path(path).suffix.lower()
    if suffix == ".bvh":
        return read_root_bvh(path, pipeline)
    if suffix in (".csv", ".txt"):
        return read_root_csv(path, pipeline.config.fps)
    raise ConfigError(f"`root={path}`: give a .csv of {','.join(ROOT_COLUMNS)} rows or a reference .bvh", field="root")
