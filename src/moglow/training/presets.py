"""TrainConfig (everything a training run needs besides the corpus), presets and --set overrides."""

from __future__ import annotations

import re
import typing
from dataclasses import asdict, dataclass, field, fields, replace

from moglow.errors import ConfigError
from moglow.model.config import OLD_NAMES, SIZES, MoGlowConfig, renamed
from moglow.style.signals import STYLE_SIGNALS

CPU_MICRO_BATCH = 40  # preferred at the paper's shapes: 4.0 GB, 9 % slower per window than 80 (docs/benchmarks.md)
# The values Lightning's Trainer takes (lightning 2.x); "auto" precision is resolved by moglow.
ACCELERATORS = ("auto", "cpu", "gpu", "cuda", "mps", "tpu")
PRECISIONS = (
    "auto",
    "32-true",
    "16-mixed",
    "bf16-mixed",
    "16-true",
    "bf16-true",
    "64-true",
    "transformer-engine",
    "transformer-engine-float16",
    "32",
    "16",
    "bf16",
    "64",
)
FLAG_FIELDS = ("preset", "style", "model")  # fields given as train's own arguments, not as overrides
SELECT_BY = ("nll", "motion")  # what picks best.pt: validation NLL, or free-running motion then NLL
MODELS = ("moglow", "lstm", "cvae", "arp")  # --model: MoGlow and the paper's baselines
MODEL_FIELDS = tuple(f.name for f in fields(MoGlowConfig) if f.name not in SIZES)  # flat keys of `moglow`
DEVICES = re.compile(r"\s*(auto|-1|0*[1-9]\d*|(\d+\s*,\s*)+(\d+)?)\s*")  # auto, all, a count or GPU ids


