"""The atomic write, and write failures as user errors.

`atomic_path(path)`: content goes to a temporary sibling (same folder, so the rename stays on one
file system) that is renamed onto the target when complete and removed if writing fails: a file
appears complete under its name or not at all.

`writing(path)`: a full disk shows up as OSError (ENOSPC, EDQUOT, EFBIG) from Python's own writes,
but as a bare RuntimeError ("unexpected pos ...") from torch.save; both become a WriteError naming
`path`, so the command line exits with 2 and a sentence instead of a traceback.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from moglow.errors import WriteError


def _reason(path: Path, error: BaseException) -> str:
    """Why writing `path` failed, in words."""
    if isinstance(error, OSError) and error.errno is not None:
        return os.strerror(error.errno)
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return "the write failed"
    return f"the write failed with {free / 2**20:.0f} MiB free on its disk: is the disk full?"


@contextmanager
def writing(path: str | os.PathLike, kept: str = "") -> Iterator[None]:
    """Run a block that writes `path`; an OSError or RuntimeError (torch.save's) becomes a
    WriteError '{path}: cannot be written ({why}){kept}'. A WriteError passes unchanged."""
    try:
        yield
    except WriteError:
        raise
    except (OSError, RuntimeError) as e:
        raise WriteError(f"{path}: cannot be written ({_reason(Path(path), e)}){kept}") from None


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary sibling of `path` to write in the block; renamed onto `path` when the block
    completes, removed if it raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """A hidden staging folder beside `path` (`.NAME.partial-PID-XXXXXXXX`, as `folderlock`'s
    `remove_leftovers` knows it) to fill in the block; when the block completes it takes the place
    of `path`, which must be absent or empty; removed if the block raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = path.parent / f".{path.name}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    staging.mkdir()  # with the user's umask, as the folder it becomes
    try:
        yield staging
        if path.is_dir():
            path.rmdir()
        os.replace(staging, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write `text` to `path` atomically; returns the path. WriteError if it cannot be written
    (e.g. a full disk), the file then as it was before."""
    path = Path(path)
    with writing(path, f"; {path.name} is as it was before"), atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def write_json(path: str | os.PathLike, data, indent: int = 1, sort_keys: bool = True) -> Path:
    """Write `data` as JSON (with a final newline) to `path` atomically; returns the path."""
    return write_text(path, json.dumps(data, indent=indent, sort_keys=sort_keys) + "\n")
