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
- the hot loop runs on plain tensors captured at construction, no module calls.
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

from moglow.flows.conditioners import gru_update
from moglow.flows.coupling import _scale_constants
from moglow.flows.stack import FlowStack, FlowStep

STATE_PARTS = {"lstm": 2, "gru": 1, "mlp": 0}  # (h, c), (h,), stateless


class _Product:
    """x @ weight.T (+ bias) (+ add) for a (out, in) `weight` with its rows scaled by `rows`
    (out,) (None: by 1): stored transposed, (in, out), or int8 (`quantized`)."""

    def __init__(self, weight, bias=None, rows=None, quantized=False):
        weight, bias = weight.detach(), None if bias is None else bias.detach()
        if rows is not None:
            bias = None if bias is None else bias * rows
        self.weight_t = self.bias = self.packed = None
        if quantized:
            self.packed = _int8(weight, bias, rows)
        else:
            self.weight_t = (weight if rows is None else weight * rows[:, None]).t().contiguous()
            self.bias = None if bias is None else bias.clone()

    def __call__(self, x: torch.Tensor, add: torch.Tensor | None = None) -> torch.Tensor:
        """x (B, in) -> (B, out), plus `add` (broadcast to (B, out)) if given."""
        if self.packed is not None:
            y = torch.ops.quantized.linear_dynamic(x, self.packed, True)  # reduce_range, as quantize_dynamic
            return y if add is None else y.add_(add)
        if add is None:
            return x @ self.weight_t if self.bias is None else torch.addmm(self.bias, x, self.weight_t)
        y = torch.addmm(add, x, self.weight_t)
        return y if self.bias is None else y.add_(self.bias)


def _int8(weight: torch.Tensor, bias: torch.Tensor | None, rows: torch.Tensor | None):
    """fbgemm's packed int8 weight: quantised per tensor as quantize_dynamic does, held per row
    with row r's scale times rows[r]."""
    with warnings.catch_warnings():
        # torch >= 2.10 flags torch.ao.quantization as deprecated (for torchao) but ships it
        warnings.filterwarnings("ignore", message=r".*(torch\.ao\.quantization|quantize_per_tensor)")
        observer = default_dynamic_qconfig.weight()
        observer(weight.float())
        scale, zero_point = observer.calculate_qparams()
        quantized = torch.quantize_per_tensor(weight.float(), float(scale), int(zero_point), torch.qint8)
        if rows is not None:
            scales = float(scale) * rows.double()
            zeros = torch.zeros(len(rows), dtype=torch.long)
            quantized = torch._make_per_channel_quantized_tensor(quantized.int_repr(), scales, zeros, 0)
        return torch.ops.quantized.linear_prepack(quantized, None if bias is None else bias.float())


def _lstm(x, first, state, layers):
    """LSTM layers on [x, h] (layer 0: x = x_a, `first` (B or 1, 4H) the control's share and
    the biases); state ([h], [-2c]) per layer, each (B, H). Gates i, f, g, o with g doubled:
    sigmoid(2g) gives tanh(g) = 2 sigmoid(2g) - 1; h = o tanh(c) = o - 2 o sigmoid(-2c)."""
    hs, cs = state
    new_h, new_c = [], []
    for layer, (product, h, c) in enumerate(zip(layers, hs, cs)):
        gates = product(torch.cat([x, h], dim=1), first if layer == 0 else None)
        i, f, g, o = gates.sigmoid_().chunk(4, dim=1)
        c = torch.mul(f, c).add_(i, alpha=2).addcmul_(i, g, value=-4)  # -2c' = f (-2c) - 2 i tanh(g)
        x = torch.addcmul(o, o, torch.sigmoid(c), value=-2)
        new_h.append(x)
        new_c.append(c)
    return x, (new_h, new_c)


def _gru(x, first, state, layers):
    """GRU layers: (input, hidden) products per layer (the reset gate scales the hidden one);
    `first` the control's share of layer 0's input product and its bias; state ([h],)."""
    (hs,) = state
    new_h = []
    for layer, ((inputs, hidden), h) in enumerate(zip(layers, hs)):
        x = gru_update(inputs(x, first if layer == 0 else None), hidden(h), h)
        new_h.append(x)
    return x, (new_h,)


def _mlp(x, first, state, layers):
    """Hidden ReLU layers; `first` the control's share of the first and its bias. Stateless."""
    for layer, product in enumerate(layers):
        x = torch.relu_(product(x, first if layer == 0 else None))
    return x, None


BODIES = {"lstm": _lstm, "gru": _gru, "mlp": _mlp}


def _cell(conditioner: nn.Module) -> str:
    """The conditioner's `cell`; TypeError for one without the frame interface."""
    cell = getattr(conditioner, "cell", None)
    if cell not in BODIES:
        raise TypeError(
            f"FrameFlow supports conditioners with the frame interface (cell lstm, gru or mlp; layers, first_layer, "
            f"output_layer), not {type(conditioner).__name__}; sample that stack with FlowStack.reverse frame by "
            "frame instead"
        )
    return cell


