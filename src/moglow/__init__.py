"""moglow: speech-driven, style-controllable gesture synthesis with normalising flows."""

from moglow.errors import MoglowError

__version__ = "0.1.0"
__all__ = ["MoglowError", "__version__"]
