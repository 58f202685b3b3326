"""A generation request from the API, checked, and the job that runs it: the takes of one
`synthesize_to_dir` call in a new generation folder, with the requested and realised style
signals saved beside them (studio.json)."""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from moglow.errors import ConfigError, StyleError
from moglow.evaluation.style_accuracy import realised_style
from moglow.formats.layout import SYNTHESIS_FEATURES, sample_name
from moglow.motion.bvh import read_bvh
from moglow.studio.jobs import Job
from moglow.studio.models import Model
from moglow.studio.store import Workdir, read_store_file, write_json
from moglow.style import STYLE_SIGNALS
from moglow.synthesis.root_path import ROOT_COLUMNS

MAX_TAKES = 8


def _number(body: Mapping, key: str, default, kind: type, low: float, high: float):
    value = body.get(key, default)
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if kind is int:
        ok = ok and float(value).is_integer()
    if not ok or not low <= value <= high:
        raise ConfigError(f"{key}={value!r}: give a {'whole ' if kind is int else ''}number from {low:g} to {high:g}")
    return kind(value)


def style_value(name: str, value, workdir: Workdir):
    """One channel's request from JSON as `Synthesizer` takes it: a number, 'PCT%' or a
    number as text, {'curve': id} (an uploaded CSV) or {'points': [[time, value], ...]} (a
    drawn curve, kept as a CSV). Other text is refused: it must never be taken as a path."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        text = value.strip()
        try:
            float(text[:-1] if text.endswith("%") else text)
            return text
        except ValueError:
            pass
    if isinstance(value, Mapping) and set(value) == {"curve"}:
        return str(workdir.path("curves", value["curve"], ".csv"))
    if isinstance(value, Mapping) and set(value) == {"points"}:
        return str(workdir.points_table(value["points"], ("time", "value"), f"style {name} curve"))
    raise StyleError(
        f"style {name}={str(value)[:40]!r}: give a number, a percentile such as '85%', "
        "a drawn curve or an uploaded CSV curve"
    )


def root_value(value, workdir: Workdir) -> str | None:
    """The root path of a request: None, {'curve': id} or {'points': [[time, x, z, heading], ...]}."""
    if value is None:
        return None
    if isinstance(value, Mapping) and set(value) == {"curve"}:
        return str(workdir.path("curves", value["curve"], ".csv"))
    if isinstance(value, Mapping) and set(value) == {"points"}:
        return str(workdir.points_table(value["points"], ROOT_COLUMNS, "root path", ConfigError))
    raise ConfigError(
        "root: give a drawn path {'points': [[time, x, z, heading], ...]} or an uploaded CSV {'curve': id}"
    )


class GenerationRequest:
    """A checked request body: {'model', 'speech' (upload id), 'takes', 'seed', 'temperature',
    'style': {channel: value}, 'root'}; MoglowErrors say what to fix."""

    def __init__(self, body, model_of, workdir: Workdir):
        if not isinstance(body, Mapping):
            raise ConfigError("the request body must be a JSON object")
        self.model: Model = model_of(str(body.get("model", "")))
        self.speech_id = str(body.get("speech", ""))
        self.speech = workdir.path("uploads", self.speech_id, ".wav")
        self.takes = _number(body, "takes", 1, int, 1, MAX_TAKES)
        self.seed = _number(body, "seed", 0, int, 0, 2**31 - 1)
        self.temperature = _number(body, "temperature", 1.0, float, 0.0, 10.0)
        style = body.get("style") or {}
        if not isinstance(style, Mapping):
            raise StyleError("style: give an object of channel name to value")
        self.style = {str(k): style_value(str(k), v, workdir) for k, v in style.items()}
        self.root = root_value(body.get("root"), workdir)
        speech = read_store_file(workdir.path("uploads", self.speech_id, ".json"))
        self.speech_name, self.workdir = speech["name"], workdir
        synthesizer = self.model.synthesizer  # what would fail in the queue is refused now
        frames = math.floor(speech["seconds"] * synthesizer.fps + 0.5)  # as speech_features counts them
        synthesizer.style_plan(self.style).frames(0, frames)
        if self.root is not None or synthesizer.given_root:
            synthesizer.root_path(self.root).check_covers(frames)

    def run(self, job: Job) -> dict:
        """Generate the takes into a new generation folder; the job's result: {'generation': id}."""
        generation_id, folder = self.workdir.new_generation()
        synthesizer = self.model.synthesizer
        synthesizer.synthesize_to_dir(
            self.speech,
            folder,
            samples=self.takes,
            seed=self.seed,
            temperature=self.temperature,
            style=self.style,
            root=self.root,
            progress=lambda f: setattr(job, "progress", 0.9 * f),
        )
        write_json(
            folder / "studio.json",
            {
                "id": generation_id,
                "created": time.strftime("%Y-%m-%d %H:%M:%S"),
                "model": self.model.id,
                "model_name": self.model.path.name,
                "speech": self.speech_id,
                "speech_name": self.speech_name,
                "takes": self.takes,
                "seed": self.seed,
                "temperature": self.temperature,
                "style": {
                    k: Path(v).name if isinstance(v, str) and v.endswith(".csv") else v for k, v in self.style.items()
                },
                "fps": synthesizer.fps,
                **style_curves(synthesizer, folder, self.takes),
            },
        )
        return {"generation": generation_id}


def style_curves(synthesizer, folder: Path, takes: int) -> dict:
    """{'seconds', 'requested': {channel: [per frame]}, 'realised': [{channel: [per frame]} per take]}: the
    style input the model was given and, for channels that are computed signals, what each
    take realises (`realised_style`, the 4 s centred signal the model learnt to follow)."""
    requested = np.load(folder / SYNTHESIS_FEATURES)["style"]
    channels = synthesizer.checkpoint.style.get("channels", [])
    computed = [(c["name"], c["source"]) for c in channels if c.get("source") in STYLE_SIGNALS]
    realised = []
    for i in range(takes):
        motion = read_bvh(folder / sample_name(i))
        values = realised_style(motion, [s for _, s in computed], synthesizer.fps) if computed else None
        realised.append({name: np.round(values[:, j], 4).tolist() for j, (name, _) in enumerate(computed)})
    return {
        "seconds": len(requested) / synthesizer.fps,
        "requested": {name: np.round(requested[:, j], 4).tolist() for j, name in enumerate(synthesizer.style_names)},
        "realised": realised,
    }
