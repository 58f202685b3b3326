"""Seeds and generators: every random draw in `moglow.flows` takes one of these."""

from __future__ import annotations

import torch

Seed = int | torch.Generator | None


def as_generator(seed: Seed) -> torch.Generator | None:
    """A CPU generator seeded with `seed`, the generator itself, or None (torch's global RNG)."""
    if isinstance(seed, int):
        return torch.Generator().manual_seed(seed)
    return seed