def gate_rows(cell: str, width: int, dtype: torch.dtype, device) -> torch.Tensor | None:
    """Row factors (4H,) of an LSTM's gate products: 2 on the cell-candidate rows g, 1 on i, f
    and o; None for the other cells."""
    if cell != "lstm":
        return None
    rows = torch.ones(4, width, dtype=dtype, device=device)
    rows[2] = 2.0
    return rows.flatten()


class _Step:
    """One flow step as plain tensors: its conditioner's products, the output layer split into
    -shift and raw + 2, its ActNorm and invertible linear map folded into one affine map per
    direction, and the scale's constants."""

    def __init__(self, step: FlowStep, cell: str, quantize: bool):
        coupling = step.coupling
        self.split = coupling.split
        conditioner = coupling.conditioner
        layers = conditioner.layers()
        rows = gate_rows(cell, conditioner.hidden_size, layers[0][0].dtype, layers[0][0].device)
        if cell == "lstm":  # one fused product on [x, h] per layer; layer 0's bias comes with the control
            self.layers = [
                _Product(
                    torch.cat([w_ih[:, : self.split] if i == 0 else w_ih, w_hh], dim=1),
                    None if i == 0 else b_ih + b_hh,
                    rows,
                    quantize,
                )
                for i, (w_ih, w_hh, b_ih, b_hh) in enumerate(layers)
            ]
        elif cell == "gru":
            self.layers = [
                (
                    _Product(w_ih[:, : self.split], None, quantized=quantize)
                    if i == 0
                    else _Product(w_ih, b_ih, quantized=quantize),
                    _Product(w_hh, b_hh, quantized=quantize),
                )
                for i, (w_ih, w_hh, b_ih, b_hh) in enumerate(layers)
            ]
        else:
            if not layers:
                raise TypeError("FrameFlow needs MLP conditioners with at least one hidden layer")
            self.layers = [
                _Product(w[:, : self.split], None, quantized=quantize) if i == 0 else _Product(w, b, quantized=quantize)
                for i, (w, b) in enumerate(layers)
            ]
        self.body = BODIES[cell]
        with torch.no_grad():
            out = conditioner.output_layer()
            weight, bias = out.weight.detach(), out.bias.detach()
            n = weight.shape[0] // 2
            two, eps, self.at_zero = _scale_constants(weight.dtype, weight.device, coupling.eps)
            self.eps = eps.clone()
            self.negative_shift = _Product(-weight[:n], -bias[:n])  # small: stays float32
            self.raw = _Product(weight[n:], bias[n:] + two)  # raw + 2
            scale, shift = step.actnorm.log_scale.exp(), step.actnorm.bias
            weight_t = step.linear.weight().t()
            # forward: ((x + b) * s) W^T = x (diag(s) W^T) + (b * s) W^T
            self.forward_t = (scale[:, None] * weight_t).contiguous()
            self.forward_bias = (shift * scale) @ weight_t
            # reverse: (y W^-T) / s - b = y (W^-T diag(1/s)) - b
            self.reverse_t = (step.linear.inverse_weight().t() / scale).contiguous()
            self.reverse_bias = -shift.detach().clone()

    def coupling(self, xa, first, state):
        """(-shift, scale), each (B, D - split), scale = (sigmoid(raw + 2) + eps) / (sigmoid(2) +
        eps) as `coupling_scale`, and the conditioner's new state."""
        hidden, state = self.body(xa, first, state, self.layers)
        scale = self.raw(hidden).sigmoid_().add_(self.eps).div_(self.at_zero)
        return self.negative_shift(hidden), scale, state


