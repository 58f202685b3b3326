"""What a synthesis call samples: one value shared by offline synthesis and streams."""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch

from moglow.errors import ConfigError
from moglow.limits import MAX_SEED, number, whole
from moglow.synthesis.root_path import RootPath
from moglow.synthesis.style import StyleValue

MAX_TEMPERATURE = 10.0


@dataclass(frozen=True)
class Request:
    """samples: how many sequences (one batch); seed: sample i draws its noise from a
    torch.Generator seeded with seed + i; temperature: the prior's scale (1 samples the model as
    trained, 0 its mode); style: {channel: "85%" | value | "curve.csv" | (T,) array}, unlisted
    channels at their 50th percentile; root: the path an FB-C model follows (a CSV of
    time,x,z,heading rows, a BVH or a RootPath), None for the others. ConfigError for a bad
    samples or temperature."""

    samples: int = 1
    seed: int = 0
    temperature: float = 1.0
    style: Mapping[str, StyleValue] | None = None
    root: str | Path | RootPath | None = None

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, numbers.Integral) or self.samples < 1:
            raise ConfigError(f"samples={self.samples!r}: ask for a whole number of samples, at least 1")
        last = MAX_SEED - self.samples + 1  # sample i draws with seed + i
        whole(self.seed, "seed", 0, last, "a seed is a whole number such as 0 or 1234 (sample i uses seed + i)")
        number(
            self.temperature,
            "temperature",
            0.0,
            MAX_TEMPERATURE,
            "1 samples the model as trained, 0 its mode; beyond a few the samples are the prior's noise",
        )

    @classmethod
    def of(cls, fields: Mapping) -> Request:
        """The request of keyword arguments (a synthesis call's); ConfigError naming unknown ones."""
        unknown = sorted(set(fields) - set(cls.__dataclass_fields__))
        if unknown:
            raise ConfigError(
                f"unknown synthesis option(s) {', '.join(unknown)}; use {', '.join(cls.__dataclass_fields__)}"
            )
        return cls(**fields)

    def generators(self, device: torch.device | str = "cpu") -> list[torch.Generator]:
        """One generator per sample, sample i's seeded with seed + i."""
        return [torch.Generator(device=device).manual_seed(int(self.seed) + i) for i in range(int(self.samples))]

    @property
    def seeds(self) -> list[int]:
        """The seed of each sample."""
        return [int(self.seed) + i for i in range(int(self.samples))]
