"""Small frozen dataclass configs read from JSON objects and from the command line's
`KEY=VALUE` items (`--speech`, `--augment`): unknown keys are refused, values read as JSON."""

from __future__ import annotations

import dataclasses
import json

from moglow.errors import ConfigError
from moglow.formats.jsonfile import loads


def config_from_dict(cls, d, what: str):
    """`cls(**d)` for a dataclass `cls`; missing keys take their defaults, unknown keys and a
    `d` that is not a dict are a ConfigError starting with `what` (e.g. 'speech feature config')."""
    if not isinstance(d, dict):
        raise ConfigError(f"{what} must be a JSON object, got {type(d).__name__}")
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ConfigError(f"{what}: unknown key(s) {', '.join(map(repr, unknown))}; known keys: {', '.join(known)}")
    return cls(**d)


def settings_dict(items: list[str], what: str, example: str, values: str) -> dict:
    """{key: JSON value} of `key=value` items; a ConfigError names a malformed item, starting
    with `what` (e.g. 'speech feature setting') and offering `example` and the `values` allowed."""
    d: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep:
            raise ConfigError(f"{what} {item!r}: expected key=value, e.g. `{example}`")
        try:
            d[key.strip()] = loads(text.strip())
        except json.JSONDecodeError:
            raise ConfigError(f"{what} {item!r}: the value must be {values}") from None
    return d
