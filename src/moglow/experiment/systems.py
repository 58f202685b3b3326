"""The systems of the paper's studies, as data: what `moglow experiment` trains and samples.

A `System` names its model kind (`moglow`, or a baseline `lstm`, `cvae`, `arp` that
`moglow.training.train.train(model=...)` builds), its style channel (the style systems are
sampled at their 15, 50 and 85 % levels), whether it follows a given root path (FB-C) and the
training settings in which it differs from the preset (`settings`, as `--set` takes them; what
differs per style channel is in the preset's style tables).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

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


def select_systems(full_body: bool, names: list[str] | None = None) -> list[System]:
    """The study's systems (the full-body study on a full-body corpus), or those `names`."""
    systems = FULL_BODY if full_body else UPPER_BODY
    if not names:
        return list(systems)
    known = {s.name.lower(): s for s in systems}
    unknown = [n for n in names if n.lower() not in known]
    if unknown:
        raise ConfigError(
            f"`systems={','.join(names)}`: unknown {', '.join(unknown)}; this corpus's study has "
            f"{', '.join(s.name for s in systems)}"
        )
    return [known[n.lower()] for n in names]
