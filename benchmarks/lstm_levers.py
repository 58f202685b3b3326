"""The conditioner LSTM at the paper's shapes: oneDNN's fused kernel against the levers of issue 27.

    .venv/bin/python benchmarks/lstm_levers.py [--threads 2] [--repeats 3] [--batch 40,80]

One flow step's conditioner, forward and backward, as training runs it: a 2-layer LSTM of H =
512 over T = 95 scored frames, its input [x_a (22 channels, needs a gradient) | control (927
channels: 5 past poses of 45 channels and 26 speech frames of 27 bands, needs none)], at
micro-batches of B windows. Each figure is the fastest of --repeats (seconds, and GFLOP/s of
the FLOPs each variant does):

- `oneDNN`: torch.nn.LSTM on the joined input (what moglow and the authors' code run); it
  computes the gradient of the whole input, the control's included: 30.6 MFLOP per frame.
- `recurrence`: the same LSTM written with torch products: the input projection of all
  frames in one product, the recurrence a loop of (B, H) x (H, 4H) products, the backward by
  hand with the gate derivatives taken once for all frames and no gradient for the control
  (26.9 MFLOP per frame, 12 % fewer). Its gradients are checked against oneDNN's first.
- `matmul`: a 2048^3 float32 product, the core's rate for reference.
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F

T, H, XA, CONTROL = 95, 512, 22, 927


class Recurrence(torch.autograd.Function):
    """LSTM recurrence (gate order i, f, g, o) from the input gates of all frames pre (B, T, 4H)
    with weight_hh (4H, H), from zero state: the hidden states (B, T, H)."""

    @staticmethod
    def forward(ctx, pre, w_hh):
        batch = pre.shape[0]
        acts, cells, hidden = torch.empty_like(pre), pre.new_empty(batch, T, H), pre.new_empty(batch, T, H)
        h, c = pre.new_zeros(batch, H), pre.new_zeros(batch, H)
        for t in range(pre.shape[1]):
            a = acts[:, t]
            torch.sigmoid(torch.addmm(pre[:, t], h, w_hh.t()), out=a)
            a[:, 2 * H : 3 * H].mul_(2).sub_(1)  # tanh(x) = 2 sigmoid(2x) - 1: its input was doubled
            c = torch.addcmul(a[:, H : 2 * H] * c, a[:, :H], a[:, 2 * H : 3 * H])
            cells[:, t] = c
            h = torch.mul(a[:, 3 * H :], torch.tanh(c), out=hidden[:, t])
        ctx.save_for_backward(acts, cells, hidden, w_hh)
        return hidden

    @staticmethod
    def backward(ctx, d_hidden):
        acts, cells, hidden, w_hh = ctx.saved_tensors
        batch = acts.shape[0]
        i, f, g, o = acts.unflatten(-1, (4, H)).unbind(-2)
        tanh_c = torch.tanh(cells)
        c_prev = torch.cat([cells.new_zeros(batch, 1, H), cells[:, :-1]], 1)
        # dgates = [dc g i(1-i), dc c_prev f(1-f), dc i (1-g^2) / 2, dh tanh(c) o(1-o)], the factors of all
        # frames at once (g = tanh(x) of the doubled input 2x: d g / d(2x) = (1 - g^2) / 2)
        by_dc = torch.stack([g * i * (1 - i), c_prev * f * (1 - f), i * (1 - g * g) * 0.5], 2)  # (B, T, 3, H)
        by_dh = tanh_c * o * (1 - o)
        dc_by_dh = o * (1 - tanh_c * tanh_c)
        dgates = torch.empty_like(acts)
        dh, dc = acts.new_zeros(batch, H), acts.new_zeros(batch, H)
        for t in range(acts.shape[1] - 1, -1, -1):
            dh = dh + d_hidden[:, t]
            dc = torch.addcmul(dc, dh, dc_by_dh[:, t])
            torch.mul(by_dc[:, t], dc[:, None], out=dgates[:, t, : 3 * H].view(batch, 3, H))
            torch.mul(dh, by_dh[:, t], out=dgates[:, t, 3 * H :])
            dc = dc * f[:, t]
            dh = dgates[:, t] @ w_hh
        h_prev = torch.cat([hidden.new_zeros(batch, 1, H), hidden[:, :-1]], 1)
        return dgates, dgates.flatten(0, 1).t() @ h_prev.flatten(0, 1)


def recurrent(lstm: torch.nn.LSTM, x_a: torch.Tensor, control: torch.Tensor) -> torch.Tensor:
    """The 2-layer LSTM's output (B, T, H) by `Recurrence`, no gradient to `control`."""
    double = torch.ones(4 * H)
    double[2 * H : 3 * H] = 2  # the g gates' inputs doubled for tanh by sigmoid
    (w1, wh1, b1, bh1), (w2, wh2, b2, bh2) = lstm.all_weights
    w1, wh1, b1 = w1 * double[:, None], wh1 * double[:, None], (b1 + bh1) * double
    pre = F.linear(x_a, w1[:, :XA], b1) + F.linear(control, w1[:, XA:])
    hidden = Recurrence.apply(pre, wh1)
    return Recurrence.apply(F.linear(hidden, w2 * double[:, None], (b2 + bh2) * double), wh2 * double[:, None])


def fastest(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", default="40,80", help="micro-batches (windows), comma-separated")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(XA + CONTROL, H, 2, batch_first=True)
    params = list(lstm.parameters())

    a = torch.randn(2048, 2048)
    seconds = fastest(lambda: a @ a, args.repeats)
    print(f"threads {args.threads}; matmul 2048^3: {2 * 2048**3 / seconds / 1e9:.0f} GFLOP/s\n")
    print("| variant | micro-batch | s per flow step (fwd + bwd) | MFLOP per frame | GFLOP/s |")
    print("| --- | --- | --- | --- | --- |")
    for batch in (int(b) for b in args.batch.split(",")):
        x_a = torch.randn(batch, T, XA, requires_grad=True)
        control = torch.randn(batch, T, CONTROL)
        grad = torch.randn(batch, T, H)
        fused = lambda: lstm(torch.cat([x_a, control], -1))[0]  # noqa: E731
        ours = lambda: recurrent(lstm, x_a, control)  # noqa: E731
        expected = torch.autograd.grad(fused(), [x_a, *params], grad)
        got = torch.autograd.grad(ours(), [x_a, *params], grad)
        for e, g in zip(expected, got):
            torch.testing.assert_close(g, e, rtol=1e-3, atol=1e-4 * e.abs().max().item())
        for name, fn, mflop in (("oneDNN", fused, 30.6), ("recurrence", ours, 26.9)):
            seconds = fastest(lambda: fn().backward(grad), args.repeats)  # noqa: B023
            rate = mflop * 1e6 * batch * T / seconds / 1e9
            print(f"| {name} | {batch} | {seconds:.3f} | {mflop} | {rate:.0f} |")


if __name__ == "__main__":
    main()
