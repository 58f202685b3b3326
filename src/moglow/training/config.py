"""TrainConfig: everything a training run needs besides the corpus (presets are files of it)."""

from __future__ import annotations

import re
import typing
from dataclasses import asdict, dataclass, field, fields, replace

from moglow.errors import ConfigError
from moglow.model.baselines.config import RUN_FIELDS, BaselineConfig
from moglow.model.config import SIZES, MoGlowConfig, renamed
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
# flat key -> field of `baseline` (its width is `baseline_hidden`, beside the flow's `hidden`)
BASELINE_KEYS = {
    ("baseline_hidden" if f.name == "hidden" else f.name): f.name
    for f in fields(BaselineConfig)
    if f.name not in RUN_FIELDS
}
DEVICES = re.compile(r"\s*(auto|-1|0*[1-9]\d*|(\d+\s*,\s*)+(\d+)?)\s*")  # auto, all, a count or GPU ids
# A style override that turns one of these on applies only where the option it builds on is on.
NEEDS = {"dynamics_style_interaction": "linear_dynamics", "dynamics_style_scale": "speech_dynamics"}
# The lists of style channels runs saved before style overrides: key -> (model field, value) per channel.
OLD_STYLE_LISTS = {
    "interaction_styles": ("dynamics_style_interaction", True),
    "scale_styles": ("dynamics_style_scale", True),
    "no_speech_dynamics_styles": ("speech_dynamics", False),
}


