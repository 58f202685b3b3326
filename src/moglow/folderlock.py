"""One writer per output folder: a lock file beside the folder, and the leftovers of killed writers.

`moglow train --out RUN` and `moglow prepare --out CORPUS` hold `.RUN.lock` (next to the folder,
since prepare replaces the folder itself) while they write. The lock file is created atomically
(O_CREAT | O_EXCL) and holds the owner's pid and host; a lock whose process is gone (killed) is
stale and taken over. Whoever holds the lock also removes what killed writers left behind:
`.NAME.PID.tmp` files (atomic writes cut short) and `.FOLDER.partial-*` staging folders.
"""

from __future__ import annotations

import glob
import json
import os
import re
import shutil
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from moglow.errors import ConfigError, MoglowError, WriteError
from moglow.formats.jsonfile import read_json

LOCK_BYTES = 64 * 2**10  # a lock holds {"pid", "host", "command"}: a bigger one is not ours, so stale
WRITE_GRACE_SECONDS = 5.0  # an empty or unreadable lock older than this is stale
TMP_FILE = re.compile(r"^\..+\.(?P<pid>\d+)\.tmp$")  # atomic writes: .NAME.PID.tmp


def lock_path(folder: Path) -> Path:
    """The lock file of `folder`: `.NAME.lock` in its parent."""
    folder = Path(folder).absolute()
    return folder.parent / f".{folder.name}.lock"


def _alive(pid: int) -> bool:
    """Whether process `pid` exists on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _owner(path: Path) -> dict | None:
    """The {'pid', 'host', 'command'} of the lock at `path`, or None if it is gone or unreadable."""
    try:
        owner = read_json(path, limit=LOCK_BYTES)
        return owner if isinstance(owner, dict) and isinstance(owner.get("pid"), int) else None
    except MoglowError:  # gone, unreadable, oversized, nested too deep or not JSON: stale
        return None


def _take(path: Path, command: str) -> bool:
    """Create the lock file atomically; False if it exists. A lock that cannot be written whole
    (a full disk) is removed again and WriteError raised: no empty lock is left behind."""
    owner = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "command": command}).encode()
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    except OSError as e:
        raise WriteError(f"{path}: the lock file cannot be created ({e.strerror}); nothing was written") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(owner)
    except OSError as e:
        path.unlink(missing_ok=True)
        raise WriteError(f"{path}: the lock file cannot be written ({e.strerror}); nothing was written") from None
    return True


def _unreadable_is_stale(path: Path) -> bool:
    """Whether the empty or unreadable lock at `path` is older than WRITE_GRACE_SECONDS (its writer
    died or failed between creating and writing it); a younger one is being written now."""
    try:
        return time.time() - path.stat().st_mtime > WRITE_GRACE_SECONDS
    except OSError:
        return False


def acquire(folder: Path, command: str) -> Path:
    """Take the lock of `folder` for `command` ('train', 'prepare'); returns the lock file.
    ConfigError naming the folder and the owner if another live process holds it."""
    path = lock_path(folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(3):  # a stale lock is removed, then taken like a fresh one
        if _take(path, command):
            return path
        owner = _owner(path)
        if owner is None and path.exists():  # being written by its owner this instant, or damaged
            if _unreadable_is_stale(path):
                path.unlink(missing_ok=True)
                continue
            raise ConfigError(
                f"{folder}: another moglow process is taking its lock (lock file {path}) this instant; "
                f"wait a moment, or choose another `out`"
            )
        if owner is None:
            continue
        here = owner.get("host") == socket.gethostname()
        if here and owner["pid"] > 0 and not _alive(owner["pid"]):
            path.unlink(missing_ok=True)  # its process was killed: stale
            continue
        where = f"process {owner['pid']}" + ("" if here else f" on {owner.get('host')}")
        raise ConfigError(
            f"{folder}: another `moglow {owner.get('command', '?')}` ({where}) is writing this folder (lock file "
            f"{path}); wait for it to finish or choose another `out` (if no such process runs, delete {path})"
        )
    raise ConfigError(f"{folder}: its lock file {path} keeps changing hands; choose another `out`")


def release(path: Path) -> None:
    """Remove the lock file `path` if this process holds it."""
    owner = _owner(path)
    if owner is not None and owner["pid"] == os.getpid():
        path.unlink(missing_ok=True)


RANK_VARIABLES = ("RANK", "LOCAL_RANK", "NODE_RANK", "SLURM_PROCID")  # set by Lightning, torchrun, SLURM


def secondary_rank() -> bool:
    """Whether this process is a rank > 0 of a multi-process (DDP) run, launched by its rank 0."""
    return any(os.environ.get(name, "0").strip() not in ("", "0") for name in RANK_VARIABLES)


@contextmanager
def folder_lock(folder: str | os.PathLike, command: str) -> Iterator[Path | None]:
    """Hold the lock of `folder` for the block (see `acquire`), then remove leftovers of killed
    writers (`remove_leftovers`) before the block runs. The other ranks of a multi-process
    run (RANK_VARIABLES non-zero) work under their rank 0's lock: they take none (None)."""
    if secondary_rank():
        yield None
        return
    path = acquire(Path(folder), command)
    try:
        remove_leftovers(Path(folder))
        yield path
    finally:
        release(path)


def remove_leftovers(folder: Path) -> list[Path]:
    """Delete `.NAME.PID.tmp` files in `folder` (and its subfolders) whose process is gone and `.FOLDER.partial-*`
    folders beside it (call with the folder's lock held); returns what was removed."""
    removed = []
    if folder.is_dir():
        for p in folder.rglob(".*.tmp"):
            match = TMP_FILE.match(p.name)
            if match and p.is_file() and not _alive(int(match["pid"])):
                p.unlink(missing_ok=True)
                removed.append(p)
    if folder.parent.is_dir():
        for p in folder.parent.glob(f".{glob.escape(folder.name)}.partial-*"):
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed
