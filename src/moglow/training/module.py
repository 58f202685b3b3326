"""The LightningModule: teacher-forced NLL, Adam(W) + Noam, two-stage gradient clipping.

Randomness is a function of the item: optimiser step s on rank r of W trains on the global
items (s * W + r) * B .. + B - 1 (`StepBatchSampler`), each a window that depends only on
(seed, item), and the data-dropout masks of item g are drawn from a generator seeded by
(seed, g) (`item_seed`). So the training is the same however a step's items are split into
micro-batches (whose gradients Lightning accumulates) and processes: W processes with batch B
follow one with batch W * B. Nothing random lives in global RNG state, so resuming from step s
continues exactly.
"""

from __future__ import annotations

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from moglow.errors import MoglowError
from moglow.model.moglow import MoGlow
from moglow.training.config import TrainConfig
from moglow.training.schedule import noam_scheduler


class TrainingDiverged(MoglowError):
    """The loss or the gradients became NaN or infinite."""


def step_seed(seed: int, step: int, rank: int = 0, micro: int = 0, stream: int = 0) -> int:
    """A 63-bit seed mixed from non-negative (seed, step, rank, micro-batch) for random `stream`
    (0: baselines' training noise, 1: development samples, 2: baselines' validation, 3: `item_seed`)."""
    entropy = [stream, seed, step, rank, micro]
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint64)[0] >> np.uint64(1))


def item_seed(seed: int, item: int) -> int:
    """The seed of global training item `item`'s data-dropout masks in a run with `seed`."""
    return step_seed(seed, item, stream=3)


class EpochIndexed(Dataset):
    """Item g of a WindowDataset-like `windows` (with set_epoch) read as item g % n of epoch g // n,
    with its global index g under 'item'."""

    def __init__(self, windows):
        self.windows = windows

    def __getitem__(self, g: int):
        epoch, i = divmod(int(g), len(self.windows))
        self.windows.set_epoch(epoch)
        return {**self.windows[i], "item": g}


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
        if not config.train_dynamics:  # here, before Lightning wraps the module in DDP: DDP's reducer
            self.model.dynamics.requires_grad_(False)  # waits for every parameter that requires grad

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
        generators = [
            torch.Generator(device=self.device).manual_seed(item_seed(self.config.seed, int(g))) for g in batch["item"]
        ]
        ll = self.model.log_likelihood(*self.inputs(batch), dropout=True, generator=generators)
        nll_frame = -ll.mean()
        loss = nll_frame / self.model.config.pose_dim
        if self.trainer.strategy.reduce_boolean_decision(not bool(torch.isfinite(loss)), all=False):
            raise TrainingDiverged(
                f"training diverged at step {self.global_step}: the loss is {loss.item()} (NaN or infinite). "
                "The last checkpoint in the run folder is intact: lower `lr`, tighten `grad_clip_norm`, "
                "and restart or `resume` from it"
            )
        self.log_step_mean(batch_idx, nll_frame.detach())
        return loss

    def log_step_mean(self, batch_idx: int, nll_frame: torch.Tensor) -> None:
        """Log the optimiser step's training NLL per frame (and per channel as 'loss') once its
        last micro-batch is done: the mean over its micro-batches and ranks, the whole batch's."""
        first, last = batch_idx % self.accumulate == 0, (batch_idx + 1) % self.accumulate == 0
        self.step_nll = nll_frame if first else self.step_nll + nll_frame
        if last:
            nll = self.step_nll / self.accumulate
            self.log("loss", nll / self.model.config.pose_dim, prog_bar=True, sync_dist=True)
            self.log("train/nll_frame", nll, sync_dist=True)
            self.log("lr", self.trainer.optimizers[0].param_groups[0]["lr"])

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
        trained = [p for p in self.model.parameters() if p.requires_grad]  # less the frozen dynamics
        optimizer = torch.optim.AdamW(trained, lr=self.config.lr, weight_decay=self.config.weight_decay)
        scheduler = noam_scheduler(optimizer, self.config.warmup_steps, self.config.lr, self.config.lr_floor)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