@dataclass(frozen=True)
class TrainConfig:
    """A training run's settings. Steps count optimiser steps; times are in frames of the corpus.

    Model: `moglow`, a MoGlowConfig without feature sizes (num_steps K, hidden H, conditioner_layers,
    conditioner, linear, prior, student_t_dof, tau, lookahead r, data_dropout p, speech_dropout,
    linear_dynamics, dynamics_style_interaction, speech_dynamics, dynamics_style_scale,
    speech_window_centred; see there), its fields set by flat keys (`--set hidden=512`,
    `from_dict`); style_overrides: per style channel, model fields set in the runs whose `style`
    has that channel (`model_config`; `--set style.radius.speech_dynamics=false`);
    root_control: on a full-body corpus, take the root motion as an input instead of sampling
    it (the paper's FB-C; synthesis then follows a given path). Optimisation:
    batch_size windows of window_frames frames, max_steps, micro_batch windows per forward/backward
    pass, accumulated into one batch (0: auto, the whole batch on GPU and at most CPU_MICRO_BATCH
    on CPU, which bounds memory at no cost in speed), Adam at peak lr after warmup_steps (Noam
    decay, never below lr_floor) with decoupled weight_decay (AdamW; 0: plain Adam, as the paper);
    train_dynamics: whether the least-squares linear dynamics (weights, bias, gate) train with the
    flow (False: they keep their fitted values, only the flow learns),
    gradients clipped to +-grad_clip_value and then to norm grad_clip_norm (0 disables either).
    Monitoring: validation NLL every val_every steps on val_windows fixed windows; checkpoints
    every checkpoint_every steps and on the best validation; select_by: what makes a validation
    the best, "nll" (the lowest NLL) or "motion" (MoGlow only: samples of the validation speech at
    each style level must move within 1.5x of its truth's hand speed, acceleration and jerk and
    order the realised style like the requests; the lowest NLL among those that do,
    `moglow.training.motion_check`; among those, one whose realised style IQRs are narrower than
    the gaps between the requests wins first, judged for the channels in iqr_styles (default:
    every computed signal); motion_samples seeded samples per level, each the validation speech
    repeated back to back to at least motion_check_seconds (0: once; the worst pass's kinematics
    count, the style is pooled over the passes); calibrate_temperature: after training, best.pt's
    prior scale at temperature 1 (`sampling_scale`) is set to the one at which its free-running
    samples of the validation speech (as the motion check samples it) move like the truth
    (`MotionCheck.calibrate`; False: 1); baselines
    and root_control runs select by their score alone and are not calibrated); early stop after patience validations without a better one
    (0: run all max_steps); dev_samples BVH samples of
    dev_sample_seconds at each validation (0 disables). System: seed; num_workers data-loader
    processes; threads torch CPU threads (0: torch's default); accelerator (ACCELERATORS), devices
    (auto, -1 for all, a count, or GPU ids "0,1"), num_nodes, precision (PRECISIONS; "auto":
    bf16-mixed on GPUs and CPUs with bfloat16 instructions, else 32-true:
    `moglow.training.precision`) as Lightning takes them (and checks; train checks CUDA GPUs first).

    Baselines (model: moglow, or lstm, cvae, arp: see `moglow.model.baselines` and
    docs/training.md): `baseline`, a BaselineConfig without kind and sizes (hidden, set by the
    flat key baseline_hidden, latent_dim, kl_weight, representation_dim, speech_context,
    dae_noise, smoothing, smoothing_window, smoothing_order; see there), its fields set by flat
    keys (BASELINE_KEYS); dae_steps (arp: the steps that train the denoising autoencoder first;
    0: a third of max_steps, fixed when the run starts). They use tau and lookahead (lstm's
    speech context) and the optimisation fields above; the MoGlow model fields do not apply.
    """

    preset: str = "custom"
    style: tuple[str, ...] = ()
    root_control: bool = False
    moglow: MoGlowConfig = field(default_factory=MoGlowConfig)
    style_overrides: dict[str, dict] = field(default_factory=dict)
    batch_size: int = 60
    micro_batch: int = 0
    window_frames: int = 95
    max_steps: int = 160_000
    lr: float = 1.5e-3
    lr_floor: float = 1.5e-4
    warmup_steps: int = 3000
    weight_decay: float = 0.0
    train_dynamics: bool = True
    grad_clip_value: float = 5.0
    grad_clip_norm: float = 100.0
    val_every: int = 1000
    val_windows: int = 200
    checkpoint_every: int = 5000
    patience: int = 0
    select_by: str = "nll"
    motion_samples: int = 1
    motion_check_seconds: float = 0.0
    iqr_styles: tuple[str, ...] = STYLE_SIGNALS
    calibrate_temperature: bool = False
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
    dae_steps: int = 0
    baseline: BaselineConfig = field(default_factory=BaselineConfig)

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
            "motion_check_seconds",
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
        for channel, settings in self.style_overrides.items():
            unknown = sorted(set(settings) - set(MODEL_FIELDS))
            if unknown:
                raise ConfigError(
                    f"train config: style override of {channel!r}: unknown model field(s) {', '.join(unknown)}; "
                    f"a style channel's runs can set {', '.join(MODEL_FIELDS)}"
                )
        if not self.train_dynamics and self.model == "moglow" and not self.moglow.linear_dynamics:
            raise ConfigError(
                "train config field 'train_dynamics' = False keeps the linear dynamics fixed, but this model "
                "has none: set linear_dynamics=true too, or leave train_dynamics at true"
            )
        if self.model not in MODELS:
            raise ConfigError(f"`model={self.model}`: use one of {', '.join(MODELS)}")
        if self.model != "moglow":
            self.baseline_config(1, 1)  # checks the baseline's kind
            if self.dae_steps < 0 or (self.model == "arp" and self.dae_steps >= self.max_steps):
                raise ConfigError(
                    f"train config field 'dae_steps' = {self.dae_steps}: use 0 (a third of max_steps) "
                    f"or fewer steps than max_steps = {self.max_steps}, so the speech encoder trains too"
                )
            if self.model == "arp" and self.window_frames < self.baseline.speech_context:
                raise ConfigError(
                    f"train config field 'window_frames' = {self.window_frames}: arp needs windows of at least "
                    f"speech_context = {self.baseline.speech_context} frames; raise window_frames or lower "
                    "speech_context"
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

    def model_config(
        self, motion_dim: int, speech_dim: int, style_dim: int, root_dim: int = 0, relative_speech: bool = False
    ) -> MoGlowConfig:
        """The MoGlowConfig of this run for a corpus with the given feature sizes (root_dim:
        its leading root-motion features, given to the model when root_control is set;
        relative_speech: its speech features are relative to each recording's level): `moglow`
        with the style overrides of the run's style channels (`styled`)."""
        moglow = styled(self.moglow, {name: self.style_overrides.get(name, {}) for name in self.style})
        return moglow.sized(motion_dim, speech_dim, style_dim, root_dim if self.root_control else 0, relative_speech)

    def baseline_config(self, motion_dim: int, speech_dim: int) -> BaselineConfig:
        """The BaselineConfig of this run (model lstm, cvae or arp) for the corpus's feature sizes."""
        return self.baseline.sized(self.model, motion_dim, speech_dim, self.tau, self.lookahead)

    def to_dict(self) -> dict:
        """JSON-able form (style as a list; `moglow` and `baseline` as dicts of their choices)."""
        d = asdict(self)
        d.update(style=list(self.style), moglow=self.moglow.choices(), baseline=self.baseline.choices())
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "train config") -> TrainConfig:
        """Inverse of to_dict; also reads the flat form (model and baseline fields beside the
        others, as `--set` takes them and as older runs saved them), old field names
        (`model.config.OLD_NAMES`) and the lists of style channels older runs saved
        (OLD_STYLE_LISTS, as style overrides). Unknown fields raise ConfigError listing the valid ones."""
        d = renamed(d)
        model = {**renamed(d.pop("moglow", {})), **{k: d.pop(k) for k in MODEL_FIELDS if k in d}}
        baseline = {**d.pop("baseline", {}), **{BASELINE_KEYS[k]: d.pop(k) for k in list(d) if k in BASELINE_KEYS}}
        if set(baseline) & set(RUN_FIELDS):
            raise ConfigError(
                f"{source}: baseline: {', '.join(sorted(set(baseline) & set(RUN_FIELDS)))} are set by the run "
                "(model, tau, lookahead) and the corpus; remove them"
            )
        given = d.pop("style_overrides", {})
        if not isinstance(given, dict) or not all(isinstance(v, dict) for v in given.values()):
            raise ConfigError(f"{source}: style_overrides must map style channels to {{model field: value}}")
        overrides = {channel: dict(settings) for channel, settings in given.items()}
        for key, (option, value) in OLD_STYLE_LISTS.items():
            for channel in d.pop(key, ()):
                overrides.setdefault(channel, {})[option] = value
        check_keys({**d, **model}, source)
        return cls(
            **{
                **d,
                **{f.name: tuple(d[f.name]) for f in fields(cls) if f.type.startswith("tuple") and f.name in d},
                "moglow": MoGlowConfig.from_dict(model, source=f"{source}: moglow"),
                "baseline": BaselineConfig.from_dict(baseline, source=f"{source}: baseline"),
                "style_overrides": overrides,
            }
        )


