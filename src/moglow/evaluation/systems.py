"""The systems of the paper's studies, as data: what `moglow experiment` trains and samples.

A `System` names its model kind (`moglow`, or a baseline `lstm`, `cvae`, `arp` that
`moglow.training.train.train(model=...)` builds), its style channel (the style systems are
sampled at their 15, 50 and 85 % levels) and whether it follows a given root path (FB-C).
"""

from __future__ import annotations

from dataclasses import dataclass

from moglow.errors import ConfigError


@dataclass(frozen=True)
class System:
    """name (as in the paper), model kind, style channel or None, FB-C root control,
    probabilistic (draws differ), the condition it is evaluated as."""

    name: str
    model: str = "moglow"
    style: str | None = None
    root_control: bool = False
    probabilistic: bool = True

    @property
    def levels(self) -> tuple[str, ...]:
        """The requested style levels it is sampled at ("" for none)."""
        return ("15%", "50%", "85%") if self.style else ("",)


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
