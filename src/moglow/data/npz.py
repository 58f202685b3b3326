"""Byte-reproducible .npz files: `np.savez` stamps the current time into the zip; this does not."""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can hold


def save_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write `arrays` (uncompressed, sorted by name, fixed timestamps) as an .npz that
    `np.load` reads; the same arrays always give the same bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
            info.external_attr = 0o644 << 16
            with archive.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arrays[name]), allow_pickle=False)


def load_npz(path: Path, shapes: Mapping[str, tuple[int, ...]], dtype=np.float32) -> dict[str, np.ndarray]:
    """The arrays `shapes` names from the .npz `path`, each .npy header checked (shape, dtype,
    no Python objects) before its data is read, so a damaged or crafted file never allocates
    more than the shapes promise. ValueError saying what differs; KeyError for a missing array;
    OSError, zipfile.BadZipFile or EOFError for a damaged file."""
    arrays = {}
    with zipfile.ZipFile(path) as archive:
        for name, shape in shapes.items():
            with archive.open(f"{name}.npy") as f:
                version = np.lib.format.read_magic(f)
                read_header = (
                    np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                )
                found, fortran, found_dtype = read_header(f)
                if found_dtype.hasobject:
                    raise ValueError(f"its {name} array holds Python objects (pickle)")
                if tuple(found) != tuple(shape) or found_dtype != np.dtype(dtype):
                    raise ValueError(
                        f"its {name} array is {found_dtype} {tuple(found)}, not {np.dtype(dtype)} {tuple(shape)}"
                    )
                nbytes = int(np.prod(shape, dtype=np.int64)) * found_dtype.itemsize
                data = f.read(nbytes)
                if len(data) != nbytes:
                    raise EOFError(f"its {name} array stops after {len(data)} of {nbytes} bytes")
                flat = np.frombuffer(data, dtype=found_dtype)
                arrays[name] = flat.reshape(shape[::-1]).T.copy() if fortran else flat.reshape(shape).copy()
    return arrays
