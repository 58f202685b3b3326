"""Fast frame-by-frame sampling with a MoGlow's weights, and its int8 variant.

`MoGlow.step` runs K flow steps, each an LSTM conditioner on [x_a, c_t]. At batch 1 a step is
bound by reading the weights, so this sampler reads fewer of them per frame, computing the
same function:
- the control c_t = [past poses | speech window | style] is the same for all K steps: its
  contribution to every step's first-layer gates is one product with the K first-layer input
  weights stacked, (K*4H, C), plus the biases;
- the speech window's share (most of C: (tau+r+1)*Da channels) does not depend on the
  sampled poses, so it is computed for many frames at once (`prepare`, one matrix product per
  block of ready frames) instead of once per frame;
- per step, [x_a, h] and [h_below, h] go through one fused weight matrix per LSTM layer,
  stored transposed (the fastest layout for products with few rows);
- each step's ActNorm and invertible linear map are folded into one affine map, computed once.
The noise is drawn exactly as `MoGlow.step` draws it (one (B, Dm) draw per frame), so both
give the same poses up to float rounding.

quantize=True converts every matrix product of the conditioners (`nn.Linear` here) to int8
with dynamic activation quantisation (`torch.ao.quantization.quantize_dynamic`); the small
output layers of the conditioners and the flow's invertible maps and ActNorms stay float32. `log_likelihood` evaluates the same weights in the
density direction, so the int8 model's likelihood of held-out data can be compared with the
float model's.
"""

from __future__ import annotations

import warnings

import torch
from torch import nn
from torch.ao.quantization import quantize_dynamic

from moglow.errors import ConfigError
from moglow.model.moglow import MoGlow


def _linear(weight: torch.Tensor, bias: torch.Tensor | None) -> nn.Linear:
    """An nn.Linear holding (out, in) `weight` and `bias` (what quantize_dynamic converts)."""
    layer = nn.Linear(weight.shape[1], weight.shape[0], bias=bias is not None)
    with torch.no_grad():
        layer.weight.copy_(weight)
        if bias is not None:
            layer.bias.copy_(bias)
    return layer


