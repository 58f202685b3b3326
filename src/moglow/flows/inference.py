"""Fast single-frame inference with a FlowStack, for autoregressive sampling.

`FrameFlow(stack)` computes the same function as `stack.forward` / `stack.reverse` on one
frame at a time with the state carried, rearranged so that a frame reads fewer weights and
runs fewer operations (at small batch a frame's cost is reading the weights and dispatching
the operations between them):
- each step's ActNorm and invertible linear map are folded into one affine map per direction;
- each recurrent layer's input and hidden products use one fused matrix, stored transposed
  ((in, out) contiguous: MKL's fastest layout for products with few rows);
- the control's share of every step's first conditioner layer is one product for all K steps
  (`project`), per group of control channels chosen at construction: a group known in advance
  (a speech window, say) can be projected for many frames in one product, the rest per frame;
- an LSTM cell takes one sigmoid over its 4H gates and no tanh (on this CPU tanh costs 3x a
  sigmoid): tanh(x) = 2 sigmoid(2x) - 1, the cell-candidate rows of its weights doubled (exact
  in binary floating point) and the cell state held as -2c; the coupling's +2 before its
  sigmoid is in the output layer's bias;
- the loop over the steps runs on plain tensors captured at construction, compiled by
  TorchScript where this torch has it (`frame_loop.py`).
Conditioners: any with the frame interface of `moglow.flows.conditioners` (`cell` "lstm", "gru"
or "mlp", `layers()`, `first_layer()`, `output_layer()`), which FrameFlow reads and nothing
else; any other raises TypeError.
The weights are a snapshot taken at construction: build a new FrameFlow after training more.

quantize=True converts every matrix product of the conditioners and projections to int8 with
dynamic activation quantisation (torch's `quantized::linear_dynamic`, fbgemm, CPU only): each
weight is quantised as `torch.ao.quantization.quantize_dynamic` does (per tensor, symmetric),
then held per output row so that the doubled LSTM rows are the same integers at twice the
scale. The conditioners' small output layers and the folded affine maps stay float32.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import torch
from torch import nn
from torch.ao.quantization.qconfig import default_dynamic_qconfig

from moglow.flows.coupling import scale_constants
from moglow.flows.frame_loop import FrameLoop, frame_loop
from moglow.flows.frames import check_groups
from moglow.flows.stack import FlowStack

STATE_PARTS = {"lstm": 2, "gru": 1, "mlp": 0}  # (h, -2c), (h,), stateless


def _int8(weight: torch.Tensor, bias: torch.Tensor | None, rows: torch.Tensor | None):
    """fbgemm's packed int8 weight: quantised per tensor as quantize_dynamic does, held per row
    with row r's scale times rows[r] (None: per tensor)."""
    with warnings.catch_warnings():
        # torch >= 2.10 flags torch.ao.quantization as deprecated (for torchao) but ships it
        warnings.filterwarnings("ignore", message=r".*(torch\.ao\.quantization|quantize_per_tensor|quantized tensor)")
        observer = default_dynamic_qconfig.weight()
        observer(weight.float())
        scale, zero_point = observer.calculate_qparams()
        quantized = torch.quantize_per_tensor(weight.float(), float(scale), int(zero_point), torch.qint8)
        if rows is not None:
            scales = float(scale) * rows.double()
            zeros = torch.zeros(len(rows), dtype=torch.long)
            quantized = torch._make_per_channel_quantized_tensor(quantized.int_repr(), scales, zeros, 0)
        return torch.ops.quantized.linear_prepack(quantized, None if bias is None else bias.float())


def _add_product(loop: FrameLoop, weight, bias=None, rows=None) -> int:
    """Append x @ weight.T (+ bias) for a (out, in) `weight` with its rows (and bias) scaled by
    `rows` (out,) (None: by 1) to `loop`, float or int8 as the loop is; returns its number."""
    weight, bias = weight.detach(), None if bias is None else bias.detach()
    if rows is not None and bias is not None:
        bias = bias * rows
    if loop.quantized:
        return loop.add_product(None, None, _int8(weight, bias, rows))
    weight_t = (weight if rows is None else weight * rows[:, None]).t().contiguous()
    return loop.add_product(weight_t, None if bias is None else bias.clone(), None)


