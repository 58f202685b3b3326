"""Bounds on numbers from the command line or a file, in one place: finite, within what a
take, a model and this machine can hold, before anything is allocated for them."""

from __future__ import annotations

import math
import numbers
import os

from moglow.errors import ConfigError, MoglowError

MIN_FPS = 1.0  # frame rates of motion, features and outputs (frames/second)
MAX_FPS = 1000.0
MAX_SEED = 2**63 - 1  # torch.Generator.manual_seed takes a signed 64-bit seed


def memory_bytes() -> int | None:
    """This machine's physical memory in bytes (None where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def cpu_count() -> int:
    """The CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def number(
    value,
    field: str,
    low: float | None = None,
    high: float | None = None,
    fix: str = "",
    error: type[MoglowError] = ConfigError,
) -> float:
    """`value` as a float; `error` '`field=value`: ...' unless it is a finite real number in
    [low, high] (either bound None: open). `fix` ends the message."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (low is None or value >= low) and (high is None or value <= high)
    if not ok:
        bounds = " and ".join(
            b
            for b in (f"at least {low:g}" if low is not None else "", f"at most {high:g}" if high is not None else "")
            if b
        )
        shown = f"{value:g}" if isinstance(value, float) else value
        raise error(
            f"`{field}={shown}`: give a finite number{' ' + bounds if bounds else ''}" + (f"; {fix}" if fix else "")
        )
    return float(value)


def whole(value, field: str, low: int, high: int, fix: str = "", error: type[MoglowError] = ConfigError) -> int:
    """`value` as an int; `error` naming `field` unless it is a whole number in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= value <= high:
        raise error(f"`{field}={value}`: give a whole number from {low} to {high}" + (f"; {fix}" if fix else ""))
    return int(value)


def frame_rate(value, field: str = "fps", error: type[MoglowError] = ConfigError) -> float:
    """A frame rate in frames/second, within [MIN_FPS, MAX_FPS]."""
    return number(value, field, MIN_FPS, MAX_FPS, "a frame rate in frames per second, e.g. 20", error)


def seed(value, field: str = "seed") -> int:
    """A random seed that torch.Generator takes (0 to 2**63 - 1)."""
    return whole(value, field, 0, MAX_SEED, "a seed is a whole number such as 0 or 1234")


def fits_in_memory(
    nbytes: float, what: str, fix: str, share: float = 0.5, error: type[MoglowError] = ConfigError
) -> None:
    """`error` '{what} would need N GiB, more than {share} of this machine's M GiB; {fix}' if
    `nbytes` is beyond that share of physical memory (nothing is checked where it is unknown)."""
    memory = memory_bytes()
    if memory is not None and nbytes > share * memory:
        raise error(
            f"{what} would need {nbytes / 2**30:.3g} GiB, more than {share:.0%} of this machine's "
            f"{memory / 2**30:.3g} GiB of memory; {fix}"
        )