@dataclass(frozen=True)
class TrainConfig:
    """A training run's settings. Steps count optimiser steps; times are in frames of the corpus.

    Model: `moglow`, a MoGlowConfig without feature sizes (num_steps K, hidden H, conditioner_layers,
    conditioner, linear, prior, student_t_dof, tau, lookahead r, data_dropout p, speech_dropout,
    linear_dynamics, dynamics_style_interaction, speech_dynamics, dynamics_style_scale,
    speech_window_centred; see there), its fields set by flat keys (`--set hidden=512`,
    `from_dict`); interaction_styles: style channels whose runs (with linear_dynamics) set
    dynamics_style_interaction, e.g. symmetry (docs/motion-quality.md); scale_styles: style
    channels whose runs (with speech_dynamics) set dynamics_style_scale, e.g. speed (section 8);
    no_speech_dynamics_styles: style channels whose runs turn speech_dynamics off, e.g. radius
    (section 8: the speech drive widens the realised radius past the Figure 4 criterion);
    root_control: on a full-body corpus, take the root motion as an input instead of sampling
    it (the paper's FB-C; synthesis then follows a given path). Optimisation:
    batch_size windows of window_frames frames, max_steps, micro_batch windows per forward/backward
    pass, accumulated into one batch (0: auto, the whole batch on GPU and at most CPU_MICRO_BATCH
    on CPU, which bounds memory at no cost in speed), Adam at peak lr after warmup_steps (Noam
    decay, never below lr_floor) with decoupled weight_decay (AdamW; 0: plain Adam, as the paper),
    gradients clipped to +-grad_clip_value and then to norm grad_clip_norm (0 disables either).
    Monitoring: validation NLL every val_every steps on val_windows fixed windows; checkpoints
    every checkpoint_every steps and on the best validation; select_by: what makes a validation
    the best, "nll" (the lowest NLL) or "motion" (MoGlow only: samples of the validation speech at
    each style level must move within 1.5x of its truth's hand speed, acceleration and jerk and
    order the realised style like the requests; the lowest NLL among those that do,
    `moglow.training.motion_check`; among those, one whose realised style IQRs are narrower than
    the gaps between the requests wins first, judged for the channels in iqr_styles (default:
    every computed signal; docs/motion-quality.md, section 7); motion_samples seeded samples per level; baselines
    and root_control runs select by their score alone); early stop after patience validations without a better one
    (0: run all max_steps); dev_samples BVH samples of
    dev_sample_seconds at each validation (0 disables). System: seed; num_workers data-loader
    processes; threads torch CPU threads (0: torch's default); accelerator (ACCELERATORS), devices
    (auto, -1 for all, a count, or GPU ids "0,1"), num_nodes, precision (PRECISIONS; "auto":
    bf16-mixed on GPUs and CPUs with bfloat16 instructions, else 32-true:
    `moglow.training.precision`) as Lightning takes them (and checks; train checks CUDA GPUs first).

    Baselines (model: moglow, or lstm, cvae, arp: see `moglow.model.baselines` and
    docs/training.md): baseline_hidden units (or dense width for arp), latent_dim and kl_weight
    (cvae), representation_dim, speech_context frames, dae_noise and dae_steps (arp: the steps
    that train the denoising autoencoder first; 0: a third of max_steps, fixed when the run
    starts), post-processing smoothing (savgol or none) of smoothing_window frames and
    smoothing_order. They use tau and lookahead (lstm's speech context) and the optimisation
    fields above; the MoGlow model fields do not apply.
    """

    preset: str = "custom"
    style: tuple[str, ...] = ()
    root_control: bool = False
    moglow: MoGlowConfig = field(default_factory=MoGlowConfig)
    interaction_styles: tuple[str, ...] = ()
    scale_styles: tuple[str, ...] = ()
    no_speech_dynamics_styles: tuple[str, ...] = ()
    batch_size: int = 60
    micro_batch: int = 0
    window_frames: int = 95
    max_steps: int = 160_000
    lr: float = 1.5e-3
    lr_floor: float = 1.5e-4
    warmup_steps: int = 3000
    weight_decay: float = 0.0
    grad_clip_value: float = 5.0
    grad_clip_norm: float = 100.0
    val_every: int = 1000
    val_windows: int = 200
    checkpoint_every: int = 5000
    patience: int = 0
    select_by: str = "nll"
    motion_samples: int = 1
    iqr_styles: tuple[str, ...] = STYLE_SIGNALS
    dev_samples: int = 2
    dev_sample_seconds: float = 10.0
    log_every: int = 50
    seed: int = 0
    num_workers: int = 0
    threads: int = 0
    accelerator: str = "auto"
    devices: str = "auto"
    num_nodes: int = 1
    precision: str = "auto"
    progress_bar: bool = True
    # -- baselines (--model) --
    model: str = "moglow"
    baseline_hidden: int = 350
    latent_dim: int = 2
    kl_weight: float = 1.0
    representation_dim: int = 40
    speech_context: int = 61
    dae_noise: float = 0.1
    dae_steps: int = 0
    smoothing: str = "savgol"
    smoothing_window: int = 9
    smoothing_order: int = 3

    def __post_init__(self) -> None:
        positive = (
            "batch_size",
            "max_steps",
            "val_every",
            "val_windows",
            "checkpoint_every",
            "log_every",
            "num_nodes",
            "motion_samples",
        )
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"train config field {name!r} = {getattr(self, name)}: must be >= 1")
        for name in (
            "warmup_steps",
            "weight_decay",
            "grad_clip_value",
            "grad_clip_norm",
            "patience",
            "dev_samples",
            "dev_sample_seconds",
            "seed",
            "num_workers",
            "threads",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"train config field {name!r} = {getattr(self, name)}: must be >= 0")
        if self.micro_batch < 0 or (self.micro_batch and self.batch_size % self.micro_batch):
            raise ConfigError(
                f"train config field 'micro_batch' = {self.micro_batch}: use 0 (auto) or a divisor of "
                f"batch_size = {self.batch_size}"
            )
        for name, valid in (("accelerator", ACCELERATORS), ("precision", PRECISIONS), ("select_by", SELECT_BY)):
            if getattr(self, name) not in valid:
                raise ConfigError(
                    f"train config field {name!r} = {getattr(self, name)!r}: use one of {', '.join(valid)}"
                )
        if not isinstance(self.devices, str) or not DEVICES.fullmatch(self.devices):
            raise ConfigError(
                f"train config field 'devices' = {self.devices!r}: use auto, a number of devices (e.g. 1), -1 for "
                "all, or GPU ids (e.g. 0,1)"
            )
        for name in ("lr", "lr_floor"):
            if not getattr(self, name) > 0:
                raise ConfigError(
                    f"train config field {name!r} = {getattr(self, name)}: must be > 0 (a learning rate, "
                    f"e.g. `{name}={'2e-3' if name == 'lr' else '2e-4'}`)"
                )
        if self.lr_floor > self.lr:
            raise ConfigError(
                f"train config: lr_floor = {self.lr_floor} (the floor of the decay) must not exceed "
                f"lr = {self.lr} (the peak); raise `lr` or lower `lr_floor`"
            )
        if self.model not in MODELS:
            raise ConfigError(f"`model={self.model}`: use one of {', '.join(MODELS)}")
        if self.model != "moglow":
            self.baseline_config(1, 1)  # checks the baseline fields
            if self.dae_steps < 0 or (self.model == "arp" and self.dae_steps >= self.max_steps):
                raise ConfigError(
                    f"train config field 'dae_steps' = {self.dae_steps}: use 0 (a third of max_steps) "
                    f"or fewer steps than max_steps = {self.max_steps}, so the speech encoder trains too"
                )
            if self.model == "arp" and self.window_frames < self.speech_context:
                raise ConfigError(
                    f"train config field 'window_frames' = {self.window_frames}: arp needs windows of at least "
                    f"speech_context = {self.speech_context} frames; raise window_frames or lower speech_context"
                )
        if self.window_frames <= self.tau + self.lookahead:
            raise ConfigError(
                f"train config field 'window_frames' = {self.window_frames}: must exceed tau + lookahead"
                f" = {self.tau + self.lookahead} (the context frames); raise it or lower tau/lookahead"
            )

    @property
    def tau(self) -> int:
        """Past pose frames of the model's control (shared with the baselines)."""
        return self.moglow.tau

    @property
    def lookahead(self) -> int:
        """Future speech frames r (shared with the baselines)."""
        return self.moglow.lookahead

    def micro_batch_size(self, gpu: bool) -> int:
        """Windows per pass: micro_batch, or for 0 the whole batch on GPU and on CPU the largest
        divisor of batch_size up to CPU_MICRO_BATCH."""
        if self.micro_batch:
            return self.micro_batch
        if gpu:
            return self.batch_size
        return max(d for d in range(1, min(self.batch_size, CPU_MICRO_BATCH) + 1) if self.batch_size % d == 0)

    def model_config(self, motion_dim: int, speech_dim: int, style_dim: int, root_dim: int = 0) -> MoGlowConfig:
        """The MoGlowConfig of this run for a corpus with the given feature sizes (root_dim:
        its leading root-motion features, given to the model when root_control is set)."""
        moglow = self.moglow
        if moglow.linear_dynamics and any(name in self.interaction_styles for name in self.style):
            moglow = replace(moglow, dynamics_style_interaction=True)
        if any(name in self.no_speech_dynamics_styles for name in self.style):
            moglow = replace(moglow, speech_dynamics=False)
        if moglow.speech_dynamics and any(name in self.scale_styles for name in self.style):
            moglow = replace(moglow, dynamics_style_scale=True)
        return moglow.sized(motion_dim, speech_dim, style_dim, root_dim if self.root_control else 0)

    def baseline_config(self, motion_dim: int, speech_dim: int):
        """The BaselineConfig of this run (model lstm, cvae or arp) for the corpus's feature sizes."""
        from moglow.model.baselines import BaselineConfig

        return BaselineConfig(
            kind=self.model,
            motion_dim=motion_dim,
            speech_dim=speech_dim,
            hidden=self.baseline_hidden,
            tau=self.tau,
            lookahead=self.lookahead,
            latent_dim=self.latent_dim,
            kl_weight=self.kl_weight,
            representation_dim=self.representation_dim,
            speech_context=self.speech_context,
            dae_noise=self.dae_noise,
            smoothing=self.smoothing,
            smoothing_window=self.smoothing_window,
            smoothing_order=self.smoothing_order,
        )

    def to_dict(self) -> dict:
        """JSON-able form (style as a list; `moglow` as a dict of its choices)."""
        d = asdict(self)
        d["style"], d["moglow"] = list(self.style), self.moglow.choices()
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "train config") -> TrainConfig:
        """Inverse of to_dict; also reads the flat form (model fields beside the others, as
        `--set` takes them and as runs before the nested form saved them) and old field names
        (`model.config.OLD_NAMES`). Unknown fields raise ConfigError listing the valid ones."""
        d = renamed(d)
        model = {**renamed(d.pop("moglow", {})), **{k: d.pop(k) for k in MODEL_FIELDS if k in d}}
        _check_keys({**d, **model}, source)
        return cls(
            **{
                **d,
                **{f.name: tuple(d[f.name]) for f in fields(cls) if f.type.startswith("tuple") and f.name in d},
                "moglow": MoGlowConfig.from_dict(model, source=f"{source}: moglow"),
            }
        )


