"""The studio's work folder: uploads, curves and generations stored under generated ids.

    WORKDIR/uploads/<id>.wav, <id>.json     speech uploaded (or picked from WORKDIR/*.wav)
    WORKDIR/curves/<id>.csv                 style curves and root paths (uploaded or drawn)
    WORKDIR/generations/<id>/               a `moglow synthesize` folder + studio.json

Names given by users are kept as labels only; they never become paths. Ids are 12 hex digits;
an id from a request is checked against that form and looked up, never joined as given.
Nothing is overwritten: each upload and generation gets a new id.
"""

from __future__ import annotations

import numbers
import os
import re
import shutil
import uuid
from collections.abc import AsyncIterator, Sequence
from pathlib import Path

import numpy as np

from moglow.audio import load_wav
from moglow.errors import AudioError, MoglowError, StyleError
from moglow.formats import atomic
from moglow.formats.jsonfile import read_json_object
from moglow.formats.tables import read_table

ID = re.compile(r"^[0-9a-f]{12}$")
MAX_UPLOAD_BYTES = 64 * 2**20
MAX_SPEECH_SECONDS = 600.0
MIN_FREE_BYTES = 2**30  # an upload or a generation starts only while this much more is free
WAVEFORM_BINS = 1000


STORE_JSON_BYTES = 16 * 2**20  # the studio's own small records (an upload's info, a generation's studio.json)


def read_store_file(path: Path) -> dict:
    """A record of the work folder (bounded, depth-limited); a MoglowError naming the file if it
    is unreadable, oversized, nested too deep or not a JSON object."""
    return read_json_object(
        path, "delete it (and its upload or generation) from the work folder", limit=STORE_JSON_BYTES
    )


class NotFound(MoglowError):
    """An id that names nothing stored."""


class TooLarge(MoglowError):
    """An upload over the size limit."""


class DiskFull(MoglowError):
    """The work folder's disk keeps less than the studio's margin free: answered 507."""


def new_id() -> str:
    return uuid.uuid4().hex[:12]


def label(name: str | None, default: str) -> str:
    """A user's file name as a display label: its last component, printable, at most 80 characters."""
    name = Path(str(name or default).replace("\\", "/")).name
    name = "".join(c for c in name if c.isprintable()).strip()
    return name[:80] or default


def write_json(path: Path, data) -> None:
    """JSON on one line, written atomically."""
    atomic.write_json(path, data, indent=None, sort_keys=False)


