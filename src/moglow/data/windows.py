"""Training windows cut on the fly from a corpus's per-take arrays (nothing stores them).

Items are dicts of float32 tensors `motion (W, Dm)`, `speech (W, Da)`, `style (W, S)`, copied
out of the corpus arrays, so the default collate batches them as (B, W, D).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.utils.data import Dataset

from moglow.errors import CorpusError

if TYPE_CHECKING:  # corpus.py re-exports these datasets, so it cannot be imported here
    from moglow.data.corpus import Corpus, Segment


def _long_enough(corpus: Corpus, split: str, window_frames: int, gap_frames: int = 0) -> list[Segment]:
    if window_frames < 1:
        raise CorpusError(f"window_frames must be at least 1, got {window_frames}")
    segments = corpus.segments(split, gap_frames)
    usable = [s for s in segments if s.length >= window_frames]
    if not usable:
        longest = max((s.length for s in segments), default=0)
        raise CorpusError(
            f"{corpus.directory}: no {split} segment holds a window of {window_frames} frames "
            f"(the longest has {longest}); use a shorter window or give the {split} split more time"
        )
    return usable


def _item(corpus: Corpus, segment: Segment, offset: int, window_frames: int) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(v.copy()) for k, v in corpus.window(segment, offset, window_frames).items()}


class WindowDataset(Dataset):
    """Random windows of `window_frames` frames from the segments of `split`.

    Item i of epoch e is the window number k drawn uniformly from all the split's windows
    (so segments are weighted by their number of window positions), with k from a generator
    seeded by (seed, e, i): the same seed, epoch and index give the same window, in any
    worker. An epoch has (split frames // window_frames) items. Call `set_epoch(e)` before
    each epoch (with DataLoader workers that are not persistent). gap_frames: no window holds
    a training frame within that many frames of a held-out interval (`Corpus.segments`); train
    passes tau + r, the context a frame's control reads.
    """

    def __init__(self, corpus: Corpus, split: str, window_frames: int, seed: int, gap_frames: int = 0):
        self.corpus = corpus
        self.window_frames = int(window_frames)
        self.seed = int(seed)
        self.gap_frames = int(gap_frames)
        self.epoch = 0
        self._segments = _long_enough(corpus, split, self.window_frames, self.gap_frames)
        positions = np.array([s.length - self.window_frames + 1 for s in self._segments])
        self._first = np.concatenate([[0], np.cumsum(positions)])  # first window number per segment
        frames = sum(s.length for s in corpus.segments(split, self.gap_frames))
        self._len = max(1, frames // self.window_frames)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if not 0 <= i < self._len:
            raise IndexError(f"window {i} out of range [0, {self._len})")
        rng = np.random.default_rng([self.seed, self.epoch, int(i)])
        k = int(rng.integers(self._first[-1]))
        s = int(np.searchsorted(self._first, k, side="right")) - 1
        return _item(self.corpus, self._segments[s], k - int(self._first[s]), self.window_frames)


class OrderedWindowDataset(Dataset):
    """Consecutive non-overlapping windows of `window_frames` frames covering each segment of
    `split` in order (for validation); a segment's last frames that do not fill a window are
    left out."""

    def __init__(self, corpus: Corpus, split: str, window_frames: int):
        self.corpus = corpus
        self.window_frames = int(window_frames)
        self._windows = [
            (segment, offset)
            for segment in _long_enough(corpus, split, self.window_frames)
            for offset in range(0, segment.length - self.window_frames + 1, self.window_frames)
        ]

    def __len__(self) -> int:
        return len(self._windows)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        segment, offset = self._windows[i]
        return _item(self.corpus, segment, offset, self.window_frames)
