"""Frame-by-frame use of a flow stack with a grouped control: the interface that
`FrameFlow` (the fast one) and `StackFrames` (the reference: FlowStack itself) share.

An autoregressive sampler meets its control in groups: some channels are known long before
the frame (a speech window), others only at the frame (the past poses). Both classes take the
groups (indices into the control's C channels, each channel once) at construction and offer

    begin(batch, device) -> state
    project(values (n, len(groups[g])), g, add=None) -> the group's share of the control, plus add
    reverse(y (B, D), control, state) -> (x (B, D), logdet (B,), state)
    forward(x (B, D), control, state) -> (y (B, D), logdet (B,), state)

where `control` is the sum over the groups of `project` (in any nesting). `sequence_forward`
runs either over the frames of a sequence: the density of a whole window frame by frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from moglow.flows.stack import FlowStack


def check_groups(groups: Sequence[Sequence[int]] | None, channels: int) -> list[list[int]]:
    """The groups as lists (None: one group of all channels, none if there are none);
    ValueError unless they hold each of `channels` channels exactly once."""
    groups = ([range(channels)] if channels else []) if groups is None else groups
    groups = [list(map(int, g)) for g in groups]
    if sorted(c for g in groups for c in g) != list(range(channels)):
        raise ValueError(f"groups must hold each of the {channels} control channels exactly once")
    return groups


class StackFrames(nn.Module):
    """A FlowStack used one frame at a time through the grouped interface (see the module doc):
    `project` places a group's values at its channels of the control (n, C), and `reverse` and
    `forward` run the stack on that one frame. The reference that `FrameFlow` is held to; its
    state is the stack's."""

    def __init__(self, stack: FlowStack, groups: Sequence[Sequence[int]] | None = None):
        super().__init__()
        self.stack = stack
        self.groups = check_groups(groups, stack.cond_dim)

    def begin(self, batch_size: int, device: torch.device | str = "cpu") -> None:
        """The state before the first frame: None (the stack starts from zeros)."""
        return None

    def project(self, values: torch.Tensor, group: int = 0, add: torch.Tensor | None = None) -> torch.Tensor:
        """The control (n, C) holding `values` (n, len(groups[group])) at the group's channels
        and zeros elsewhere, plus `add` (n or 1, C) if given."""
        placed = values.new_zeros(*values.shape[:-1], self.stack.cond_dim)
        placed[..., self.groups[group]] = values
        return placed if add is None else placed + add

    def _frame(self, method, v, control, state):
        control = None if control is None else control.expand(v.shape[0], -1)[:, None]
        out, logdet, state = method(v[:, None], control, state)
        return out[:, 0], logdet[:, 0], state

    def reverse(self, y: torch.Tensor, control: torch.Tensor | None, state=None):
        """x (B, D) of one frame y (B, D) given its control (B or 1, C); (x, logdet (B,), state)."""
        return self._frame(self.stack.reverse, y, control, state)

    def forward(self, x: torch.Tensor, control: torch.Tensor | None, state=None):
        """y (B, D) of one frame x (B, D) (the density direction), as `reverse`."""
        return self._frame(self.stack.forward, x, control, state)


def sequence_forward(frames, x: torch.Tensor, values: Sequence[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """(y (B, N, D), logdet (B, N)) of x (B, N, D) through `frames` (a FrameFlow or
    StackFrames) frame by frame from a fresh state, values[g] (B, N, len(groups[g])) the
    control's groups: equals the stack's forward over the sequence (up to float rounding)."""
    state = frames.begin(x.shape[0], x.device)
    ys, logdets = [], []
    for i in range(x.shape[1]):
        control = None
        for g, v in enumerate(values):
            control = frames.project(v[:, i], g, control)
        y, logdet, state = frames.forward(x[:, i], control, state)
        ys.append(y)
        logdets.append(logdet)
    return torch.stack(ys, dim=1), torch.stack(logdets, dim=1)
