"""Held-out negative log-likelihood of a flow checkpoint and three bottom lines on the same frames.

Everything is on the corpus's standardised motion features (what the flow models), in nats:
`nll_frame` is the mean over scored frames of -log p(x_t | ...) summed over the scored
channels, `nll_channel` = nll_frame / channels. The bottom lines are fitted on the training
split's frames, chosen by the same rule as the scored frames, and are each a diagonal Gaussian:
- `standard_normal`: x_t ~ N(0, 1) per channel (the features' training distribution, roughly);
- `previous_pose`: x_t = x_{t-1} + e, e ~ N(mean, var) per channel;
- `linear_ar`: x_t = W [x_{t-1}, ..., x_{t-tau}, 1] + e by least squares, e ~ N(0, var) per
  channel (the tau past poses alone: no speech, no style).
Scored frames of a segment of L frames: every t in [tau, L - lookahead), or with
`window_frames` W the frames tau .. W - lookahead - 1 of consecutive windows of W frames (the
frames the flow scores during validation, its recurrent state starting afresh in each window).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from moglow.data.corpus import Corpus
from moglow.errors import CheckpointError, CorpusError
from moglow.synthesis.checkpoint import Checkpoint, load_checkpoint

BOTTOM_LINES = ("standard_normal", "previous_pose", "linear_ar")
LOG_2PI = math.log(2.0 * math.pi)


def scored_frames(length: int, tau: int, lookahead: int = 0, window_frames: int | None = None) -> np.ndarray:
    """Indices (N,) of the scored frames of a segment of `length` frames (see the module doc)."""
    if window_frames is None:
        return np.arange(tau, max(tau, length - lookahead))
    offsets = np.arange(0, length - window_frames + 1, window_frames)
    inner = np.arange(tau, window_frames - lookahead)
    return (offsets[:, None] + inner[None]).ravel()


def _frames(corpus: Corpus, split: str, tau: int, lookahead: int, window_frames: int | None):
    """(past (N, tau, D), current (N, D)) float64 motion features of the scored frames of `split`."""
    past, current = [], []
    for segment in corpus.segments(split):
        motion = corpus.arrays[segment.file]["motion"][segment.start : segment.stop].astype(np.float64)
        t = scored_frames(segment.length, tau, lookahead, window_frames)
        past.append(motion[t[:, None] - np.arange(1, tau + 1)[None]])
        current.append(motion[t])
    if not current or sum(len(c) for c in current) == 0:
        raise CorpusError(
            f"{corpus.directory}: the {split} split has no frame with {tau} past poses"
            f"{f' in windows of {window_frames} frames' if window_frames else ''}; give it more time (moglow prepare's `split`)"
        )
    return np.concatenate(past), np.concatenate(current)


def _gaussian_nll(residual: np.ndarray, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """-log N(residual; mean, var) per frame (N,), summed over channels."""
    return 0.5 * np.sum(LOG_2PI + np.log(var) + (residual - mean) ** 2 / var, axis=1)


def _summary(nll: np.ndarray, channels: int) -> dict:
    frame = float(nll.mean())
    return {"nll_frame": frame, "nll_channel": frame / channels}


def bottom_lines(
    corpus: str | Path | Corpus,
    split: str,
    tau: int = 5,
    lookahead: int = 0,
    window_frames: int | None = None,
    given_dim: int = 0,
) -> dict:
    """NLLs of the three bottom lines (fitted on 'train') on the scored frames of `split`:
    {'standard_normal' | 'previous_pose' | 'linear_ar': {'nll_frame', 'nll_channel'}, 'frames',
    'channels'}. given_dim: leading channels that are model inputs (FB-C root), not scored."""
    corpus = corpus if isinstance(corpus, Corpus) else Corpus.load(Path(corpus))
    train_past, train_now = _frames(corpus, "train", tau, lookahead, window_frames)
    past, now = _frames(corpus, split, tau, lookahead, window_frames)
    scored = slice(given_dim, None)
    channels = now.shape[1] - given_dim

    step = train_now[:, scored] - train_past[:, 0, scored]
    step_mean, step_var = step.mean(axis=0), np.maximum(step.var(axis=0), 1e-12)

    def design(p: np.ndarray) -> np.ndarray:
        return np.concatenate([p.reshape(len(p), -1), np.ones((len(p), 1))], axis=1)

    weights = np.linalg.lstsq(design(train_past), train_now[:, scored], rcond=None)[0]
    ar_var = np.maximum((train_now[:, scored] - design(train_past) @ weights).var(axis=0), 1e-12)

    x = now[:, scored]
    zero, one = np.zeros(channels), np.ones(channels)
    return {
        "standard_normal": _summary(_gaussian_nll(x, zero, one), channels),
        "previous_pose": _summary(_gaussian_nll(x - past[:, 0, scored], step_mean, step_var), channels),
        "linear_ar": _summary(_gaussian_nll(x - design(past) @ weights, zero, ar_var), channels),
        "frames": int(len(x)),
        "channels": int(channels),
    }


def _check_same_corpus(checkpoint: Checkpoint, corpus: Corpus, source: str) -> None:
    """CorpusError unless the checkpoint was trained on features standardised as the corpus's."""
    mine, theirs = checkpoint.pipeline, corpus.pipeline
    if mine.feature_names != theirs.feature_names or not np.allclose(mine.feature_mean, theirs.feature_mean):
        raise CorpusError(
            f"{source}: the checkpoint was trained on another corpus than {corpus.directory} (its motion features or "
            "their standardisation differ); give as `corpus` the corpus it was trained on"
        )


