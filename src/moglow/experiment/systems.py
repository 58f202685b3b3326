"""The systems of the paper's studies, as data: what `moglow experiment` trains and samples.

A `System` names its model kind (`moglow`, or a baseline `lstm`, `cvae`, `arp` that
`moglow.training.train.train(model=...)` builds), its style channel (the style systems are
sampled at their 15, 50 and 85 % levels), whether it follows a given root path (FB-C) and the
training settings in which it differs from the preset (`settings`, as `--set` takes them; what
differs per style channel is in the preset's style tables).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

from moglow.errors import ConfigError


@dataclass(frozen=True)
class System:
    """name (as in the paper), model kind, style channel or None, FB-C root control,
    probabilistic (draws differ), settings: {key: value} training overrides on top of the preset
    (e.g. {"speech_dynamics": "false"})."""

    name: str
    model: str = "moglow"
    style: str | None = None
    root_control: bool = False
    probabilistic: bool = True
    settings: Mapping[str, str] = field(default_factory=dict)

    @property
    def levels(self) -> tuple[str, ...]:
        """The requested style levels it is sampled at ("" for none)."""
        return ("15%", "50%", "85%") if self.style else ("",)

    @property
    def table_level(self) -> str:
        """The level of its row in the tables: 50 % for a style system."""
        return "50%" if self.style else ""

    def folder(self, level: str) -> str:
        """The name of its sample folder at `level` (e.g. MG-H_15)."""
        return f"{self.name}_{level.rstrip('%')}" if level else self.name

    def overrides(self) -> list[str]:
        """`settings` as train's `key=value` overrides."""
        return [f"{key}={value}" for key, value in self.settings.items()]


UPPER_BODY = (
    System("MG"),
    System("MG-H", style="height"),
    System("MG-V", style="speed"),
    System("MG-R", style="radius"),
    System("MG-S", style="symmetry"),
    System("LSTM", model="lstm", probabilistic=False),
    System("CVAE", model="cvae"),
    System("ARP", model="arp", probabilistic=False),
)
FULL_BODY = (System("FB-U"), System("FB-C", root_control=True))


CONDITIONS = ("GT", "MM", "mean-pose")  # the report's reference groups beside the systems'
VARIANT = re.compile(r"(?P<name>[A-Za-z0-9][A-Za-z0-9_-]*)=(?P<base>[^:]+):(?P<settings>.+)")


def select_systems(full_body: bool, names: list[str] | None = None, variants: Sequence[str] = ()) -> list[System]:
    """The study's systems (the full-body study on a full-body corpus), or those `names`, followed
    by the `variants` (`variant`)."""
    systems = FULL_BODY if full_body else UPPER_BODY
    chosen = _named(systems, names) if names else list(systems)
    taken = {s.name.lower() for s in systems} | {c.lower() for c in CONDITIONS}  # chosen or not: runs/NAME
    for text in variants:
        chosen.append(variant(text, systems))
        if chosen[-1].name.lower() in taken:
            raise ConfigError(f"`--variant {text}`: the name {chosen[-1].name} is taken; give the variant another")
        taken.add(chosen[-1].name.lower())
    return chosen


def variant(text: str, systems=UPPER_BODY) -> System:
    """The system NAME of "NAME=BASE:KEY=VALUE,KEY=VALUE": BASE (one of `systems`) trained with
    these settings on top of its own (e.g. "MG-D=MG:flow_speech=none,train_dynamics=false"); the
    experiment's `--set` overrides come after them, for every system alike."""
    match = VARIANT.fullmatch(text.strip())
    pairs = [p.partition("=") for p in match["settings"].split(",")] if match else []
    if not match or not pairs or any(not k.strip() or not sep or not v.strip() for k, sep, v in pairs):
        raise ConfigError(
            f"`--variant {text}`: write NAME=BASE:KEY=VALUE[,KEY=VALUE...], e.g. "
            "MG-D=MG:flow_speech=none,train_dynamics=false (NAME: letters, digits, - and _)"
        )
    base = {s.name.lower(): s for s in systems}.get(match["base"].strip().lower())
    if base is None:
        raise ConfigError(
            f"`--variant {text}`: unknown base {match['base'].strip()}; this corpus's study has "
            f"{', '.join(s.name for s in systems)}"
        )
    settings = {**base.settings, **{k.strip(): v.strip() for k, _, v in pairs}}
    return replace(base, name=match["name"], settings=settings)


def _named(systems, names: list[str]) -> list[System]:
    """The `systems` called `names` (any case), in the order of `names`."""
    known = {s.name.lower(): s for s in systems}
    unknown = [n for n in names if n.lower() not in known]
    if unknown:
        raise ConfigError(
            f"`systems={','.join(names)}`: unknown {', '.join(unknown)}; this corpus's study has "
            f"{', '.join(s.name for s in systems)}"
        )
    return [known[n.lower()] for n in names]
