"""A studio over a tiny saved checkpoint (tests/synthesis_checkpoints.py) for the API and
browser tests."""

from __future__ import annotations

import io

import numpy as np
import soundfile as sf
import torch
from synthesis_checkpoints import speech_clip, tiny_checkpoint

from moglow.formats.checkpoint import save_checkpoint
from moglow.studio import ModelCatalog, create_app
from moglow.studio.store import Workdir

BASE = "http://127.0.0.1:8000"


def saved_checkpoint(path, kind: str = "upper", root_control: bool = False, **tiny):
    """A tiny checkpoint with a 'height' style channel, saved at `path`: upper body, or full
    body ('full') following a given root path (root_control); tiny: more `tiny_checkpoint`
    options (speech_dynamics, speech)."""
    torch.set_num_threads(1)
    c = tiny_checkpoint(kind, root_control=root_control, **tiny)
    return save_checkpoint(
        path, c.model, c.pipeline.to_dict(), c.speech_config.to_dict(), c.style, c.train_config, c.step
    )


def wav_bytes(seconds: float = 2.0) -> bytes:
    """A few seconds of the sample speech as 16-bit WAV bytes."""
    samples, rate = speech_clip("upper", seconds=seconds)
    buffer = io.BytesIO()
    sf.write(buffer, np.asarray(samples), rate, format="WAV", subtype="PCM_16")
    return buffer.getvalue()


def studio_app(checkpoint, workdir, **kwargs):
    """The app over one checkpoint (its id 'm0'); kwargs go to Workdir (limits)."""
    start = kwargs.pop("start_worker", True)
    return create_app(ModelCatalog([checkpoint], threads=1), Workdir(workdir, **kwargs), start_worker=start)