@torch.no_grad()
def flow_nll(
    checkpoint: str | Path | Checkpoint, corpus: str | Path | Corpus, split: str = "test", batch_size: int = 32
) -> dict:
    """Held-out NLL of a flow checkpoint on `split` of the corpus it was trained on, scored
    like validation (windows of the run's window_frames, no data dropout), with the bottom
    lines on the same frames: {'flow': {'nll_frame', 'nll_channel'}, 'bottom_lines': ...,
    'frames', 'channels', 'windows', 'step'}."""
    source = "<Checkpoint>" if isinstance(checkpoint, Checkpoint) else str(checkpoint)
    checkpoint = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
    corpus = corpus if isinstance(corpus, Corpus) else Corpus.load(Path(corpus))
    model = checkpoint.model.eval()
    if not hasattr(model, "log_likelihood"):
        raise CheckpointError(f"{source}: not a flow model (it has no likelihood); give a MoGlow checkpoint")
    _check_same_corpus(checkpoint, corpus, source)
    c, W = model.config, int(checkpoint.train_config["window_frames"])
    columns = [corpus.style_names.index(n) for n in checkpoint.style.get("names", [])]
    windows = [
        corpus.window(segment, offset, W)
        for segment in corpus.segments(split)
        for offset in range(0, segment.length - W + 1, W)
    ]
    if not windows:
        raise CorpusError(
            f"{corpus.directory}: no {split} segment holds a window of {W} frames; give the split more time"
        )
    total, frames = 0.0, 0
    for start in range(0, len(windows), batch_size):
        batch = windows[start : start + batch_size]
        motion, speech, style = (
            torch.from_numpy(np.stack([w[k] for w in batch])) for k in ("motion", "speech", "style")
        )
        ll = model.log_likelihood(motion, speech, style[..., columns] if columns else None)
        total, frames = total - float(ll.double().sum()), frames + ll.numel()
    lines = bottom_lines(corpus, split, c.tau, c.lookahead, W, c.given_dim)
    if lines["frames"] != frames:
        raise AssertionError(f"flow scored {frames} frames, the bottom lines {lines['frames']}")
    return {
        "flow": {"nll_frame": total / frames, "nll_channel": total / frames / c.pose_dim},
        "bottom_lines": {k: lines[k] for k in BOTTOM_LINES},
        "frames": frames,
        "channels": c.pose_dim,
        "windows": len(windows),
        "step": checkpoint.step,
    }
