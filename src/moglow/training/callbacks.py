"""Run monitoring: validation NLL, checkpoints (best, last, resume state) and development samples.

Everything happens in `on_train_batch_end`, in a fixed order (validate, then checkpoint), so a
resumed run repeats exactly what an uninterrupted one does. Validation runs on every rank over
its share of the fixed validation windows; files are written by rank 0 only.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import lightning.pytorch as pl
import torch
from lightning.pytorch.callbacks import TQDMProgressBar
from torch.utils.data import DataLoader, Subset

from moglow.formats.checkpoint import save_checkpoint
from moglow.formats.layout import BEST, LAST, RESUME, SAMPLES, dev_sample_name
from moglow.motion.bvh import write_bvh
from moglow.synthesis.rollout import sample, start_pose
from moglow.training.csvlog import COLUMNS, RunCSVLogger
from moglow.training.module import MoGlowModule, step_seed
from moglow.training.motion_check import Validation


class RunMonitor(pl.Callback):
    """Validates every `val_every` steps and at the end, keeps best.pt (lowest validation NLL),
    writes last.pt and resume.pt every `checkpoint_every` steps and at the end, and BVH
    development samples after each validation. Stops early once `patience` validations in a
    row (config.patience, 0: never) have not improved on the best.

    payload: the JSON-able checkpoint companions (pipeline, speech_config, style, train_config);
    val_windows: dataset of fixed validation windows; dev_inputs: [(name, speech (T, Da),
    style (T, S_corpus), motion (T, Dm))] numpy arrays for the development samples (the motion
    gives an FB-C model its root); pipeline: the MotionPipeline; motion_check: a
    `motion_check.MotionCheck` (select_by=motion: best.pt is the best `Validation`, the
    validation NLL and the sampled motion together) or None (the lowest NLL). Subclasses (the baselines')
    change `validate`, the figure that picks the best (`score_key`, named `score_name`) and which
    validations count (`counts`).
    """

    score_key, score_name = "nll_frame", "NLL"

    def __init__(self, run_dir: Path, payload: dict, val_windows, dev_inputs: list, pipeline, motion_check=None):
        self.run_dir = Path(run_dir)
        self.motion_check = motion_check
        if motion_check is not None:
            self.score_name = "NLL (of checkpoints whose samples pass the motion check)"
        self.best_motion: dict | None = None  # the best validation's `Validation.figures()` (select_by=motion)
        self.payload = payload
        self.val_windows = val_windows
        self.dev_inputs = dev_inputs
        self.pipeline = pipeline
        self.best_nll = math.inf
        self.best_step = -1
        self.stale = 0  # validations since the best
        self.last_metrics: dict = {}
        self.saved_step: int | None = None  # the step resume.pt holds
        self.pending_row: dict = {}  # the training log row of resume.pt's step (RunCSVLogger.restore)

    def on_train_start(self, trainer, pl_module) -> None:
        if (self.run_dir / RESUME).exists():  # a resumed run
            self.saved_step = trainer.global_step
            if self.stale < 0:
                self.stale = (trainer.global_step - self.best_step) // pl_module.config.val_every
            for logger in trainer.loggers:
                if isinstance(logger, RunCSVLogger):
                    logger.restore(self.pending_row)

    def on_exception(self, trainer, pl_module, exception: BaseException) -> None:
        if trainer.is_global_zero and self.saved_step is not None:
            print(
                f"\ntraining stopped at step {trainer.global_step}; {self.run_dir / RESUME} holds step "
                f"{self.saved_step}: continue with `moglow train CORPUS --out {self.run_dir} --resume`",
                file=sys.stderr,
            )

    def state_dict(self) -> dict:
        return {
            "best_nll": self.best_nll,
            "best_step": self.best_step,
            "best_motion": self.best_motion,
            "stale": self.stale,
            "last_metrics": self.last_metrics,
            "pending_row": self.pending_row,
        }

    def load_state_dict(self, state: dict) -> None:
        self.best_nll, self.best_step = float(state["best_nll"]), int(state["best_step"])
        self.best_motion = state.get("best_motion")
        self.last_metrics = dict(state["last_metrics"])
        self.stale = int(state.get("stale", -1))  # -1: a resume.pt saved before the count (on_train_start)
        self.pending_row = dict(state.get("pending_row", {}))

    def on_train_batch_end(self, trainer, pl_module: MoGlowModule, outputs, batch, batch_idx):
        if (batch_idx + 1) % pl_module.accumulate:
            return  # a micro-batch: the optimiser has not stepped yet
        config, step = pl_module.config, trainer.global_step
        final = step >= trainer.max_steps
        if step % config.val_every == 0 or final:
            self.last_metrics = self.validate(trainer, pl_module)
            validation = self.check_motion(pl_module)
            for logger in trainer.loggers:  # once, at this step (self.log would repeat it on later rows)
                logger.log_metrics({f"val/{k}": v for k, v in self.last_metrics.items()}, step=step - 1)
            counts = self.counts(pl_module, step)
            self.stale += counts
            if counts and self.improves(validation):
                self.best_nll, self.best_step, self.stale = self.last_metrics[self.score_key], step, 0
                if validation is not None:
                    self.best_motion = validation.figures()
                self._save(trainer, pl_module, BEST)
            if config.dev_samples and trainer.is_global_zero:
                self.write_samples(pl_module, step)
            if config.patience and self.stale >= config.patience and not final:
                final = trainer.should_stop = True  # every rank decides alike: the NLL is reduced
                if trainer.is_global_zero:
                    print(
                        f"\nstopping early at step {step}: the validation {self.score_name} has not improved since step "
                        f"{self.best_step} ({self.stale} validation{'s' * (self.stale != 1)}); to train longer, "
                        f"`moglow train CORPUS --out {self.run_dir} --resume --set patience=0` (or a larger "
                        "patience)",
                        file=sys.stderr,
                    )
        if step % config.checkpoint_every == 0 or final:
            self._save(trainer, pl_module, LAST)
            self.pending_row = _train_row(trainer)
            trainer.save_checkpoint(self.run_dir / RESUME, weights_only=False)
            self.saved_step = step

    def check_motion(self, pl_module) -> Validation | None:
        """The free-running check of this validation (None without a motion_check); adds its
        figures to last_metrics."""
        if self.motion_check is None:
            return None
        model = pl_module.model
        was_training = model.training
        model.eval()
        validation = self.motion_check.score(model, self.last_metrics[self.score_key])
        model.train(was_training)
        self.last_metrics |= {f"motion_{k}": float(v) for k, v in validation.figures().items()}
        return validation

    def improves(self, validation: Validation | None) -> bool:
        """Whether this validation beats the best so far: a lower score, or by `Validation.better_than`."""
        if validation is None:
            return self.last_metrics[self.score_key] < self.best_nll
        best = None if self.best_motion is None else Validation(self.best_nll, **self.best_motion)
        return validation.better_than(best)

    def counts(self, pl_module, step: int) -> bool:
        """Whether the validation after `step` steps counts for best.pt and early stopping."""
        return True

    def _save(self, trainer, pl_module: MoGlowModule, name: str) -> None:
        if trainer.is_global_zero:
            metrics = {f"val_{k}": v for k, v in self.last_metrics.items()}
            save_checkpoint(
                self.run_dir / name, pl_module.model, step=trainer.global_step, metrics=metrics, **self.payload
            )

    @torch.no_grad()
    def validate(self, trainer, pl_module: MoGlowModule) -> dict:
        """Mean validation NLL without data dropout: {'nll_frame', 'nll_dim'} in nats."""
        model = pl_module.model
        shard = Subset(self.val_windows, range(trainer.global_rank, len(self.val_windows), trainer.world_size))
        totals = torch.zeros(2, dtype=torch.float64, device=pl_module.device)
        was_training = model.training
        model.eval()
        with trainer.precision_plugin.forward_context():
            for batch in DataLoader(shard, batch_size=pl_module.config.batch_size):
                batch = {k: v.to(pl_module.device) for k, v in batch.items()}
                ll = model.log_likelihood(*pl_module.inputs(batch))
                totals += torch.stack([-ll.sum().double(), torch.tensor(ll.numel(), device=ll.device).double()])
        model.train(was_training)
        totals = trainer.strategy.reduce(totals, reduce_op="sum")
        nll = float(totals[0] / totals[1])
        return {"nll_frame": nll, "nll_dim": nll / model.config.pose_dim}

    @torch.no_grad()
    def write_samples(self, pl_module: MoGlowModule, step: int) -> None:
        """One BVH per development input, each with its own fixed seed (so steps compare),
        sampled as `moglow synthesize` samples (the same rollout, start pose and noise)."""
        folder = self.run_dir / SAMPLES
        folder.mkdir(exist_ok=True)
        model, device = pl_module.model, pl_module.device
        was_training = model.training
        model.eval()
        for k, (name, speech, style, truth) in enumerate(self.dev_inputs):
            style_t = pl_module.select_style(torch.from_numpy(style).to(device))
            style_t = style_t if style_t is not None else torch.zeros(len(speech), 0, device=device)
            seed = dev_sample_seed(pl_module.config.seed, k)
            features = self.dev_features(
                model, torch.from_numpy(speech).to(device), style_t, torch.from_numpy(truth).to(device), seed
            )
            write_bvh(self.pipeline.inverse(features.float().cpu().numpy()), folder / dev_sample_name(step, name))
        model.train(was_training)

    def dev_features(self, model, speech, style, truth, seed: int) -> torch.Tensor:
        """Motion features (T, Dm) of one development sample, as `moglow synthesize` samples:
        raw speech (T, Da), style (T, S), the true motion (T, Dm) (an FB-C model's root)."""
        given = model.split(truth)[0] if model.config.given_dim else None
        start = torch.from_numpy(start_pose(self.pipeline)).to(speech.device)
        return sample(model, speech, style, start, [seed], given)[0]


def dev_sample_seed(seed: int, k: int) -> int:
    """The seed of development sample k of a run with `seed` (the same at every step)."""
    return step_seed(seed, k, stream=1)


def _train_row(trainer) -> dict:
    """The training values Lightning logs for this step once the batch hooks are done (empty if
    this step logs none), with the log's 0-based step."""
    connector = trainer._logger_connector  # Lightning logs a step's row after on_train_batch_end
    if not connector.should_update_logs:
        return {}
    logged = {k: float(v) for k, v in connector.metrics["log"].items() if k in COLUMNS}
    return {"step": trainer.global_step - 1, **logged} if logged else {}


class StepProgressBar(TQDMProgressBar):
    """Lightning's tqdm bar counting optimiser steps out of max_steps (the training loader is
    endless), showing the loss; tqdm's rate is steps per second."""

    def get_metrics(self, trainer, pl_module):
        metrics = super().get_metrics(trainer, pl_module)
        metrics.pop("v_num", None)
        return metrics

    @property
    def train_description(self) -> str:
        return "train"

    def on_train_epoch_start(self, trainer, *_):  # one bar for the whole run, not one per epoch
        self.train_progress_bar.reset(total=trainer.max_steps)
        self.train_progress_bar.n = trainer.global_step

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if (batch_idx + 1) % pl_module.accumulate:
            return
        bar = self.train_progress_bar
        bar.n = trainer.global_step
        if trainer.global_step % self.refresh_rate == 0 or trainer.global_step >= trainer.max_steps:
            bar.set_postfix(self.get_metrics(trainer, pl_module), refresh=False)
            bar.refresh()
