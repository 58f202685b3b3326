"""The LightningModule: teacher-forced NLL, Adam(W) + Noam, two-stage gradient clipping.

Randomness is a function of the step: the batch of optimiser step s on rank r holds dataset
items that depend only on (seed, s, r) (`StepBatchSampler`), and the data-dropout mask of its
micro-batch m is drawn from a generator seeded by (seed, s, r, m). Nothing random lives in
global RNG state, so resuming from step s continues exactly, on any number of ranks. A batch
is split into micro-batches whose gradients Lightning accumulates (accumulate_grad_batches).
"""

from __future__ import annotations

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from moglow.errors import MoglowError
from moglow.model.moglow import MoGlow
from moglow.training.presets import TrainConfig
from moglow.training.schedule import noam_scheduler


class TrainingDiverged(MoglowError):
    """The loss or the gradients became NaN or infinite."""


def step_seed(seed: int, step: int, rank: int = 0, micro: int = 0, stream: int = 0) -> int:
    """A 63-bit seed mixed from non-negative (seed, step, rank, micro-batch) for random `stream`
    (0: data dropout, 1: development samples)."""
    entropy = [stream, seed, step, rank, micro]
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint64)[0] >> np.uint64(1))


class EpochIndexed(Dataset):
    """Item g of a WindowDataset-like `windows` (with set_epoch) read as item g % n of epoch g // n."""

    def __init__(self, windows):
        self.windows = windows

    def __getitem__(self, g: int):
        epoch, i = divmod(int(g), len(self.windows))
        self.windows.set_epoch(epoch)
        return self.windows[i]


class StepBatchSampler(Sampler):
    """Endless micro-batches of global item indices: the batch of step s on rank r is items
    (s * world + r) * B + j, j < B, yielded in micro-batches of `micro_batch` items, from step
    `start_step` (the resumed step) on."""

    def __init__(self, batch_size: int, micro_batch: int, start_step: int = 0, rank: int = 0, world_size: int = 1):
        self.batch_size, self.micro_batch = batch_size, micro_batch
        self.start_step, self.rank, self.world_size = start_step, rank, world_size

    def __iter__(self):
        s = self.start_step
        while True:
            first = (s * self.world_size + self.rank) * self.batch_size
            for m in range(first, first + self.batch_size, self.micro_batch):
                yield list(range(m, m + self.micro_batch))
            s += 1


class MoGlowModule(pl.LightningModule):
    """Trains `model` on batches {'motion', 'speech', 'style'} (B, W, .) of `train_windows`.

    style_columns: the corpus style channels the model takes (empty: speech only); micro_batch:
    windows per pass (a divisor of config.batch_size; the Trainer must accumulate
    `accumulate` passes); start_step: the step training starts from (the resumed step;
    Lightning restores the rest).
    """

    def __init__(
        self,
        model: MoGlow,
        config: TrainConfig,
        train_windows,
        style_columns: list[int],
        micro_batch: int,
        start_step: int = 0,
    ):
        super().__init__()
        self.model = model
        self.config = config
        self.micro_batch = micro_batch
        self.accumulate = config.batch_size // micro_batch
        self.train_windows = train_windows
        self.register_buffer("style_columns", torch.tensor(style_columns, dtype=torch.long), persistent=False)
        self.start_step = start_step

    def select_style(self, style: torch.Tensor) -> torch.Tensor | None:
        """The model's channels of corpus style (..., S_corpus), or None for a speech-only model."""
        return style.index_select(-1, self.style_columns) if len(self.style_columns) else None

    def inputs(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """(motion, speech, style or None) of a batch {'motion', 'speech', 'style'}."""
        return batch["motion"], batch["speech"], self.select_style(batch["style"])

    def train_dataloader(self) -> DataLoader:
        sampler = StepBatchSampler(
            self.config.batch_size, self.micro_batch, self.start_step, self.global_rank, self.trainer.world_size
        )
        return DataLoader(
            EpochIndexed(self.train_windows),
            batch_sampler=sampler,
            num_workers=self.config.num_workers,
            pin_memory=self.device.type == "cuda",
            persistent_workers=self.config.num_workers > 0,
        )

    def training_step(self, batch, batch_idx):
        seed = step_seed(self.config.seed, self.global_step, self.global_rank, micro=batch_idx % self.accumulate)
        generator = torch.Generator(device=self.device).manual_seed(seed)
        ll = self.model.log_likelihood(*self.inputs(batch), dropout=True, generator=generator)
        nll_frame = -ll.mean()
        loss = nll_frame / self.model.config.pose_dim
        if self.trainer.strategy.reduce_boolean_decision(not bool(torch.isfinite(loss)), all=False):
            raise TrainingDiverged(
                f"training diverged at step {self.global_step}: the loss is {loss.item()} (NaN or infinite). "
                "The last checkpoint in the run folder is intact: lower `lr`, tighten `grad_clip_norm`, "
                "and restart or `resume` from it"
            )
        self.log("loss", loss, prog_bar=True)
        self.log("train/nll_frame", nll_frame)
        self.log("lr", self.trainer.optimizers[0].param_groups[0]["lr"])
        return loss

    def configure_gradient_clipping(self, optimizer, gradient_clip_val=None, gradient_clip_algorithm=None):
        """Clip each gradient entry to +-grad_clip_value, then the total norm to grad_clip_norm;
        a non-finite gradient stops training."""
        params = [p for p in self.model.parameters() if p.grad is not None]
        if self.config.grad_clip_value > 0:
            torch.nn.utils.clip_grad_value_(params, self.config.grad_clip_value)
        norm = torch.nn.utils.clip_grad_norm_(params, self.config.grad_clip_norm or float("inf"))
        if not torch.isfinite(norm):
            raise TrainingDiverged(
                f"training diverged at step {self.global_step}: a gradient is NaN or infinite. The last "
                "checkpoint in the run folder is intact: lower `lr` and restart or `resume` from it"
            )
        self.log("train/grad_norm", norm)

    def configure_optimizers(self):
        optimizer = torch.optim.AdamW(self.model.parameters(), lr=self.config.lr, weight_decay=self.config.weight_decay)
        scheduler = noam_scheduler(optimizer, self.config.warmup_steps, self.config.lr, self.config.lr_floor)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
