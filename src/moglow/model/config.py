"""MoGlowConfig: the sizes and choices that define a MoGlow network (saved in checkpoints)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from moglow.errors import ConfigError

CONDITIONERS = ("lstm", "gru", "mlp")
LINEARS = ("lu", "plain")
PRIORS = ("gaussian", "student-t")
FLOW_SPEECH = ("bands", "timing", "none")  # what of each speech frame the flow reads (MoGlowConfig.flow_speech)
TIMING_CHANNELS = 2  # loudness and onset strength per frame (flow_speech = "timing")
SIZES = ("motion_dim", "speech_dim", "style_dim", "given_dim", "speech_level_matched")  # from the corpus (`sized`)
OLD_NAMES = {"lstm_layers": "conditioner_layers"}  # old field name -> name (runs and checkpoints saved before)


@dataclass
class MoGlowConfig:
    """MoGlow hyper-parameters.

    motion_dim, speech_dim, style_dim: feature channels per frame (style_dim 0: speech only, the
    system MG). given_dim: how many leading motion channels are given, not sampled: they join the
    speech as a control (3 for the paper's FB-C, whose root dx, dz, dyaw come first in full-body
    features; 0: every channel is sampled). tau: past poses in the control (frames); lookahead:
    future speech frames r; data_dropout: probability p that a past pose frame is zeroed in
    training; speech_dropout: probability that a frame of the speech window is zeroed in
    training. num_steps: flow steps K; hidden: conditioner width H; conditioner_layers: layers
    per conditioner (recurrent layers of an LSTM or GRU; an MLP's hidden layers). student_t_dof:
    degrees of freedom of the Student-t prior (used when prior="student-t"). linear_dynamics: the
    flow models the residual of a linear prediction of the pose from the tau past poses and the
    style (`moglow.model.dynamics`; for small corpora); dynamics_style_interaction: that
    prediction also takes the products of the style and the past movements (x_{t-k} - x_{t-1}),
    so the style modulates the dynamics (docs/motion-quality.md, "Style interactions"); speech_dynamics:
    the speech's loudness and onset strength at t-1, t, t+1 enter that prediction (with their
    products with the last movement) and scale its residual, so the motion's timing follows the
    speech ("The speech drive"; needs tau >= 2 and lookahead >= 1); dynamics_style_scale: the style
    scales that residual too (a speed request scales the motion's innovations).
    speech_window_centred: each frame's standardised speech window (tau + r + 1 frames) enters the
    control minus its own mean per channel, so a constant per-band offset of the speech (another
    speaker, microphone or loudness) does not move the control off the training distribution.
    flow_speech: what of each speech frame the flow's control reads: "bands" (its standardised
    speech channels, the paper's) or "timing" (two channels: its loudness, the mean of those
    channels, and its onset strength, their mean rise over the frame before in the window): the
    conditioners then hear when and how strongly someone speaks, not how the voice sounds
    (docs/speech.md), or "none" (the flow hears no speech: only the dynamics' drive does, and
    the window holds the given channels alone). The dynamics' drive reads the channels either way.
    speech_level_matched: with speech_dynamics, synthesis shifts a recording's loudness to the
    training speech's speaking level (`MoGlow.match_level`); False when the speech features
    are already relative to each recording's level (`SpeechFeatureConfig.level_range`).

    A training run's config holds one without motion_dim and speech_dim (None): the choices,
    given their feature sizes by `sized` once the corpus is known.
    """

    motion_dim: int | None = None
    speech_dim: int | None = None
    style_dim: int = 0
    given_dim: int = 0
    tau: int = 5
    lookahead: int = 20
    data_dropout: float = 0.4
    speech_dropout: float = 0.0
    num_steps: int = 16
    hidden: int = 800
    conditioner_layers: int = 2
    conditioner: str = "lstm"
    linear: str = "lu"
    prior: str = "gaussian"
    student_t_dof: float = 5.0
    linear_dynamics: bool = False
    dynamics_style_interaction: bool = False
    speech_dynamics: bool = False
    dynamics_style_scale: bool = False
    speech_window_centred: bool = False
    flow_speech: str = "bands"
    speech_level_matched: bool = True

    def __post_init__(self) -> None:
        sized = self.is_sized
        for name in ("tau", "num_steps", "hidden", "conditioner_layers") + (
            ("motion_dim", "speech_dim") if sized else ()
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"model config field {name!r} = {getattr(self, name)}: must be >= 1")
        for name in ("style_dim", "given_dim", "lookahead"):
            if int(getattr(self, name)) < 0:
                raise ConfigError(f"model config field {name!r} = {getattr(self, name)}: must be >= 0")
        if sized and self.pose_dim < 2:
            raise ConfigError(
                f"model config fields motion_dim = {self.motion_dim}, given_dim = {self.given_dim}: "
                "the coupling needs >= 2 sampled channels: give fewer channels or more features"
            )
        if self.flow_speech not in FLOW_SPEECH:
            raise ConfigError(
                f"model config field 'flow_speech' = {self.flow_speech!r}: use one of {', '.join(FLOW_SPEECH)}"
            )
        for name in ("data_dropout", "speech_dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"model config field {name!r} = {getattr(self, name)}: use a value in [0, 1]")
        for name in ("dynamics_style_interaction", "speech_dynamics"):
            if getattr(self, name) and not self.linear_dynamics:
                raise ConfigError(
                    f"model config field {name!r} = True needs linear_dynamics = True "
                    f"(it is part of the linear prediction; without linear dynamics, set {name}=false too)"
                )
        if self.dynamics_style_scale and (not self.speech_dynamics or (sized and not self.style_dim)):
            raise ConfigError(
                "model config field 'dynamics_style_scale' = True needs speech_dynamics = True and a style "
                f"(the style joins the speech drive's scale of the residual; style_dim = {self.style_dim})"
            )
        if self.speech_dynamics and (self.tau < 2 or self.lookahead < 1):
            raise ConfigError(
                f"model config field 'speech_dynamics' = True reads the speech of frames t-2 .. t+1 and the "
                f"movement x_(t-1) - x_(t-2): it needs tau >= 2 and lookahead >= 1 (tau = {self.tau}, "
                f"lookahead = {self.lookahead})"
            )
        if self.student_t_dof <= 0:
            raise ConfigError(f"model config field 'student_t_dof' = {self.student_t_dof}: must be > 0")
        for name, choices in (("conditioner", CONDITIONERS), ("linear", LINEARS), ("prior", PRIORS)):
            if getattr(self, name) not in choices:
                raise ConfigError(
                    f"model config field {name!r} = {getattr(self, name)!r}: use one of {', '.join(choices)}"
                )

    @property
    def is_sized(self) -> bool:
        """Whether motion_dim and speech_dim are set (a network can be built)."""
        return self.motion_dim is not None and self.speech_dim is not None

    def sized(
        self, motion_dim: int, speech_dim: int, style_dim: int = 0, given_dim: int = 0, relative_speech: bool = False
    ) -> MoGlowConfig:
        """This config with the corpus's feature sizes (relative_speech: its speech features are
        relative to each recording's level)."""
        return replace(
            self,
            motion_dim=motion_dim,
            speech_dim=speech_dim,
            style_dim=style_dim,
            given_dim=given_dim,
            speech_level_matched=not relative_speech,
        )

    def choices(self) -> dict:
        """The fields that are not feature sizes, as a JSON-able dict."""
        return {k: v for k, v in asdict(self).items() if k not in SIZES}

    @property
    def dynamics_parts(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The parts of the linear dynamics' context (prediction, scale) that these choices make
        (`moglow.model.dynamics.LinearDynamics`)."""
        style = ("style",) if self.style_dim else ()
        moves = ("style_moves",) if self.dynamics_style_interaction and self.style_dim else ()
        if not self.speech_dynamics:
            return style + moves, ()
        return style + moves + ("drive",), ("drive",) + (style if self.dynamics_style_scale else ())

    @property
    def pose_dim(self) -> int:
        """Sampled channels per frame: motion_dim - given_dim."""
        return self.motion_dim - self.given_dim

    @property
    def external_dim(self) -> int:
        """Channels per frame of the inputs that do not depend on the samples: speech, given."""
        return self.speech_dim + self.given_dim

    @property
    def flow_external_dim(self) -> int:
        """Channels per frame of the external window as the flow reads it (`flow_speech`)."""
        speech = {"bands": self.speech_dim, "timing": TIMING_CHANNELS, "none": 0}[self.flow_speech]
        return speech + self.given_dim

    @property
    def speech_window(self) -> int:
        """Speech frames in one frame's control: t - tau .. t + lookahead."""
        return self.tau + self.lookahead + 1

    @property
    def control_dim(self) -> int:
        """Channels of the control c_t: tau past poses, the speech (and given) window, the style at t."""
        return self.tau * self.pose_dim + self.speech_window * self.flow_external_dim + self.style_dim

    def to_dict(self) -> dict:
        """JSON-able form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict, source: str = "model config") -> MoGlowConfig:
        """Inverse of to_dict (old field names read as their new ones); unknown fields raise
        ConfigError naming `source`."""
        return dataclass_from_dict(cls, renamed(d), source, "model config")


def renamed(d: dict) -> dict:
    """`d` with old field names (OLD_NAMES) as their current ones."""
    return {OLD_NAMES.get(k, k): v for k, v in d.items()}


def dataclass_from_dict(cls, d: dict, source: str, what: str):
    """cls(**d) for a config dataclass; unknown or missing fields raise ConfigError naming
    `source` and listing the valid `what` fields."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ConfigError(f"{source}: unknown {what} field(s) {', '.join(unknown)}; valid: {', '.join(sorted(known))}")
    try:
        return cls(**d)
    except TypeError as exc:
        raise ConfigError(f"{source}: {exc}") from None
