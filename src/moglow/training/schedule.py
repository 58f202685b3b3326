"""The Noam learning-rate schedule: linear warm-up to the peak, then 1/sqrt(step), with a floor."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class NoamFactor:
    """Multiplier of the peak learning rate after `step` optimiser steps (0-based).

    Rises linearly to 1 at step warmup_steps, then decays as sqrt(warmup_steps / step), never
    below floor_ratio (= floor learning rate / peak; the warm-up itself starts near 0). A callable object rather than a closure,
    so LambdaLR's state_dict holds its two numbers (plain values, weights_only-loadable).
    """

    warmup_steps: int
    floor_ratio: float

    def __call__(self, step: int) -> float:
        s = step + 1
        w = max(self.warmup_steps, 1)
        if s < w:
            return s / w
        return max(math.sqrt(w / s), self.floor_ratio)


def noam_scheduler(
    optimizer: torch.optim.Optimizer, warmup_steps: int, peak_lr: float, floor_lr: float
) -> torch.optim.lr_scheduler.LambdaLR:
    """LambdaLR over `optimizer`, stepped once per optimiser step; sets its base rate to peak_lr."""
    for group in optimizer.param_groups:
        group["lr"] = peak_lr
    return torch.optim.lr_scheduler.LambdaLR(optimizer, NoamFactor(warmup_steps, floor_lr / peak_lr))
