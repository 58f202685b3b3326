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
- per step, [x_a, h] and [h_below, h] go through one fused weight matrix per LSTM layer;
- the invertible linear maps' inverses and the ActNorm scales are computed once.
The noise is drawn exactly as `MoGlow.step` draws it (one (B, Dm) draw per frame), so both
give the same poses up to float rounding.

quantize=True converts every matrix product of the conditioners (`nn.Linear` here) to int8
with dynamic activation quantisation (`torch.ao.quantization.quantize_dynamic`); the flow's
invertible maps and ActNorms stay float32. `log_likelihood` evaluates the same weights in the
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
    """One flow step's conditioner (fused LSTM layers and output layer) and its flow maps."""

    def __init__(self, step, hidden: int, layers: int, split: int, dense):
        super().__init__()
        rnn, out = step.coupling.conditioner.rnn, step.coupling.conditioner.out
        self.cells = nn.ModuleList()
        for layer in range(layers):
            w_ih, w_hh = getattr(rnn, f"weight_ih_l{layer}"), getattr(rnn, f"weight_hh_l{layer}")
            own = w_ih[:, :split] if layer == 0 else w_ih  # layer 0: x_a only; c_t is shared
            bias = None if layer == 0 else getattr(rnn, f"bias_ih_l{layer}") + getattr(rnn, f"bias_hh_l{layer}")
            self.cells.append(dense(torch.cat([own, w_hh], dim=1), bias))
        self.out = dense(out.weight, out.bias)
        self.eps = step.coupling.eps
        with torch.no_grad():
            self.register_buffer("weight", step.linear.weight().clone())
            self.register_buffer("inverse_weight_t", step.linear.inverse_weight().t().contiguous())
            self.register_buffer("log_abs_det", step.linear.log_abs_det().clone())
            self.register_buffer("bias", step.actnorm.bias.detach().clone())
            self.register_buffer("log_scale", step.actnorm.log_scale.detach().clone())
            self.register_buffer("inverse_scale", torch.exp(-step.actnorm.log_scale.detach()))
        self.hidden = hidden

    def conditioner(self, xa, gates0, state):
        """(shift, raw) for x_a (B, split) given the shared layer-0 gates (B, 4H) and the state
        (h, c), each (layers, B, H); returns the new state too."""
        h, c = state
        inputs, new_h, new_c = xa, [], []
        for layer, cell in enumerate(self.cells):
            gates = cell(torch.cat([inputs, h[layer]], dim=1))
            if layer == 0:
                gates = gates + gates0
            i, f, g, o = gates.chunk(4, dim=1)
            c_next = torch.sigmoid(f) * c[layer] + torch.sigmoid(i) * torch.tanh(g)
            inputs = torch.sigmoid(o) * torch.tanh(c_next)
            new_h.append(inputs)
            new_c.append(c_next)
        shift, raw = self.out(inputs).chunk(2, dim=1)
        return shift, raw, (torch.stack(new_h), torch.stack(new_c))

    def scale(self, raw):
        """The coupling's scale, as `AffineCoupling` computes it."""
        at_zero = torch.sigmoid(raw.new_full((), 2.0)) + self.eps
        return (torch.sigmoid(raw + 2.0) + self.eps) / at_zero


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
        self._begin = model.begin  # a bound method: the model itself is not a submodule here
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
        self.steps = nn.ModuleList(_Step(s, config.hidden, config.lstm_layers, self.split, dense) for s in steps)
        self.requires_grad_(False)
        self.eval()
        if quantize:
            with warnings.catch_warnings():
                # torch >= 2.10 flags torch.ao.quantization as deprecated (for torchao) but ships it
                warnings.filterwarnings("ignore", message=r".*(torch\.ao\.quantization|quantize_per_tensor)")
                quantize_dynamic(self, {nn.Linear}, dtype=torch.qint8, inplace=True)

    def begin(self, batch_size: int, device="cpu") -> tuple:
        return self._begin(batch_size, device)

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
            y = y @ step.inverse_weight_t
            y = y * step.inverse_scale - step.bias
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
                x = (x + step.bias) * step.log_scale.exp()
                x = x @ step.weight.T
                xa, xb = x[:, : self.split], x[:, self.split :]
                shift, raw, states[k] = step.conditioner(xa, gates0[:, k], states[k])
                scale = step.scale(raw)
                x = torch.cat([xa, (xb + shift) * scale], dim=1)
                logdet = logdet + step.log_scale.sum() + step.log_abs_det + torch.log(scale).sum(1)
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
