"""User-facing errors. Each message names the file, the field and the fix.

The library speaks of its own arguments and values (`root=walk.csv: ...`), never of command-line
flags; `field` names the argument, and the command line, which prints a MoglowError without a
traceback and exits with status 2, says it by its flag (`moglow.cli.error_message`).
"""


class MoglowError(Exception):
    """Base class of every error a user can fix (bad file, bad option, bad config); field: the
    library argument the message is about (e.g. "root"), or None."""

    def __init__(self, message: str = "", field: str | None = None):
        super().__init__(message)
        self.field = field


class BVHError(MoglowError):
    """A BVH file cannot be read or written."""


class AudioError(MoglowError):
    """A WAV file cannot be read or holds no usable audio."""


class ConfigError(MoglowError):
    """An option, preset or config field is invalid."""


class CorpusError(MoglowError):
    """A data folder or prepared corpus is missing, inconsistent or of another format."""


class CheckpointError(MoglowError):
    """A checkpoint is missing, corrupt or of another format version."""


class StyleError(MoglowError):
    """A style request (name, value, curve) does not fit the model."""


class WriteError(MoglowError):
    """An output file cannot be written (disk full, quota, permissions); the message says what was kept."""


class ExportError(MoglowError):
    """A take cannot be exported (unknown format or units, a missing tool such as Blender)."""


class RetargetError(MoglowError):
    """A retargeting map or target skeleton does not fit (nothing maps, cycles, unknown joints)."""
