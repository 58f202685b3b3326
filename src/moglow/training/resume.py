"""The resume state: Lightning's training state saved as plain tensors and values.

Lightning's checkpoint dict (weights, optimiser and schedule states, loop counters, callback
states) holds nothing but tensors, numbers, strings and containers, so this CheckpointIO saves
it atomically with torch.save and loads it with weights_only=True: resuming a run never
unpickles code.
"""

from __future__ import annotations

import pickle
import zipfile

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO

from moglow.errors import CheckpointError
from moglow.formats.checkpoint import atomic_save


class SafeCheckpointIO(TorchCheckpointIO):
    """Atomic saves; weights_only loads (CheckpointError if the file is unreadable)."""

    def save_checkpoint(self, checkpoint, path, storage_options=None) -> None:
        atomic_save(checkpoint, path)

    def load_checkpoint(self, path, map_location=None, weights_only=None):
        return load_resume_state(path, map_location)


def load_resume_state(path, map_location=None, mmap: bool = False) -> dict:
    """A run's resume.pt, loaded with weights_only=True (mmap: tensors mapped, not read)."""
    try:
        return torch.load(path, map_location=map_location or "cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as e:
        if "Unsupported global" not in str(e):  # never quote torch's advice to unpickle anyway
            raise _unreadable(path, "not a resume state written by moglow") from None
        raise CheckpointError(
            f"{path}: holds Python objects other than tensors and plain values, which moglow never saves; it was "
            "not written by moglow and is not loaded, for safety. To train again, start a new run with another `out`"
        ) from None
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile) as e:
        raise _unreadable(path, str(e).splitlines()[0]) from None


def _unreadable(path, why: str) -> CheckpointError:
    return CheckpointError(
        f"{path}: unreadable resume state ({why}); this run cannot be resumed. "
        "Its best.pt and last.pt remain usable for synthesis; to train again, start a new run with another `out`"
    )