class FrameFlow(nn.Module):
    """A FlowStack (of x (B, D), control (B, C)) rearranged for one frame at a time.

    groups: the control channels of each projection group (indices into C, together each
    channel exactly once); None: one group of all C channels (none if C = 0: pass control
    None). Usage per frame:

        control = flow.project(values_0, 0, flow.project(values_1, 1))   # (B or 1, K, G)
        x, logdet, state = flow.reverse(z, control, state)                # state from begin()

    equals `stack.reverse(z[:, None], cond[:, None], ...)` on that frame (up to float rounding)
    with cond[:, groups[g]] = values_g; `forward` likewise. The state has its own layout (per
    step, per layer (B, H) tensors), made by `begin`.
    """

    def __init__(self, stack: FlowStack, groups: Sequence[Sequence[int]] | None = None, quantize: bool = False):
        super().__init__()
        self.dim, self.cond_dim = stack.dim, stack.cond_dim
        groups = ([range(self.cond_dim)] if self.cond_dim else []) if groups is None else groups
        self.groups = [list(map(int, g)) for g in groups]
        if sorted(c for g in self.groups for c in g) != list(range(self.cond_dim)):
            raise ValueError(f"groups must hold each of the {self.cond_dim} control channels exactly once")
        conditioners = [step.coupling.conditioner for step in stack.steps]
        shapes = {(_cell(c), len(c.layers()), c.hidden_size) for c in conditioners}
        if len(shapes) > 1:
            raise TypeError(
                "FrameFlow needs the same conditioner cell and size in every step, as FlowStack builds them"
            )
        ((cell, layers, width),) = shapes
        self.steps = [_Step(step, cell, quantize) for step in stack.steps]
        # state per step: (h, c) for an LSTM, (h,) for a GRU, each a list of (B, H) per layer
        self.state_parts = STATE_PARTS[cell]
        self.state_layers, self.state_width = (layers, width) if self.state_parts else (0, 0)
        first = [c.first_layer() for c in conditioners]
        split = stack.steps[0].coupling.split
        with torch.no_grad():
            weight = torch.cat([w[:, split:] for w, _ in first]).detach()  # (K * G, C)
            rows = gate_rows(cell, width, weight.dtype, weight.device)
            rows = None if rows is None else rows.repeat(len(self.steps))
            bias = torch.cat([b for _, b in first]).detach()
            self.first_bias = (bias if rows is None else bias * rows).unflatten(0, (len(self.steps), -1))  # (K, G)
            # the ActNorms' and linear maps' share of log|det|, the same every frame
            self.log_det = sum(step.actnorm.log_scale.sum() + step.linear.log_abs_det() for step in stack.steps)
        last = len(self.groups) - 1
        self.projections = [  # the last group's carries the first layers' biases
            _Product(weight[:, g], bias if i == last else None, rows, quantize) for i, g in enumerate(self.groups)
        ]

    def begin(self, batch_size: int, device: torch.device | str = "cpu") -> tuple:
        """The state before the first frame: per step ([h], [-2c]) (LSTM), ([h],) (GRU) or None
        (MLP), one (B, H) zero tensor per layer."""
        if not self.state_parts:
            return (None,) * len(self.steps)
        dtype = self.first_bias.dtype

        def zeros():
            return [
                torch.zeros(batch_size, self.state_width, device=device, dtype=dtype) for _ in range(self.state_layers)
            ]

        return tuple(tuple(zeros() for _ in range(self.state_parts)) for _ in self.steps)

    @torch.inference_mode()
    def project(self, values: torch.Tensor, group: int = 0, add: torch.Tensor | None = None) -> torch.Tensor:
        """The share (n, K, G) of control channels `groups[group]`, values (n, len(group)), in
        every step's first conditioner layer (G: its width, e.g. 4H for an LSTM; the layout of
        FrameFlow's own weights), plus `add` (n or 1, K, G), e.g. the other groups' shares; the
        last group's share includes that layer's biases, so the sum over the groups is the
        whole input."""
        return self.projections[group](values, None if add is None else add.flatten(-2)).unflatten(
            1, (len(self.steps), -1)
        )

    def _inputs(self, frame, control, state) -> tuple[tuple, list]:
        first = self.first_bias[None] if control is None else control
        return first.unbind(1), list(self.begin(frame.shape[0], frame.device) if state is None else state)

    @torch.inference_mode()
    def reverse(self, y: torch.Tensor, control: torch.Tensor | None, state: tuple | None = None):
        """x (B, D) of one frame y (B, D) given its projected control (B or 1, K, G) (None: no
        control channels) and the state (None: `begin`'s); returns (x, logdet (B,) of the
        reverse map, new state)."""
        (first, states), scales = self._inputs(y, control, state), []
        for k in range(len(self.steps) - 1, -1, -1):
            step = self.steps[k]
            ya, yb = y[:, : step.split], y[:, step.split :]
            negative_shift, scale, states[k] = step.coupling(ya, first[k], states[k])
            xb = torch.addcdiv(negative_shift, yb, scale)  # yb / scale - shift
            y = torch.addmm(step.reverse_bias, torch.cat([ya, xb], dim=1), step.reverse_t)
            scales.append(scale)
        return y, -(self.log_det + torch.log(torch.cat(scales, dim=1)).sum(1)), tuple(states)

    @torch.inference_mode()
    def forward(self, x: torch.Tensor, control: torch.Tensor | None, state: tuple | None = None):
        """y (B, D) of one frame x (B, D) (the density direction), as `reverse`; returns (y,
        logdet (B,), new state)."""
        (first, states), scales = self._inputs(x, control, state), []
        for k, step in enumerate(self.steps):
            x = torch.addmm(step.forward_bias, x, step.forward_t)
            xa, xb = x[:, : step.split], x[:, step.split :]
            negative_shift, scale, states[k] = step.coupling(xa, first[k], states[k])
            x = torch.cat([xa, torch.sub(xb, negative_shift).mul_(scale)], dim=1)  # (xb + shift) * scale
            scales.append(scale)
        return x, self.log_det + torch.log(torch.cat(scales, dim=1)).sum(1), tuple(states)
