"""Training the baselines (--model lstm|cvae|arp) with MoGlow's machinery: the same batches,
schedule, clipping, checkpoints, resume and early stopping; the loss and the validation
figures are the baseline's (held-out MSE per channel, and for cvae the ELBO per frame)."""

from __future__ import annotations

from dataclasses import replace

import torch
from torch.utils.data import DataLoader, Subset

from moglow.errors import ConfigError
from moglow.model.baselines import BaselineConfig, build_baseline
from moglow.training.callbacks import RunMonitor
from moglow.training.config import TrainConfig
from moglow.training.module import MoGlowModule, TrainingDiverged, step_seed

# metrics.csv of a baseline run (train/ values are the loss terms of the model's objective)
COLUMNS = (
    "step",
    "loss",
    "train/mse",
    "train/kl",
    "train/dae_mse",
    "train/code_mse",
    "train/grad_norm",
    "lr",
    "val/mse",
    "val/elbo_frame",
    "val/dae_mse",
)
SCORE = "mse"  # the validation figure that picks best.pt and counts for early stopping


def check_baseline_run(config: TrainConfig, root_control: bool) -> None:
    """ConfigError for what a baseline run cannot take: style channels, a given root."""
    if config.style:
        raise ConfigError(
            f"`style={','.join(config.style)}`: the {config.model} baseline takes speech only (the paper's "
            "baselines have no style input); omit `style`, or train MoGlow (`model=moglow`) for style control"
        )
    if root_control or config.root_control:
        raise ConfigError(
            f"`root_control=True`: the {config.model} baseline cannot follow a given root path; omit "
            "`root_control` (on a full-body corpus it predicts the root motion with the body)"
        )


def resolved(config: TrainConfig) -> TrainConfig:
    """`config` with arp's dae_steps fixed (0: a third of max_steps), as the run saves it."""
    if config.model == "arp" and config.dae_steps == 0:
        return replace(config, dae_steps=max(1, config.max_steps // 3))
    return config


def new_baseline(config: TrainConfig, model_config: BaselineConfig, speech_mean, speech_std):
    """The run's baseline network, initialised from config.seed, with the corpus's speech statistics."""
    model = build_baseline(model_config, config.seed, dae_steps=config.dae_steps)
    model.set_normalisation(speech_mean, speech_std)
    return model


class BaselineModule(MoGlowModule):
    """MoGlowModule with the baseline's objective as the loss."""

    def training_step(self, batch, batch_idx):
        seed = step_seed(self.config.seed, self.global_step, self.global_rank, micro=batch_idx % self.accumulate)
        generator = torch.Generator(device=self.device).manual_seed(seed)
        loss, logs = self.model.objective(batch["motion"], batch["speech"], self.global_step, generator)
        if self.trainer.strategy.reduce_boolean_decision(not bool(torch.isfinite(loss)), all=False):
            raise TrainingDiverged(
                f"training diverged at step {self.global_step}: the loss is {loss.item()} (NaN or infinite). "
                "The last checkpoint in the run folder is intact: lower `lr`, and restart or `resume` from it"
            )
        self.log("loss", loss, prog_bar=True)
        for name, value in logs.items():
            self.log(f"train/{name}", value)
        self.log("lr", self.trainer.optimizers[0].param_groups[0]["lr"])
        return loss


class BaselineMonitor(RunMonitor):
    """RunMonitor validating a baseline: mean held-out MSE per channel (best.pt: the lowest),
    cvae's ELBO per frame, arp's DAE reconstruction MSE. arp's validations during the DAE phase
    are logged but do not count for best.pt or early stopping."""

    score_key, score_name = SCORE, "MSE"

    def counts(self, pl_module, step: int) -> bool:
        return pl_module.model.scores(step)

    def dev_features(self, model, speech, style, truth, seed: int) -> torch.Tensor:
        """The whole-sequence prediction (T, Dm), as `moglow synthesize` makes it (no style, no root)."""
        return model.sample(speech[None], generator=torch.Generator(device=speech.device).manual_seed(seed))[0]

    @torch.no_grad()
    def validate(self, trainer, pl_module) -> dict:
        model = pl_module.model
        shard = Subset(self.val_windows, range(trainer.global_rank, len(self.val_windows), trainer.world_size))
        generator = torch.Generator(device=pl_module.device).manual_seed(step_seed(pl_module.config.seed, 0, stream=2))
        totals: dict[str, torch.Tensor] = {}
        was_training = model.training
        model.eval()
        with trainer.precision_plugin.forward_context():
            for batch in DataLoader(shard, batch_size=pl_module.config.batch_size):
                batch = {k: v.to(pl_module.device) for k, v in batch.items()}
                for name, (total, count) in model.evaluate(batch["motion"], batch["speech"], generator).items():
                    pair = torch.stack([total.double(), torch.tensor(float(count), device=pl_module.device).double()])
                    totals[name] = totals.get(name, 0) + pair
        model.train(was_training)
        reduced = {name: trainer.strategy.reduce(pair, reduce_op="sum") for name, pair in totals.items()}
        return {name: float(pair[0] / pair[1]) for name, pair in reduced.items()}
