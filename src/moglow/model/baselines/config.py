"""BaselineConfig: the sizes and choices of the paper's baselines (saved in checkpoints)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from moglow.errors import ConfigError
from moglow.model.config import dataclass_from_dict

BASELINES = ("lstm", "cvae", "arp")
SMOOTHING = ("savgol", "none")
RUN_FIELDS = ("kind", "motion_dim", "speech_dim", "tau", "lookahead")  # set from the run and corpus (`sized`)


@dataclass
class BaselineConfig:
    """A baseline network (`kind` lstm, cvae or arp) for motion_dim pose and speech_dim speech
    channels per frame.

    hidden: LSTM units per direction (lstm, cvae) or dense layer width (arp). lstm: speech
    frames t-tau .. t+lookahead in the input of frame t. cvae: latent_dim latent dimensions,
    kl_weight on the KL term of the loss. arp: representation_dim (the denoising autoencoder's
    code), speech_context frames centred on t in the speech encoder's input, dae_noise the
    standard deviation of the Gaussian noise added to the standardised poses the DAE learns to
    clean. Post-processing of sampled motion: smoothing "savgol" (Savitzky-Golay filter of
    smoothing_window frames and polynomial order smoothing_order over each feature channel)
    or "none".

    A training run's config holds one without kind, motion_dim and speech_dim (None): the
    choices, given the run's model kind, tau, lookahead and the corpus's sizes by `sized`.
    """

    kind: str | None = None
    motion_dim: int | None = None
    speech_dim: int | None = None
    hidden: int = 350
    tau: int = 5
    lookahead: int = 20
    latent_dim: int = 2
    kl_weight: float = 1.0
    representation_dim: int = 40
    speech_context: int = 61
    dae_noise: float = 0.1
    smoothing: str = "savgol"
    smoothing_window: int = 9
    smoothing_order: int = 3

    def __post_init__(self) -> None:
        sized = self.is_sized
        if sized and self.kind not in BASELINES:
            raise ConfigError(f"baseline config field 'kind' = {self.kind!r}: use one of {', '.join(BASELINES)}")
        for name in (("motion_dim", "speech_dim") if sized else ()) + (
            "hidden",
            "latent_dim",
            "representation_dim",
            "speech_context",
            "smoothing_window",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"baseline config field {name!r} = {getattr(self, name)}: must be >= 1")
        for name in ("tau", "lookahead", "kl_weight", "dae_noise", "smoothing_order"):
            if getattr(self, name) < 0:
                raise ConfigError(f"baseline config field {name!r} = {getattr(self, name)}: must be >= 0")
        if self.smoothing not in SMOOTHING:
            raise ConfigError(
                f"baseline config field 'smoothing' = {self.smoothing!r}: use one of {', '.join(SMOOTHING)}"
            )
        if self.smoothing == "savgol" and (
            self.smoothing_window % 2 == 0 or self.smoothing_order >= self.smoothing_window
        ):
            raise ConfigError(
                f"baseline config fields smoothing_window = {self.smoothing_window}, smoothing_order = "
                f"{self.smoothing_order}: the Savitzky-Golay window must be odd and longer than the order "
                "(e.g. smoothing_window=9, smoothing_order=3), or use smoothing=none"
            )

    @property
    def is_sized(self) -> bool:
        """Whether kind, motion_dim and speech_dim are set (a network can be built)."""
        return None not in (self.kind, self.motion_dim, self.speech_dim)

    def sized(self, kind: str, motion_dim: int, speech_dim: int, tau: int, lookahead: int) -> BaselineConfig:
        """This config for a run of `kind` with tau past poses and lookahead speech frames, on a
        corpus of motion_dim pose and speech_dim speech channels per frame."""
        return replace(self, kind=kind, motion_dim=motion_dim, speech_dim=speech_dim, tau=tau, lookahead=lookahead)

    def choices(self) -> dict:
        """The fields a training run sets (not RUN_FIELDS), as a JSON-able dict."""
        return {k: v for k, v in asdict(self).items() if k not in RUN_FIELDS}

    given_dim = 0  # as MoGlowConfig: no motion channels are given (synthesis and checkpoints ask)

    @property
    def context(self) -> tuple[int, int]:
        """(before, after): speech frames the prediction of frame t needs before and after t."""
        if self.kind == "lstm":
            return self.tau, self.lookahead
        if self.kind == "arp":
            before = (self.speech_context - 1) // 2
            return before, self.speech_context - 1 - before
        return 0, 0  # cvae: bidirectional over the whole sequence

    def to_dict(self) -> dict:
        """JSON-able form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict, source: str = "baseline config") -> BaselineConfig:
        """Inverse of to_dict; unknown fields raise ConfigError naming `source`."""
        return dataclass_from_dict(cls, d, source, "baseline config")
