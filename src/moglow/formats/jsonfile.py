"""Reading JSON safely: every JSON moglow reads (its own files, metadata, request bodies) goes
through `loads`, which refuses nesting deeper than MAX_DEPTH before Python's parser recurses,
and files through `read_json`, which reads a bounded regular file (`moglow.formats.reading`)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from moglow.errors import MoglowError
from moglow.formats.reading import read_bytes

MAX_DEPTH = 200  # moglow's own files nest 5 levels; Python's parser recurses once per level
MAX_JSON_BYTES = 256 * 2**20
_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)  # a JSON string, escapes included
_DEPTH = np.zeros(256, dtype=np.int8)
_DEPTH[[ord("["), ord("{")]], _DEPTH[[ord("]"), ord("}")]] = 1, -1


def nesting_depth(text: str | bytes) -> int:
    """How deep the arrays and objects of JSON `text` nest (brackets inside strings ignored)."""
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else bytes(text)
    steps = _DEPTH[np.frombuffer(_STRING.sub(b"", data), dtype=np.uint8)]
    return int(np.cumsum(steps, dtype=np.int64).max(initial=0))


def loads(text: str | bytes, **options):
    """json.loads of `text` (with json.loads's keyword `options`, e.g. object_pairs_hook);
    json.JSONDecodeError (a ValueError) if it nests deeper than MAX_DEPTH."""
    depth = nesting_depth(text)
    if depth > MAX_DEPTH:
        raise json.JSONDecodeError(f"nested {depth} levels deep, more than the {MAX_DEPTH} moglow reads", "", 0)
    return json.loads(text, **options)


def read_json(
    path: str | Path, error: type[MoglowError] = MoglowError, fix: str = "", limit: int = MAX_JSON_BYTES, **options
):
    """The JSON value in the regular file `path` (at most `limit` bytes; `options` as for
    `loads`); `error` naming the file, the problem and `fix` if it cannot be read or parsed."""
    data = read_bytes(path, error, limit, "JSON file", fix)
    try:
        return loads(data.decode("utf-8"), **options)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise error(f"{path}: not valid JSON ({e})" + (f"; {fix}" if fix else "")) from None


def read_json_object(path: Path, fix: str, error: type[MoglowError] = MoglowError, limit: int = MAX_JSON_BYTES) -> dict:
    """The JSON object in `path` (at most `limit` bytes); `error` naming the file, the problem
    and `fix` if it cannot be read, is not JSON or is not an object."""
    data = read_json(path, error, fix, limit)
    if not isinstance(data, dict):
        raise error(f"{path}: not a JSON object; {fix}")
    return data
