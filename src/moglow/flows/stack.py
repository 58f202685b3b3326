"""Glow flow steps (ActNorm -> invertible linear -> affine coupling) and stacks of them."""

from __future__ import annotations

import torch
from torch import nn

from moglow.flows._rng import Seed, as_generator
from moglow.flows.actnorm import ActNorm
from moglow.flows.conditioners import CONDITIONERS
from moglow.flows.coupling import AffineCoupling
from moglow.flows.linear import InvertibleLinear, InvertibleLinearLU

LINEARS: dict[str, type[nn.Module]] = {"lu": InvertibleLinearLU, "plain": InvertibleLinear}


def _choice(table: dict, name: str, what: str):
    if name not in table:
        raise ValueError(f"unknown {what} {name!r}: choose one of {', '.join(table)}")
    return table[name]


class FlowStep(nn.Module):
    """ActNorm(dim) -> invertible linear (`linear`: "lu" or "plain") -> AffineCoupling(dim,
    cond_dim, conditioner). The state is the conditioner's; logdet (B, T) sums the three."""

    def __init__(self, dim: int, cond_dim: int, conditioner: nn.Module, linear: str = "lu", generator: Seed = None):
        super().__init__()
        self.actnorm = ActNorm(dim)
        self.linear = _choice(LINEARS, linear, "linear")(dim, as_generator(generator))
        self.coupling = AffineCoupling(dim, cond_dim, conditioner)

    def forward(self, x, cond=None, state=None):
        x, logdet_norm, _ = self.actnorm(x)
        x, logdet_linear, _ = self.linear(x)
        x, logdet_coupling, state = self.coupling(x, cond, state)
        return x, logdet_norm + logdet_linear + logdet_coupling, state

    def reverse(self, y, cond=None, state=None):
        y, logdet_coupling, state = self.coupling.reverse(y, cond, state)
        y, logdet_linear, _ = self.linear.reverse(y)
        y, logdet_norm, _ = self.actnorm.reverse(y)
        return y, logdet_coupling + logdet_linear + logdet_norm, state


class Identity(nn.Module):
    """The identity transform (logdet 0), where a flow has no transform in a place: x (B, T, D)."""

    def forward(self, x, cond=None, state=None):
        return x, x.new_zeros(x.shape[:-1]), state

    def reverse(self, y, cond=None, state=None):
        return y, y.new_zeros(y.shape[:-1]), state


class FlowStack(nn.Module):
    """`num_steps` FlowSteps on x (B, T, dim) with control cond (B, T, cond_dim) or None.

    conditioner: "lstm", "gru" or "mlp" (see `moglow.flows.conditioners`), each of `layers`
    layers of width `hidden`; linear: "lu" or "plain". All random initial weights are drawn
    with `generator` (a seed or a torch.Generator). state: a tuple of the steps' states, or None
    for a fresh start; reverse runs the steps backwards and returns the states in step order.
    For frame-by-frame sampling, run inside `cached_weights(stack)`.
    """

    def __init__(
        self,
        dim: int,
        cond_dim: int,
        num_steps: int,
        conditioner: str = "lstm",
        hidden: int = 512,
        layers: int = 2,
        linear: str = "lu",
        generator: Seed = None,
    ):
        super().__init__()
        self.dim, self.cond_dim = dim, cond_dim
        conditioner_class = _choice(CONDITIONERS, conditioner, "conditioner")
        in_features, out_features = AffineCoupling.conditioner_features(dim, cond_dim)
        generator = as_generator(generator)
        self.steps = nn.ModuleList(
            FlowStep(
                dim,
                cond_dim,
                conditioner_class(in_features, out_features, hidden, layers, generator),
                linear,
                generator,
            )
            for _ in range(num_steps)
        )

    def _states(self, state) -> list:
        if state is None:
            return [None] * len(self.steps)
        if len(state) != len(self.steps):
            raise ValueError(f"state holds {len(state)} step states; the stack has {len(self.steps)} steps")
        return list(state)

    def forward(self, x, cond=None, state=None):
        states = self._states(state)
        logdet = torch.zeros(x.shape[:-1], dtype=x.dtype, device=x.device)
        for k, step in enumerate(self.steps):
            x, step_logdet, states[k] = step(x, cond, states[k])
            logdet = logdet + step_logdet
        return x, logdet, tuple(states)

    def reverse(self, y, cond=None, state=None):
        states = self._states(state)
        logdet = torch.zeros(y.shape[:-1], dtype=y.dtype, device=y.device)
        for k in reversed(range(len(self.steps))):
            y, step_logdet, states[k] = self.steps[k].reverse(y, cond, states[k])
            logdet = logdet + step_logdet
        return y, logdet, tuple(states)
