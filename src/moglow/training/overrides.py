"""`--set key=value` overrides of a TrainConfig, and the `--style` list."""

from __future__ import annotations

from dataclasses import replace

from moglow.errors import ConfigError
from moglow.model.config import OLD_NAMES
from moglow.training.config import (
    BASELINE_KEYS,
    FLAG_FIELDS,
    MODEL_FIELDS,
    OLD_STYLE_LISTS,
    TrainConfig,
    check_keys,
    key_types,
)

STYLE_PREFIX = "style."  # `style.CHANNEL.FIELD=VALUE`: a model field in the runs with that style channel


def apply_overrides(config: TrainConfig, overrides: list[str]) -> TrainConfig:
    """Apply `key=value` strings (the command line's --set), each value parsed as the field's type;
    the model's and the baseline's fields are flat keys too (`hidden=512`, `baseline_hidden=64`),
    old names read as new (`lstm_layers`); `style.CHANNEL.FIELD=VALUE` sets a style override."""
    types = key_types()
    changes, styles = {}, {}
    for item in overrides:
        key, sep, text = item.partition("=")
        key = OLD_NAMES.get(key.strip(), key.strip())
        if not sep:
            raise ConfigError(f"override {item!r}: expected key=value, e.g. `batch_size=32`")
        if key.startswith(STYLE_PREFIX):
            channel, option = _style_key(item, key)
            styles.setdefault(channel, {})[option] = parse_value(text.strip(), types[option], key)
            continue
        if key in OLD_STYLE_LISTS:
            option, value = OLD_STYLE_LISTS[key]
            raise ConfigError(
                f"override {item!r}: {key} is now a style override per channel: give "
                f"`style.CHANNEL.{option}={str(value).lower()}` for each channel, e.g. "
                f"`style.radius.{option}={str(value).lower()}`"
            )
        check_keys({key: None}, f"override {item!r}")
        if key in FLAG_FIELDS:
            raise ConfigError(
                f"override {item!r}: {key} is an argument of its own: give `{key}={text.strip() or '...'}` "
                "instead (a resumed run keeps the one it was started with)"
            )
        changes[key] = parse_value(text.strip(), types[key], key)
    model = {k: changes.pop(k) for k in MODEL_FIELDS if k in changes}
    baseline = {BASELINE_KEYS[k]: changes.pop(k) for k in list(changes) if k in BASELINE_KEYS}
    merged = {
        c: {**config.style_overrides.get(c, {}), **styles.get(c, {})} for c in {**config.style_overrides, **styles}
    }
    return replace(
        config,
        **changes,
        moglow=replace(config.moglow, **model),
        baseline=replace(config.baseline, **baseline),
        style_overrides=merged,
    )


def _style_key(item: str, key: str) -> tuple[str, str]:
    """(channel, model field) of a `style.CHANNEL.FIELD` key."""
    channel, _, option = key[len(STYLE_PREFIX) :].partition(".")
    if not channel or option not in MODEL_FIELDS:
        raise ConfigError(
            f"override {item!r}: a style override is `style.CHANNEL.FIELD=VALUE` with FIELD a model field "
            f"({', '.join(MODEL_FIELDS)}), e.g. `style.radius.speech_dynamics=false`"
        )
    return channel, option


def parse_style(text: str | list[str] | tuple[str, ...] | None) -> tuple[str, ...]:
    """Style channel names from 'height,speed' (or a sequence of names); empty for None."""
    if text is None:
        return ()
    items = text.split(",") if isinstance(text, str) else list(text)
    names = tuple(n.strip() for n in items if n.strip())
    if len(set(names)) != len(names):
        raise ConfigError(f"`style={','.join(names)}`: a style channel is named twice")
    return names


def parse_value(text: str, kind: type, key: str):
    """Parse an override value as `kind` (int, float, bool, str or tuple[str, ...])."""
    if kind is bool:
        lowered = text.lower()
        if lowered in ("1", "true", "yes", "on"):
            return True
        if lowered in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"`{key}={text}`: expected true or false")
    if kind in (int, float):
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f"`{key}={text}`: expected a number") from None
        if kind is int:
            if not value.is_integer():
                raise ConfigError(f"`{key}={text}`: expected a whole number")
            return int(value)
        return value
    if kind is str:
        return text
    return parse_style(text)
