"""The frame loop of `moglow.flows.FrameFlow`: one frame through every flow step, on plain
tensors held by one module, compiled by TorchScript where this torch has it.

TorchScript needs no compiler at run time (it interprets the loop in C++), and in this loop of
about 470 small operations per frame it saves more than Python's dispatch: about a third of a
`preferred` int8 frame at batch 1 on the 2-core AVX2 machine (docs/benchmarks.md). Where
torch.jit.script is gone or fails, `frame_loop` returns the same module unscripted: the same
code, run by Python. torch 2.13 calls torch.jit.script deprecated (for torch.compile, which
needs a C++ compiler at run time on a CPU, and torch.export) and still ships it.

Products are numbered in the order `add_product` was called; each is x @ W^T (+ bias) (+ add):
float (W^T stored (in, out) contiguous, and a bias, zero when there is none) or int8 (fbgemm's
packed weight with its bias: `quantized::linear_dynamic`, activations quantised per call with
reduce_range, as `torch.ao.quantization.quantize_dynamic` runs them).
"""

import warnings

import torch
from torch import Tensor, nn

from moglow.flows.conditioners import gru_update


class FrameLoop(nn.Module):
    """Steps k = 0..K-1 of `layers` conditioner layers each, of cell `cell` (lstm, gru or mlp).
    Product j = k * layers + l is step k's layer l (LSTM: on [x, h], MLP: on x; GRU: 2j on x,
    2j + 1 on h), then the projections. Per step: the coupling's output layer as -shift and
    raw + 2 products on the top layer's h (float), the folded affine maps of each direction
    and the scale's eps and sigmoid(2) + eps."""

    weights: list[Tensor]
    biases: list[Tensor]
    has_bias: list[bool]
    packs: list[torch.classes.quantized.LinearPackedParamsBase]
    shift_w: list[Tensor]
    shift_b: list[Tensor]
    raw_w: list[Tensor]
    raw_b: list[Tensor]
    forward_w: list[Tensor]
    forward_b: list[Tensor]
    reverse_w: list[Tensor]
    reverse_b: list[Tensor]
    eps: list[Tensor]
    at_zero: list[Tensor]

    def __init__(self, cell: str, layers: int, split: int, quantized: bool):
        super().__init__()
        self.cell, self.layers, self.split, self.quantized = cell, layers, split, quantized
        self.weights, self.biases, self.has_bias, self.packs = [], [], [], []
        self.shift_w, self.shift_b, self.raw_w, self.raw_b = [], [], [], []
        self.forward_w, self.forward_b, self.reverse_w, self.reverse_b = [], [], [], []
        self.eps, self.at_zero = [], []

    def add_product(self, weight_t: Tensor | None, bias: Tensor | None, packed) -> int:
        """Append a product: weight_t (in, out) and bias (out,) or None (float), or `packed`
        (int8, with its bias); returns its number. Python only (not compiled)."""
        if self.quantized:
            self.packs.append(packed)
        else:
            self.weights.append(weight_t)
            self.has_bias.append(bias is not None)
            self.biases.append(weight_t.new_zeros(weight_t.shape[1]) if bias is None else bias)
        return len(self.packs) + len(self.weights) - 1

    @torch.jit.export
    def product(self, x: Tensor, j: int, add: Tensor | None) -> Tensor:
        """Product j of x (B, in): (B, out), plus `add` (broadcast to (B, out)) if given."""
        if self.quantized:
            y = torch.ops.quantized.linear_dynamic(x, self.packs[j], True)
            return y if add is None else y.add_(add)
        if add is None:
            return torch.addmm(self.biases[j], x, self.weights[j])
        y = torch.addmm(add, x, self.weights[j])
        return y.add_(self.biases[j]) if self.has_bias[j] else y

    def _body(self, x: Tensor, first: Tensor, k: int, hs: list[Tensor], cs: list[Tensor]) -> Tensor:
        """Step k's conditioner layers on x_a (B, split), `first` (B or 1, G) the control's
        share of layer 0 with its bias; writes the new state into hs, cs; returns the top h.
        LSTM: gates i, f, g, o with g doubled, so one sigmoid gives tanh(g) = 2 sigmoid(2g) - 1;
        the cell state is held as -2c: h = o tanh(c) = o - 2 o sigmoid(-2c)."""
        for layer in range(self.layers):
            j = k * self.layers + layer
            add: Tensor | None = None
            if layer == 0:
                add = first
            if self.cell == "lstm":
                i, f, g, o = self.product(torch.cat([x, hs[j]], dim=1), j, add).sigmoid_().chunk(4, dim=1)
                c = torch.mul(f, cs[j]).add_(i, alpha=2).addcmul_(i, g, value=-4)  # f (-2c) - 2 i tanh(g)
                x = torch.addcmul(o, o, torch.sigmoid(c), value=-2)
                hs[j] = x
                cs[j] = c
            elif self.cell == "gru":
                x = gru_update(self.product(x, 2 * j, add), self.product(hs[j], 2 * j + 1, None), hs[j])
                hs[j] = x
            else:
                x = torch.relu_(self.product(x, j, add))
        return x

    def forward(
        self, x: Tensor, control: Tensor, hs: list[Tensor], cs: list[Tensor], reverse: bool
    ) -> tuple[Tensor, Tensor, list[Tensor], list[Tensor]]:
        """One frame x (B, D) through the steps (reverse: K-1..0, the sampling direction) given
        the projected control (B or 1, K, G) and the state (hs, cs: per product j's layer,
        (B, H) each, or empty); returns (output (B, D), sum of log scale (B,), hs, cs)."""
        first = control.unbind(1)
        hs, cs = hs.copy(), cs.copy()
        steps = len(self.eps)
        scales: list[Tensor] = []
        for n in range(steps):
            k = steps - 1 - n if reverse else n
            if not reverse:
                x = torch.addmm(self.forward_b[k], x, self.forward_w[k])
            xa, xb = x[:, : self.split], x[:, self.split :]
            h = self._body(xa, first[k], k, hs, cs)
            scale = torch.addmm(self.raw_b[k], h, self.raw_w[k]).sigmoid_().add_(self.eps[k]).div_(self.at_zero[k])
            negative_shift = torch.addmm(self.shift_b[k], h, self.shift_w[k])
            if reverse:  # x_b = y_b / scale - shift
                x = torch.addmm(
                    self.reverse_b[k],
                    torch.cat([xa, torch.addcdiv(negative_shift, xb, scale)], dim=1),
                    self.reverse_w[k],
                )
            else:  # y_b = (x_b + shift) * scale
                x = torch.cat([xa, torch.sub(xb, negative_shift).mul_(scale)], dim=1)
            scales.append(scale)
        return x, torch.log(torch.cat(scales, dim=1)).sum(1), hs, cs


def frame_loop(loop: FrameLoop) -> nn.Module:
    """`loop` compiled by TorchScript, or `loop` itself where this torch cannot script it."""
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r".*torch\.jit\.script.* deprecated")
            return torch.jit.script(loop)
    except Exception as error:  # TorchScript removed or failing in this torch: Python runs the same code
        warnings.warn(
            f"FrameFlow runs its frame loop in Python (slower): torch.jit.script failed: {error}", stacklevel=2
        )
        return loop
