"""MoGlow: the conditional recurrent flow over poses (config, control layout, sampling)."""

from moglow.model.config import MoGlowConfig
from moglow.model.moglow import MoGlow

__all__ = ["MoGlow", "MoGlowConfig"]