CONFIG_KEYS = tuple(f.name for f in fields(TrainConfig) if f.name != "moglow") + MODEL_FIELDS  # flat keys


def _check_keys(d: dict, source: str) -> None:
    unknown = sorted(set(d) - set(CONFIG_KEYS))
    if unknown:
        raise ConfigError(
            f"{source}: unknown train config field(s) {', '.join(unknown)}; valid: {', '.join(CONFIG_KEYS)}"
        )


def _preset(**flat) -> TrainConfig:
    return TrainConfig.from_dict(flat, source=f"preset {flat['preset']}")


PRESETS: dict[str, TrainConfig] = {
    "paper": _preset(preset="paper"),
    "preferred": _preset(preset="preferred", hidden=512, batch_size=80, max_steps=80_000),
    # the paper's full-body systems (Sec. 4.5): H = 512, lr 2e-3 falling to 5e-4, 80,000 steps
    "paper-full-body": _preset(preset="paper-full-body", hidden=512, lr=2e-3, lr_floor=5e-4, max_steps=80_000),
    "cpu-small": _preset(
        preset="cpu-small",
        num_steps=8,
        hidden=256,
        conditioner_layers=1,
        batch_size=40,
        max_steps=600,
        linear_dynamics=True,
        speech_dropout=0.5,  # the small-corpus recipe: docs/motion-quality.md
        speech_window_centred=True,  # ... section 5: speech of other speakers
        speech_dynamics=True,  # ... section 8: the speech's loudness drives the dynamics (the hands follow it)
        interaction_styles=("symmetry",),
        scale_styles=("speed",),  # ... section 8: a speed request scales the innovations
        no_speech_dynamics_styles=("radius",),  # ... section 8: the speech drive widens the realised radius
        select_by="motion",
        motion_samples=3,  # ... section 7: three 20 s samples per level make the IQR verdict steady enough
        lr=5e-4,
        lr_floor=5e-5,
        warmup_steps=50,
        val_every=25,
        val_windows=64,
        checkpoint_every=100,
        patience=4,
        dev_samples=1,
        dev_sample_seconds=8.0,
        log_every=10,
    ),
    "tiny": _preset(
        preset="tiny",
        num_steps=2,
        hidden=16,
        conditioner_layers=1,
        tau=2,
        lookahead=2,
        batch_size=4,
        window_frames=16,
        max_steps=20,
        lr=3e-3,
        lr_floor=3e-4,
        warmup_steps=4,
        val_every=10,
        val_windows=4,
        checkpoint_every=10,
        dev_samples=1,
        dev_sample_seconds=1.0,
        log_every=5,
        threads=1,
        baseline_hidden=16,
        representation_dim=8,
        speech_context=9,
        smoothing_window=5,
    ),
}