NESTED = ("moglow", "baseline", "style_overrides")  # TrainConfig fields set through other keys
CONFIG_KEYS = tuple(f.name for f in fields(TrainConfig) if f.name not in NESTED) + MODEL_FIELDS + tuple(BASELINE_KEYS)


def key_types() -> dict[str, type]:
    """The type of each flat key (CONFIG_KEYS): int, float, bool, str or tuple[str, ...]."""
    own = typing.get_type_hints(TrainConfig)
    model = typing.get_type_hints(MoGlowConfig)
    baseline = typing.get_type_hints(BaselineConfig)
    return {
        **{k: own[k] for k in CONFIG_KEYS if k in own},
        **{k: model[k] for k in MODEL_FIELDS},
        **{k: baseline[name] for k, name in BASELINE_KEYS.items()},
    }


def styled(moglow: MoGlowConfig, overrides: dict[str, dict]) -> MoGlowConfig:
    """`moglow` with the overrides of a run's style channels ({channel: {field: value}}): those
    turning an option off first, then the others; one turning on an option that builds on
    another (NEEDS) only where that one is on, so a radius run without the speech drive still
    takes a speed channel's scale setting as a no-op. Two channels setting one field to different
    values raise ConfigError."""
    merged: dict = {}
    for channel, settings in overrides.items():
        for key, value in settings.items():
            if key in merged and merged[key][1] != value:
                raise ConfigError(
                    f"style overrides: {merged[key][0]!r} sets {key} = {merged[key][1]} and {channel!r} sets "
                    f"{value}; train these style channels in separate runs, or change one override"
                )
            merged[key] = (channel, value)
    values = {key: value for key, (_, value) in merged.items()}
    moglow = replace(moglow, **{k: v for k, v in values.items() if v is False})
    moglow = replace(moglow, **{k: v for k, v in values.items() if v is not False and k not in NEEDS})
    return replace(
        moglow, **{k: v for k, v in values.items() if v is True and k in NEEDS and getattr(moglow, NEEDS[k])}
    )


def check_keys(d: dict, source: str) -> None:
    """ConfigError naming `source` if `d` has keys that are not flat train config keys (CONFIG_KEYS)."""
    unknown = sorted(set(d) - set(CONFIG_KEYS))
    if unknown:
        raise ConfigError(
            f"{source}: unknown train config field(s) {', '.join(unknown)}; valid: {', '.join(CONFIG_KEYS)}"
        )
