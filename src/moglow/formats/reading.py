"""Reading input files in bounded memory: regular files only (a path to /dev/zero, a pipe or a
folder is refused before any byte is read), never more bytes than the file holds or than a
limit set against this machine's memory."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from moglow.errors import MoglowError
from moglow.limits import memory_bytes

MIN_LIMIT_BYTES = 64 * 2**20


def max_file_bytes() -> int:
    """The largest file moglow reads whole: a sixteenth of this machine's memory (parsing takes
    several times the text), at least 64 MiB."""
    memory = memory_bytes()
    return max(MIN_LIMIT_BYTES, memory // 16) if memory else 2**31


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a pipe"
    return "a socket or other special file"


def _open(path: Path, error: type[MoglowError], fix: str) -> int:
    """A read-only descriptor of the regular file `path`; `error` naming it otherwise."""
    fix = fix or "check the path"
    try:  # O_NONBLOCK: a pipe opens at once instead of waiting for a writer
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such file (cannot read it); {fix}") from None
    except PermissionError:
        raise error(f"{path}: cannot read it (permission denied); make the file readable (chmod +r)") from None
    except OSError as e:
        if os.path.isdir(path):
            raise error(f"{path}: is a folder, not a file; give the path of a file") from None
        raise error(f"{path}: cannot read it ({e.strerror}); {fix}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise error(f"{path}: is {_kind(mode)}, not a regular file; give the path of a file")
    return fd


def regular_file_size(path: str | os.PathLike, error: type[MoglowError] = MoglowError, fix: str = "") -> int:
    """The size in bytes of the regular file `path` (after symlinks); `error` naming the path
    if it is missing, unreadable, a folder, a device, a pipe or a socket."""
    fd = _open(Path(path), error, fix)
    try:
        return os.fstat(fd).st_size
    finally:
        os.close(fd)


def read_bytes(
    path: str | os.PathLike,
    error: type[MoglowError] = MoglowError,
    limit: int | None = None,
    what: str = "file",
    fix: str = "",
) -> bytes:
    """The bytes of the regular file `path`, at most `limit` (default `max_file_bytes()`);
    `error` naming the path, its size and the limit otherwise (see `regular_file_size`)."""
    path, limit = Path(path), max_file_bytes() if limit is None else limit
    fd = _open(path, error, fix)
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(fd).st_size
        if size > limit:
            raise error(
                f"{path}: holds {size / 2**20:.1f} MiB, more than the {limit / 2**20:.0f} MiB moglow reads "
                f"for a {what}; split it or check that it is the right file"
            )
        try:
            data = f.read(size + 1)  # read(n) allocates n bytes at once: never more than the file holds
        except OSError as e:
            raise error(f"{path}: cannot read it ({e.strerror}); {fix or 'check the file'}") from None
    if len(data) > size:
        raise error(f"{path}: grew while it was read; read it when it is complete")
    return data