def preset_config(name: str) -> TrainConfig:
    """The TrainConfig of preset `name` (ConfigError listing the presets otherwise)."""
    if name not in PRESETS:
        raise ConfigError(f"unknown training preset {name!r}; use one of {', '.join(PRESETS)}")
    return PRESETS[name]


def apply_overrides(config: TrainConfig, overrides: list[str]) -> TrainConfig:
    """Apply `key=value` strings (the command line's --set), each value parsed as the field's type;
    the model's fields are flat keys too (`hidden=512`), old names read as new (`lstm_layers`)."""
    hints = {**typing.get_type_hints(TrainConfig), **typing.get_type_hints(MoGlowConfig)}
    changes = {}
    for item in overrides:
        key, sep, text = item.partition("=")
        key = OLD_NAMES.get(key.strip(), key.strip())
        if not sep:
            raise ConfigError(f"override {item!r}: expected key=value, e.g. `batch_size=32`")
        _check_keys({key: None}, f"override {item!r}")
        if key in FLAG_FIELDS:
            raise ConfigError(
                f"override {item!r}: {key} is an argument of its own: give `{key}={text.strip() or '...'}` "
                "instead (a resumed run keeps the one it was started with)"
            )
        changes[key] = _parse(text.strip(), hints[key], key)
    model = {k: changes.pop(k) for k in MODEL_FIELDS if k in changes}
    return replace(config, **changes, moglow=replace(config.moglow, **model))


def parse_style(text: str | list[str] | tuple[str, ...] | None) -> tuple[str, ...]:
    """Style channel names from 'height,speed' (or a sequence of names); empty for None."""
    if text is None:
        return ()
    items = text.split(",") if isinstance(text, str) else list(text)
    names = tuple(n.strip() for n in items if n.strip())
    if len(set(names)) != len(names):
        raise ConfigError(f"`style={','.join(names)}`: a style channel is named twice")
    return names


def _parse(text: str, kind: type, key: str):
    """Parse an override value as `kind` (int, float, bool, str or tuple[str, ...])."""
    if kind is bool:
        lowered = text.lower()
        if lowered in ("1", "true", "yes", "on"):
            return True
        if lowered in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"`{key}={text}`: expected true or false")
    if kind in (int, float):
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f"`{key}={text}`: expected a number") from None
        if kind is int:
            if not value.is_integer():
                raise ConfigError(f"`{key}={text}`: expected a whole number")
            return int(value)
        return value
    if kind is str:
        return text
    return parse_style(text)
