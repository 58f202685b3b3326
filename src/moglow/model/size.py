"""How big a MoGlow is before it is built: a lower bound on its parameters from the config alone.

Building a model allocates its weights at once, so sizes that cannot fit (a `--set hidden=10000000`,
a crafted checkpoint with `conditioner_layers=1000000`) are refused from these counts first: in
training against this machine's memory, in a checkpoint against the weights the file holds.
"""

from __future__ import annotations

from moglow.model.config import MoGlowConfig

TRAIN_BYTES_PER_PARAMETER = 16  # float32 weights, gradients and Adam's two moments
MAX_LAYERS = 10_000  # num_steps x conditioner_layers conditioner layers (the paper's: 16 x 2); each is built in Python


def min_parameters(config: MoGlowConfig) -> int:
    """A lower bound on the parameters of MoGlow(config): per flow step, a conditioner whose
    first layer maps its inputs (half the pose plus the control) to `hidden` channels, whose
    other conditioner_layers - 1 layers map `hidden` to `hidden`, and, if recurrent, whose every layer
    maps its state (`hidden`) too (LSTM, GRU and MLP hold at least that: 4x, 3x and 1x)."""
    inputs = config.pose_dim // 2 + config.control_dim
    square = config.conditioner_layers - (config.conditioner == "mlp")  # hidden x hidden matrices per step
    per_step = config.hidden * inputs + square * config.hidden**2
    return config.num_steps * per_step


def sizes(config: MoGlowConfig) -> str:
    """The size fields of `config` as text: 'num_steps=8, hidden=256, conditioner_layers=1'."""
    return f"num_steps={config.num_steps}, hidden={config.hidden}, conditioner_layers={config.conditioner_layers}"
