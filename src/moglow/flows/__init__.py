"""Generic normalising-flow layers (torch only): every transform maps

    forward(x, cond=None, state=None) -> (y, logdet, state)
    reverse(y, cond=None, state=None) -> (x, logdet, state)

with x (B, T, D), cond (B, T, C) or None, logdet (B, T) per frame (the reverse one is minus the
forward one) and state a tuple of tensors (nested per step in a stack) or None for a fresh
start. Recurrent state is passed in and returned, never kept on a module.

A model is FlowStack + a prior: log p(x) = prior.log_prob(z) + logdet with (z, logdet, _) =
stack(x, cond). Call `data_init(stack, x, cond)` once on a first batch before training, and
sample frame by frame through `StackFrames(stack)` (inside `cached_weights(stack)`), or faster
through `FrameFlow(stack)`, which share one interface (`frames.py`, `inference.py`).
"""

from moglow.flows.actnorm import ActNorm, data_init
from moglow.flows.conditioners import CONDITIONERS, GRUConditioner, LSTMConditioner, MLPConditioner
from moglow.flows.coupling import AffineCoupling, coupling_scale
from moglow.flows.frames import StackFrames, sequence_forward
from moglow.flows.inference import FrameFlow
from moglow.flows.linear import (
    InvertibleLinear,
    InvertibleLinearLU,
    cached_weights,
    random_orthogonal,
)
from moglow.flows.priors import GaussianPrior, StudentTPrior
from moglow.flows.stack import LINEARS, FlowStack, FlowStep, Identity

__all__ = [
    "CONDITIONERS",
    "LINEARS",
    "ActNorm",
    "AffineCoupling",
    "FlowStack",
    "FlowStep",
    "FrameFlow",
    "GRUConditioner",
    "GaussianPrior",
    "Identity",
    "InvertibleLinear",
    "InvertibleLinearLU",
    "LSTMConditioner",
    "MLPConditioner",
    "StackFrames",
    "StudentTPrior",
    "cached_weights",
    "coupling_scale",
    "data_init",
    "random_orthogonal",
    "sequence_forward",
]