class _Dense(nn.Module):
    """x @ weight.T + bias with the weight stored transposed, (in, out) contiguous: MKL's
    fastest layout for products with few rows (about 2x faster than nn.Linear's at 8 rows)."""

    def __init__(self, weight: torch.Tensor, bias: torch.Tensor | None):
        super().__init__()
        self.register_buffer("weight_t", weight.detach().t().contiguous())
        self.register_buffer("bias", None if bias is None else bias.detach().clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x @ self.weight_t if self.bias is None else torch.addmm(self.bias, x, self.weight_t)


class _Step(nn.Module):
    """One flow step: its conditioner (fused LSTM layers and output layer) and its ActNorm and
    invertible linear map folded into one affine map per direction."""

    def __init__(self, step, layers: int, split: int, dense):
        super().__init__()
        rnn, out = step.coupling.conditioner.rnn, step.coupling.conditioner.out
        self.cells = nn.ModuleList()
        for layer in range(layers):
            w_ih, w_hh = getattr(rnn, f"weight_ih_l{layer}"), getattr(rnn, f"weight_hh_l{layer}")
            own = w_ih[:, :split] if layer == 0 else w_ih  # layer 0: x_a only; c_t is shared
            bias = None if layer == 0 else getattr(rnn, f"bias_ih_l{layer}") + getattr(rnn, f"bias_hh_l{layer}")
            self.cells.append(dense(torch.cat([own, w_hh], dim=1), bias))
        self.out = _Dense(out.weight, out.bias)  # small: stays float32
        with torch.no_grad():
            eps = step.coupling.eps
            scale = step.actnorm.log_scale.exp()
            weight_t = step.linear.weight().t()
            # forward: ((x + b) * s) W^T = x (diag(s) W^T) + (b * s) W^T
            self.register_buffer("forward_t", (scale[:, None] * weight_t).contiguous())
            self.register_buffer("forward_bias", (step.actnorm.bias * scale) @ weight_t)
            # reverse: (y W^-T) / s - b = y (W^-T diag(1/s)) - b
            inverse_scale = torch.exp(-step.actnorm.log_scale)
            self.register_buffer("reverse_t", (step.linear.inverse_weight().t() * inverse_scale).contiguous())
            self.register_buffer("reverse_bias", -step.actnorm.bias.detach().clone())
            self.register_buffer("log_det", step.actnorm.log_scale.sum() + step.linear.log_abs_det())
            self.register_buffer("eps", torch.tensor(eps))
            self.register_buffer("at_zero", torch.sigmoid(torch.tensor(2.0)) + eps)  # as AffineCoupling

    def conditioner(self, xa, gates0, state):
        """(shift, raw) for x_a (B, split) given the shared layer-0 gates (B, 4H) and this
        step's state ([h], [c]) per layer, each (B, H); returns the new state too."""
        h, c = state
        inputs, new_h, new_c = xa, [], []
        for layer, cell in enumerate(self.cells):
            x = torch.cat([inputs, h[layer]], dim=1)
            if layer > 0:
                gates = cell(x)
            elif isinstance(cell, _Dense):
                gates = torch.addmm(gates0, x, cell.weight_t)
            else:
                gates = cell(x) + gates0
            i, f, _, o = torch.sigmoid(gates).chunk(4, dim=1)
            g = torch.tanh(gates[:, 2 * gates.shape[1] // 4 : 3 * gates.shape[1] // 4])
            c_next = torch.addcmul(f * c[layer], i, g)
            inputs = o * torch.tanh(c_next)
            new_h.append(inputs)
            new_c.append(c_next)
        shift, raw = self.out(inputs).chunk(2, dim=1)
        return shift, raw, (new_h, new_c)

    def scale(self, raw):
        """The coupling's scale, as `AffineCoupling` computes it."""
        return (torch.sigmoid(raw + 2.0) + self.eps) / self.at_zero


class FastSampler(nn.Module):
    """A MoGlow with LSTM conditioners, rearranged for sampling (see the module docstring).

    Interface used by `FrameSampler`: `config`, `begin`, `prepare(speech_windows (n, tau+r+1,
    Da)) -> (n, P)` and `step(past (B, tau, Dm), prepared_t (P,), style_t (B, S), state,
    generator, temperature) -> (x_t (B, Dm), state)`."""

    def __init__(self, model: MoGlow, quantize: bool = False):
        super().__init__()
        config = model.config
        if config.conditioner != "lstm":
            raise ValueError(f"FastSampler needs LSTM conditioners, not {config.conditioner!r}")
        self.config, self.prior = config, model.prior
        for name in ("speech_mean", "speech_std", "style_mean", "style_std"):
            self.register_buffer(name, getattr(model, name).detach().clone())
        self.split = config.motion_dim // 2
        past_dim, speech_dim = config.tau * config.motion_dim, config.speech_window * config.speech_dim
        steps = list(model.flow.steps)
        rnns = [s.coupling.conditioner.rnn for s in steps]
        shared = torch.cat([r.weight_ih_l0[:, self.split :] for r in rnns])  # (K*4H, C)
        bias = torch.cat([r.bias_ih_l0 + r.bias_hh_l0 for r in rnns])
        context = torch.cat([shared[:, :past_dim], shared[:, past_dim + speech_dim :]], dim=1)
        dense = _linear if quantize else _Dense
        self.context = dense(context, bias)  # [past poses, style] -> gates
        self.speech = dense(shared[:, past_dim : past_dim + speech_dim], None)
        self.steps = nn.ModuleList(_Step(s, config.lstm_layers, self.split, dense) for s in steps)
        self.requires_grad_(False)
        self.eval()
        if quantize:
            with warnings.catch_warnings():
                # torch >= 2.10 flags torch.ao.quantization as deprecated (for torchao) but ships it
                warnings.filterwarnings("ignore", message=r".*(torch\.ao\.quantization|quantize_per_tensor)")
                quantize_dynamic(self, {nn.Linear}, dtype=torch.qint8, inplace=True)

    def begin(self, batch_size: int, device="cpu") -> tuple:
        """Zero state: per flow step, ([h], [c]) per LSTM layer, each (B, H)."""
        c = self.config

        def zeros():
            return [torch.zeros(batch_size, c.hidden, device=device) for _ in range(c.lstm_layers)]

        return tuple((zeros(), zeros()) for _ in range(c.num_steps))

    def _context(self, past, style_t):
        """Shared layer-0 gates from the past poses (B, tau, Dm) and raw style (B, S): (B, K, 4H)."""
        parts = [past.flatten(1)]
        if self.config.style_dim:
            parts.append((style_t - self.style_mean) / self.style_std)
        gates = self.context(torch.cat(parts, dim=1))
        return gates.unflatten(1, (len(self.steps), -1))

    @torch.inference_mode()
    def prepare(self, speech_windows: torch.Tensor) -> torch.Tensor:
        """Layer-0 gate contributions (n, K*4H) of n frames' raw speech windows (n, tau+r+1, Da)."""
        return self.speech(((speech_windows - self.speech_mean) / self.speech_std).flatten(1))

    @torch.inference_mode()
    def step(self, past, prepared_t, style_t, state, generator=None, temperature: float = 1.0):
        """Sample x_t (B, Dm) as `MoGlow.step` does, with the frame's `prepare` row."""
        gates0 = self._context(past, style_t) + prepared_t.view(1, len(self.steps), -1)
        z = self.prior.sample((past.shape[0], 1), generator, temperature, device=past.device, dtype=past.dtype)
        y = z[:, 0]
        states = list(state)
        for k in reversed(range(len(self.steps))):
            step = self.steps[k]
            ya, yb = y[:, : self.split], y[:, self.split :]
            shift, raw, states[k] = step.conditioner(ya, gates0[:, k], states[k])
            y = torch.cat([ya, yb / step.scale(raw) - shift], dim=1)
            y = torch.addmm(step.reverse_bias, y, step.reverse_t)
        return y, tuple(states)

    @torch.inference_mode()
    def log_likelihood(self, motion, speech, style) -> torch.Tensor:
        """log p(x_t | ...) in nats (B, N) of windows motion (B, W, Dm), raw speech (B, W, Da),
        raw style (B, W, S), frames tau .. W-r-1, state from zeros at frame tau: as
        `MoGlow.log_likelihood` (without data dropout), through these weights."""
        c = self.config
        batch, window = motion.shape[:2]
        frames = window - c.tau - c.lookahead
        state = self.begin(batch, motion.device)
        windows = speech.unfold(1, c.speech_window, 1).transpose(-1, -2)[:, :frames]  # (B, N, W, Da)
        prepared = self.prepare(windows.flatten(0, 1)).unflatten(0, (batch, frames))
        out = []
        for i in range(frames):
            t = c.tau + i
            style_t = style[:, t] if c.style_dim else None
            gates0 = self._context(motion[:, t - c.tau : t], style_t) + prepared[:, i].unflatten(1, (len(self.steps), -1))
            x, logdet, states = motion[:, t], 0.0, list(state)
            for k, step in enumerate(self.steps):
                x = torch.addmm(step.forward_bias, x, step.forward_t)
                xa, xb = x[:, : self.split], x[:, self.split :]
                shift, raw, states[k] = step.conditioner(xa, gates0[:, k], states[k])
                scale = step.scale(raw)
                x = torch.cat([xa, (xb + shift) * scale], dim=1)
                logdet = logdet + step.log_det + torch.log(scale).sum(1)
            state = tuple(states)
            out.append(self.prior.log_prob(x[:, None])[:, 0] + logdet)
        return torch.stack(out, dim=1)


class ModelSampler:
    """The same interface over `MoGlow.step` itself, for GRU and MLP conditioners."""

    def __init__(self, model: MoGlow):
        self.model, self.config = model, model.config

    def begin(self, batch_size: int, device="cpu") -> tuple:
        return self.model.begin(batch_size, device)

    def prepare(self, speech_windows: torch.Tensor) -> torch.Tensor:
        return speech_windows

    @torch.inference_mode()
    def step(self, past, prepared_t, style_t, state, generator=None, temperature: float = 1.0):
        batch = past.shape[0]
        with self.model.sampling():
            return self.model.step(past, prepared_t.expand(batch, -1, -1), style_t, state, generator, temperature)


def frame_sampler(model: MoGlow, quantize: bool = False):
    """The fastest sampler for `model`: FastSampler for LSTM conditioners, else ModelSampler
    (which cannot quantise)."""
    if model.config.conditioner == "lstm":
        return FastSampler(model, quantize=quantize)
    if quantize:
        raise ConfigError(
            f"quantize=True: this checkpoint's conditioners are {model.config.conditioner.upper()}, but int8 "
            "sampling is built for LSTM conditioners; synthesise without quantize"
        )
    return ModelSampler(model)