def _cell(conditioner: nn.Module) -> str:
    """The conditioner's `cell`; TypeError for one without the frame interface."""
    cell = getattr(conditioner, "cell", None)
    if cell not in STATE_PARTS:
        raise TypeError(
            f"FrameFlow supports conditioners with the frame interface (cell lstm, gru or mlp; layers, first_layer, "
            f"output_layer), not {type(conditioner).__name__}; sample that stack with FlowStack.reverse frame by "
            "frame instead"
        )
    return cell


def _gate_rows(cell: str, width: int, dtype: torch.dtype, device) -> torch.Tensor | None:
    """Row factors (4H,) of an LSTM's gate products: 2 on the cell-candidate rows g, 1 on i, f
    and o; None for the other cells."""
    if cell != "lstm":
        return None
    rows = torch.ones(4, width, dtype=dtype, device=device)
    rows[2] = 2.0
    return rows.flatten()


def _add_conditioner(loop: FrameLoop, cell: str, layers: list, split: int, rows) -> None:
    """Append a conditioner's products (FrameLoop's numbering); layer 0's own part only (the
    control's share and its bias come with the projections)."""
    for i, (w_ih, *rest) in enumerate(layers):
        own = w_ih[:, :split] if i == 0 else w_ih
        if cell == "lstm":  # one fused product on [x, h]
            w_hh, b_ih, b_hh = rest
            _add_product(loop, torch.cat([own, w_hh], dim=1), None if i == 0 else b_ih + b_hh, rows)
        elif cell == "gru":  # input and hidden apart: the reset gate scales the hidden one
            w_hh, b_ih, b_hh = rest
            _add_product(loop, own, None if i == 0 else b_ih)
            _add_product(loop, w_hh, b_hh)
        else:
            _add_product(loop, own, None if i == 0 else rest[0])


def _add_step(loop: FrameLoop, step) -> None:
    """Append a flow step's coupling output layer (as -shift and raw + 2, float), its ActNorm
    and invertible linear map folded into one affine map per direction, and its scale's eps
    and sigmoid(2) + eps."""
    out = step.coupling.conditioner.output_layer()
    weight, bias = out.weight.detach(), out.bias.detach()
    n = weight.shape[0] // 2
    two, eps, at_zero = scale_constants(weight.dtype, weight.device, step.coupling.eps)
    loop.shift_w.append(-weight[:n].t().contiguous())
    loop.shift_b.append(-bias[:n])
    loop.raw_w.append(weight[n:].t().contiguous())
    loop.raw_b.append(bias[n:] + two)
    loop.eps.append(eps.clone())
    loop.at_zero.append(at_zero.clone())
    scale, shift = step.actnorm.log_scale.exp(), step.actnorm.bias
    weight_t = step.linear.weight().t()
    # forward: ((x + b) * s) W^T = x (diag(s) W^T) + (b * s) W^T
    loop.forward_w.append((scale[:, None] * weight_t).contiguous())
    loop.forward_b.append((shift * scale) @ weight_t)
    # reverse: (y W^-T) / s - b = y (W^-T diag(1/s)) - b
    loop.reverse_w.append((step.linear.inverse_weight().t() / scale).contiguous())
    loop.reverse_b.append(-shift.detach().clone())


