"""The training presets: one TOML file per recipe in this folder, read into a TrainConfig.

A file holds flat TrainConfig keys as `--set` takes them (`hidden = 256`), and a table per style
channel of the model fields set in the runs that control it (`[style.radius]`, `speech_dynamics
= false`). The preset's name is the file's name. `base = "cpu-small"` starts from another
preset of this folder: the file then holds only what it changes (style tables merge per key).
"""

from __future__ import annotations

import sys
from pathlib import Path

from moglow.errors import ConfigError
from moglow.style.signals import STYLE_SIGNALS
from moglow.training.config import FLAG_FIELDS, MODEL_FIELDS, TrainConfig, check_keys, key_types

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

FOLDER = Path(__file__).parent


def load_preset(path: str | Path) -> TrainConfig:
    """The TrainConfig of the preset file at `path`; ConfigError naming the file and the key for
    what it cannot hold."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"preset file {path}: unreadable ({e}); fix the file or give another preset") from None
    data = _with_base(data, path)
    styles = data.pop("style", {})
    for key in data:
        if key in FLAG_FIELDS:
            raise ConfigError(
                f"preset file {path}: `{key}` cannot be set in a preset (the preset's name is its file name; "
                "style and model are train's own arguments); remove it"
            )
    check_keys(data, f"preset file {path}")
    types = key_types()
    settings = {key: _typed(value, types[key], f"preset file {path}: {key}") for key, value in data.items()}
    if not isinstance(styles, dict) or not all(isinstance(table, dict) for table in styles.values()):
        raise ConfigError(f"preset file {path}: `style` must be tables of model fields per channel, e.g. [style.speed]")
    unknown = sorted(set(styles) - set(STYLE_SIGNALS))
    if unknown:
        raise ConfigError(
            f"preset file {path}: [style.{unknown[0]}]: unknown style channel; use one of {', '.join(STYLE_SIGNALS)}"
        )
    overrides = {}
    for channel, table in styles.items():
        where = f"preset file {path}: [style.{channel}]"
        wrong = sorted(set(table) - set(MODEL_FIELDS))
        if wrong:
            raise ConfigError(f"{where}: unknown model field(s) {', '.join(wrong)}; valid: {', '.join(MODEL_FIELDS)}")
        overrides[channel] = {key: _typed(value, types[key], f"{where}: {key}") for key, value in table.items()}
    return TrainConfig.from_dict(
        {**settings, "preset": path.stem, "style_overrides": overrides}, source=f"preset file {path}"
    )


def _with_base(data: dict, path: Path, seen: tuple[str, ...] = ()) -> dict:
    """The TOML table `data` of the preset file `path` on top of its `base` preset's (recursively)."""
    base = data.pop("base", None)
    if base is None:
        return data
    source = FOLDER / f"{base}.toml"
    if not isinstance(base, str) or not source.is_file() or base in seen + (path.stem,):
        raise ConfigError(
            f"preset file {path}: base = {base!r}: give another preset of {FOLDER} by name "
            f"({', '.join(p.stem for p in sorted(FOLDER.glob('*.toml')))}), without cycles"
        )
    under = _with_base(tomllib.loads(source.read_text(encoding="utf-8")), source, seen + (path.stem,))
    styles = {**under.pop("style", {})}
    for channel, table in data.pop("style", {}).items():
        styles[channel] = {**styles.get(channel, {}), **table}
    return {**under, **data, **({"style": styles} if styles else {})}


def _typed(value, kind: type, where: str):
    """`value` as read from TOML checked to be of `kind` (int, float, bool, str, tuple[str, ...]);
    whole numbers are taken for floats."""
    ok = {
        bool: isinstance(value, bool),
        int: isinstance(value, int) and not isinstance(value, bool),
        float: isinstance(value, (int, float)) and not isinstance(value, bool),
        str: isinstance(value, str),
    }.get(kind, isinstance(value, list) and all(isinstance(v, str) for v in value))
    if not ok:
        expected = {bool: "true or false", int: "a whole number", float: "a number", str: 'a "string"'}
        raise ConfigError(f"{where} = {value!r}: expected {expected.get(kind, 'a list of names')}")
    return float(value) if kind is float else value


PRESETS: dict[str, TrainConfig] = {path.stem: load_preset(path) for path in sorted(FOLDER.glob("*.toml"))}


def preset_config(name: str) -> TrainConfig:
    """The TrainConfig of preset `name` (ConfigError listing the presets otherwise)."""
    if name not in PRESETS:
        raise ConfigError(f"unknown training preset {name!r}; use one of {', '.join(PRESETS)}")
    return PRESETS[name]
