"""The checkpoints a live server offers, loaded once, found by id (m0, m1, ...), file name or stem."""

from __future__ import annotations

from pathlib import Path

from moglow.errors import ConfigError


class LiveModels:
    """Synthesizers of `checkpoints` (paths), one each, loaded when the server starts."""

    def __init__(self, checkpoints: list[str | Path], threads: int | None = None, quantize: bool = False):
        from moglow.synthesis import Synthesizer

        if not checkpoints:
            raise ConfigError("no checkpoint given; name one or more (e.g. run/best.pt)")
        self.paths = [Path(p) for p in checkpoints]
        self.synthesizers = [Synthesizer(p, threads=threads, quantize=quantize) for p in self.paths]

    def names(self, i: int) -> tuple[str, ...]:
        return (f"m{i}", self.paths[i].name, self.paths[i].stem)

    def get(self, name: str | None):
        """The Synthesizer called `name` (None: the only one); ConfigError naming the choices."""
        if name is None and len(self.paths) == 1:
            return self.synthesizers[0]
        for i in range(len(self.paths)):
            if name in self.names(i):
                return self.synthesizers[i]
        choices = ", ".join(f"{self.names(i)[0]} ({self.paths[i].name})" for i in range(len(self.paths)))
        what = "no checkpoint named" if name else "the server offers several checkpoints; name one in"
        raise ConfigError(f"checkpoint: {what} {name!r}; choose one of {choices}")

    def info(self) -> list[dict]:
        """What a client needs to choose and open a stream, per checkpoint."""
        return [
            {
                "id": self.names(i)[0],
                "name": path.name,
                "fps": s.fps,
                "sample_rate": s.speech_config.sample_rate,
                "body": "full" if s.full_body else "upper",
                "root_control": s.given_root,
                "lookahead_seconds": s.lookahead_seconds,
                "quantize": s.quantize,
                "style": {name: s.percentiles.get(name, {}) for name in s.style_names},
                "joints": len(s.pipeline.skeleton.names),
            }
            for i, (path, s) in enumerate(zip(self.paths, self.synthesizers))
        ]
