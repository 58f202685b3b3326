"""The studio's models: checkpoints loaded once into Synthesizers, with what `moglow inspect`
says of each."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from moglow.describe import describe_path
from moglow.errors import ConfigError
from moglow.synthesis import Synthesizer

SLIDER_PERCENTILES = ("5", "15", "50", "85", "95")


@dataclass
class Model:
    """One loaded checkpoint: its id in the API ('m0', 'm1', ...), file and synthesizer."""

    id: str
    path: Path
    synthesizer: Synthesizer
    inspect: str

    def info(self) -> dict:
        """The model as the API shows it: style channels with their saved training percentiles
        (signal units), body (upper or full), root control, frame rate and the inspect text. Its
        name is the run folder and file (`run-a/best.pt`), so that two runs' best.pt differ."""
        s = self.synthesizer
        channels = [
            {
                "name": name,
                "percentiles": {q: v for q, v in s.percentiles.get(name, {}).items() if q in SLIDER_PERCENTILES},
            }
            for name in s.style_names
        ]
        return {
            "id": self.id,
            "name": f"{self.path.parent.name}/{self.path.name}" if self.path.parent.name else self.path.name,
            "path": str(self.path),
            "fps": s.fps,
            "body": "full" if s.full_body else "upper",
            "root_control": s.given_root,
            "lookahead_seconds": s.lookahead_seconds,
            "sample_rate": s.speech_config.sample_rate,
            "style": channels,
            "inspect": self.inspect,
        }


class ModelCatalog:
    """Checkpoints loaded once (each a Synthesizer kept in memory), by id."""

    def __init__(self, checkpoints: list[str | Path], threads: int | None = None):
        if not checkpoints:
            raise ConfigError(
                "no checkpoint given; name one or more (e.g. run/best.pt), or put .pt files in the `workdir` folder"
            )
        self.models = {}
        for i, path in enumerate(checkpoints):
            path = Path(path)
            model = Model(f"m{i}", path, Synthesizer(path, threads=threads), describe_path(path))
            self.models[model.id] = model

    def get(self, model_id: str) -> Model:
        """The model of an id; ConfigError naming the ids there are."""
        if model_id not in self.models:
            raise ConfigError(f"model {model_id!r}: no such model; choose one of {', '.join(self.models)}")
        return self.models[model_id]

    def info(self) -> list[dict]:
        return [m.info() for m in self.models.values()]

    def live_lookup(self, model_id: str | None) -> Synthesizer:
        """The Synthesizer a live stream's open message names by id (None: the only model)."""
        if model_id is None and len(self.models) == 1:
            return next(iter(self.models.values())).synthesizer
        if model_id is None:
            raise ConfigError(f"checkpoint: the studio offers several models; name one of {', '.join(self.models)}")
        return self.get(model_id).synthesizer