def waveform(samples: np.ndarray, bins: int = WAVEFORM_BINS) -> list[list[float]]:
    """[min, max] of the samples (N,) in each of `bins` equal spans: the drawn waveform."""
    bins = max(1, min(bins, len(samples)))
    spans = samples[: len(samples) // bins * bins].reshape(bins, -1)
    return np.round(np.stack([spans.min(1), spans.max(1)], 1), 4).tolist()


class Workdir:
    """The studio's files under `root` (created if missing)."""

    def __init__(
        self,
        root: str | Path,
        max_upload_bytes: int = MAX_UPLOAD_BYTES,
        max_speech_seconds: float = MAX_SPEECH_SECONDS,
        min_free_bytes: int = MIN_FREE_BYTES,
    ):
        self.root = Path(root)
        self.max_upload_bytes = int(max_upload_bytes)
        self.max_speech_seconds = float(max_speech_seconds)
        self.min_free_bytes = int(min_free_bytes)
        for sub in ("uploads", "curves", "generations"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    def path(self, kind: str, item_id: str, suffix: str = "") -> Path:
        """The stored file or folder of an id (NotFound unless it exists)."""
        path = self.root / kind / f"{item_id}{suffix}" if ID.match(str(item_id)) else None
        if path is None or not path.exists():
            raise NotFound(
                f"{kind[:-1]} {str(item_id)[:40]!r}: not found in this studio's work folder; "
                "upload it again or pick one from the list"
            )
        return path

    async def receive(self, chunks: AsyncIterator[bytes], kind: str, suffix: str) -> tuple[str, Path]:
        """Store a streamed upload under a new id; TooLarge past the size limit, DiskFull
        (`check_space`) before a byte is written."""
        self.check_space()
        item_id = new_id()
        tmp = self.root / kind / f".{item_id}.partial{suffix}"
        size = 0
        try:
            with open(tmp, "wb") as f:
                async for chunk in chunks:
                    size += len(chunk)
                    if size > self.max_upload_bytes:
                        raise TooLarge(
                            f"the upload is over the studio's limit of {self.max_upload_bytes / 2**20:g} MiB; "
                            "send a shorter recording (16 kHz mono WAV is 1.9 MiB a minute)"
                        )
                    f.write(chunk)
            return item_id, tmp
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def check_space(self) -> None:
        """DiskFull unless the work folder's disk has min_free_bytes free beyond the largest
        upload: no client fills the disk, however many uploads or takes it asks for."""
        free = shutil.disk_usage(self.root).free
        if free < self.min_free_bytes + self.max_upload_bytes:
            raise DiskFull(
                f"the studio's disk ({self.root}) has {free / 2**30:.2f} GiB free, under its margin of "
                f"{(self.min_free_bytes + self.max_upload_bytes) / 2**30:.2f} GiB; delete old generations or uploads "
                "there, or start the studio with a work folder on a larger disk"
            )

    # -- speech ----------------------------------------------------------------------------
    def add_speech(self, item_id: str, tmp: Path, name: str) -> dict:
        """Check an uploaded file as `moglow synthesize` would (message naming the user's file)
        and keep it: {'id', 'name', 'seconds', 'sample_rate'}."""
        try:
            try:
                samples, rate = load_wav(tmp)
            except MoglowError as e:
                raise type(e)(str(e).replace(str(tmp), name)) from None
            seconds = len(samples) / rate
            if seconds > self.max_speech_seconds:
                raise AudioError(
                    f"{name}: {seconds / 60:.1f} min of audio; the studio takes up to "
                    f"{self.max_speech_seconds / 60:g} min: cut it into parts, or run moglow synthesize on it"
                )
            info = {"id": item_id, "name": name, "seconds": seconds, "sample_rate": rate}
            os.replace(tmp, self.root / "uploads" / f"{item_id}.wav")
        finally:
            tmp.unlink(missing_ok=True)
        write_json(self.root / "uploads" / f"{item_id}.json", info)
        return info

    def speech(self, item_id: str) -> dict:
        """An upload's info with its waveform ([min, max] pairs)."""
        info = read_store_file(self.path("uploads", item_id, ".json"))
        samples, _ = load_wav(self.path("uploads", item_id, ".wav"))
        return {**info, "waveform": waveform(samples)}

    def speeches(self) -> list[dict]:
        """Every upload's info, oldest first."""
        files = sorted((self.root / "uploads").glob("*.json"), key=os.path.getmtime)
        return [read_store_file(p) for p in files if ID.match(p.stem)]

    def workdir_wavs(self) -> list[str]:
        """Names of the WAV files lying in the work folder itself (to pick instead of uploading)."""
        return sorted(p.name for p in self.root.iterdir() if p.suffix.lower() == ".wav" and p.is_file())

    def workdir_wav(self, name: str) -> Path:
        """A work folder WAV by name: only names from `workdir_wavs` are accepted."""
        if name not in self.workdir_wavs():
            raise NotFound(
                f"{label(name, 'file')}: no such WAV in the work folder {self.root}; "
                f"pick one of: {', '.join(self.workdir_wavs()) or 'none'}"
            )
        return self.root / name

    # -- curves ----------------------------------------------------------------------------
    def add_table(
        self,
        item_id: str,
        tmp: Path,
        name: str,
        columns: Sequence[str] = ("time", "value"),
        error: type[MoglowError] = StyleError,
    ) -> dict:
        """Check a CSV as `--style NAME=curve.csv` (or `--root`) would and keep it:
        {'id', 'name', 'rows': [[time, value...], ...]}."""
        try:
            try:
                rows = read_table(tmp, tuple(columns), error)[1]
            except MoglowError as e:
                raise type(e)(str(e).replace(str(tmp), name)) from None
            os.replace(tmp, self.root / "curves" / f"{item_id}.csv")
        finally:
            tmp.unlink(missing_ok=True)
        return {"id": item_id, "name": name, "rows": rows.tolist()}

    def points_table(self, points, columns: Sequence[str], what: str, error: type[MoglowError] = StyleError) -> Path:
        """A drawn curve or path ([[time, ...], ...] from JSON) kept as a checked CSV."""
        if not isinstance(points, list) or not all(isinstance(p, list) for p in points):
            raise error(f"{what}: points must be a list of [{', '.join(columns)}] lists")
        for i, point in enumerate(points):
            if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in point):
                raise error(f"{what}, point {i}: {str(point)[:60]} is not {len(columns)} numbers ({','.join(columns)})")
        item_id = new_id()
        tmp = self.root / "curves" / f".{item_id}.partial.csv"
        tmp.write_text(",".join(columns) + "\n" + "".join(",".join(map(str, p)) + "\n" for p in points))
        self.add_table(item_id, tmp, what, columns, error)
        return self.root / "curves" / f"{item_id}.csv"

    # -- generations -----------------------------------------------------------------------
    def new_generation(self) -> tuple[str, Path]:
        """A new generation's id and (not yet existing) folder."""
        item_id = new_id()
        return item_id, self.root / "generations" / item_id

    def generation(self, item_id: str) -> Path:
        """studio.json of a complete generation (NotFound while it is still being written)."""
        path = self.path("generations", item_id) / "studio.json"
        if not path.is_file():
            raise NotFound(f"generation {item_id}: not complete yet; wait for its job to finish")
        return path

    def generations(self) -> list[dict]:
        """studio.json of every complete generation, oldest first."""
        files = sorted((self.root / "generations").glob("*/studio.json"), key=os.path.getmtime)
        return [read_store_file(p) for p in files if ID.match(p.parent.name)]