class FrameFlow(nn.Module):
    """A FlowStack (of x (B, D), control (B, C)) rearranged for one frame at a time, with the
    interface of `moglow.flows.frames` (its reference: `StackFrames`).

    groups: the control channels of each projection group (indices into C, together each
    channel exactly once); None: one group of all C channels (none if C = 0: pass control
    None). Usage per frame:

        control = flow.project(values_0, 0, flow.project(values_1, 1))   # (B or 1, K, G)
        x, logdet, state = flow.reverse(z, control, state)                # state from begin()

    equals `stack.reverse(z[:, None], cond[:, None], ...)` on that frame (up to float rounding)
    with cond[:, groups[g]] = values_g; `forward` likewise. The state has its own layout (lists
    of (B, H) tensors, one per step and layer), made by `begin`.
    """

    def __init__(self, stack: FlowStack, groups: Sequence[Sequence[int]] | None = None, quantize: bool = False):
        super().__init__()
        self.dim, self.cond_dim = stack.dim, stack.cond_dim
        self.groups = check_groups(groups, self.cond_dim)
        conditioners = [step.coupling.conditioner for step in stack.steps]
        shapes = {(_cell(c), len(c.layers()), c.hidden_size) for c in conditioners}
        if len(shapes) > 1:
            raise TypeError(
                "FrameFlow needs the same conditioner cell and size in every step, as FlowStack builds them"
            )
        ((cell, layers, width),) = shapes
        if cell == "mlp" and not layers:
            raise TypeError("FrameFlow needs MLP conditioners with at least one hidden layer")
        self.steps = len(stack.steps)
        # state: (h, -2c) for an LSTM, (h,) for a GRU, each a list of (B, H) per step and layer
        self.state_parts = STATE_PARTS[cell]
        self.state_layers, self.state_width = (self.steps * layers, width) if self.state_parts else (0, 0)
        split = stack.steps[0].coupling.split
        first = [c.first_layer() for c in conditioners]
        loop = FrameLoop(cell, layers, split, quantize)
        with torch.no_grad():
            weight = torch.cat([w[:, split:] for w, _ in first]).detach()  # (K * G, C)
            rows = _gate_rows(cell, width, weight.dtype, weight.device)
            for step in stack.steps:
                _add_conditioner(loop, cell, step.coupling.conditioner.layers(), split, rows)
                _add_step(loop, step)
            rows = None if rows is None else rows.repeat(self.steps)
            bias = torch.cat([b for _, b in first]).detach()
            self.first_bias = (bias if rows is None else bias * rows).unflatten(0, (self.steps, -1))  # (K, G)
            # the last group with channels carries the first layers' biases; an empty group (e.g. no
            # external channels: flow_speech = "none" without given ones) has no product: fbgemm's
            # int8 product over 0 columns returns uninitialised memory, not its bias
            last = max((i for i, g in enumerate(self.groups) if g), default=-1)
            self.projections = [
                _add_product(loop, weight[:, g], bias if i == last else None, rows) if g else None
                for i, g in enumerate(self.groups)
            ]
            # the ActNorms' and linear maps' share of log|det|, the same every frame
            self.log_det = sum(step.actnorm.log_scale.sum() + step.linear.log_abs_det() for step in stack.steps)
        self.loop = frame_loop(loop)

    def begin(self, batch_size: int, device: torch.device | str = "cpu") -> tuple:
        """The state before the first frame: (h, -2c) (LSTM), (h,) (GRU) or () (MLP), each a
        list of (B, H) zero tensors, one per step and layer."""
        dtype = self.first_bias.dtype

        def zeros():
            return [
                torch.zeros(batch_size, self.state_width, device=device, dtype=dtype) for _ in range(self.state_layers)
            ]

        return tuple(zeros() for _ in range(self.state_parts))

    @torch.inference_mode()
    def project(self, values: torch.Tensor, group: int = 0, add: torch.Tensor | None = None) -> torch.Tensor:
        """The share (n, K, G) of control channels `groups[group]`, values (n, len(group)), in
        every step's first conditioner layer (G: its width, e.g. 4H for an LSTM, in FrameFlow's
        own layout), plus `add` (n or 1, K, G) if given, e.g. the other groups' shares; the
        last group's share includes that layer's biases, so the sum over the groups is the
        whole input."""
        if self.projections[group] is None:  # no channels: no share
            share = self.first_bias.new_zeros(len(values), *self.first_bias.shape)
            return share if add is None else share + add
        add = None if add is None else add.flatten(-2)
        return self.loop.product(values, self.projections[group], add).unflatten(1, (self.steps, -1))

    def _run(self, frame, control, state, reverse: bool):
        control = self.first_bias[None] if control is None else control
        state = self.begin(frame.shape[0], frame.device) if state is None else state
        hs, cs = (*state, [], [])[:2]  # (h, -2c), (h,) or (): missing parts empty
        out, log_scale, hs, cs = self.loop(frame, control, hs, cs, reverse)
        return out, log_scale, (hs, cs)[: self.state_parts]

    @torch.inference_mode()
    def reverse(self, y: torch.Tensor, control: torch.Tensor | None, state: tuple | None = None):
        """x (B, D) of one frame y (B, D) given its projected control (B or 1, K, G) (None: no
        control channels) and the state (None: `begin`'s); returns (x, logdet (B,) of the
        reverse map, new state)."""
        x, log_scale, state = self._run(y, control, state, reverse=True)
        return x, -(self.log_det + log_scale), state

    @torch.inference_mode()
    def forward(self, x: torch.Tensor, control: torch.Tensor | None, state: tuple | None = None):
        """y (B, D) of one frame x (B, D) (the density direction), as `reverse`; returns (y,
        logdet (B,), new state)."""
        y, log_scale, state = self._run(x, control, state, reverse=False)
        return y, self.log_det + log_scale, state
