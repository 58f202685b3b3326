"""The live protocol's messages (docs/serve.md): parsing what a client sends, the close codes.

A client sends text messages (JSON objects with a "type") and binary messages (PCM audio).
Everything a client gets wrong raises `ProtocolError`, whose `code` is the WebSocket close code
that ends that stream and whose message (the reason) says what was wrong and how to fix it.
"""

from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from moglow.errors import MoglowError

# close codes (RFC 6455 section 7.4.1, and 4000-4999 for the application)
NORMAL = 1000  # the stream ended: every frame was sent after the client's end message
UNSUPPORTED = 1003  # a message of the wrong kind (audio before the open message)
INVALID = 1007  # a message that does not parse (not JSON, PCM of a partial sample, NaN)
POLICY = 1008  # out of order, idle for too long, a reader too slow, a refused Host or Origin
TOO_BIG = 1009  # a message over the size limit
INTERNAL = 1011  # a fault of the server (its terminal shows the details)
BUSY = 1013  # the server holds its maximum of streams: try again later
BAD_REQUEST = 4400  # a field of the open or style message does not fit the model

ENCODINGS = {"int16": np.dtype("<i2"), "float32": np.dtype("<f4")}
FRAME_FORMATS = ("binary", "json")
MAX_REASON_BYTES = 123  # a close frame's reason, in UTF-8 (RFC 6455)
MAX_POINTS = 100_000  # rows of a style curve or root path
MAX_RAMP_SECONDS = 60.0


class ProtocolError(MoglowError):
    """A client's message that ends its stream with close code `code`."""

    def __init__(self, message: str, code: int = BAD_REQUEST):
        super().__init__(message)
        self.code = code


def close_reason(message: str) -> str:
    """`message` cut to fit a close frame (123 UTF-8 bytes; the error message before the close
    holds it whole)."""
    data = message.encode()
    if len(data) <= MAX_REASON_BYTES:
        return message
    return data[: MAX_REASON_BYTES - 3].decode(errors="ignore") + "..."


@dataclass(frozen=True)
class OpenRequest:
    """A stream's settings, from its open message.

    checkpoint: the model's id, file name or stem (None: the server's only model); sample_rate:
    of the audio, Hz; encoding: 'int16' or 'float32' little-endian mono PCM; frames: 'binary' or
    'json'; seed, temperature: as `moglow synthesize`; style: {channel: value | "85%" | points
    (N, 2) of (seconds, value)}; root: points (N, 4) of (seconds, x, z, heading degrees), FB-C
    models only; speech_level: the speaking level (log-mel nats, `moglow inspect` of a recording
    from the same microphone) that relative-level models take the speech against (None: the
    stream estimates it as the audio arrives)."""

    checkpoint: str | None = None
    sample_rate: int | None = None
    encoding: str = "int16"
    frames: str = "binary"
    seed: int = 0
    temperature: float = 1.0
    style: dict = field(default_factory=dict)
    root: np.ndarray | None = None
    speech_level: float | None = None

    def stream_options(self) -> dict:
        """The keyword arguments of `Synthesizer.stream` this request sets (style and root are
        resolved by the stream itself)."""
        return {
            "sample_rate": self.sample_rate,
            "seed": self.seed,
            "temperature": self.temperature,
            "speech_level": self.speech_level,
        }


def parse_json(text: str) -> dict:
    """A text message as a JSON object with a string "type"."""
    try:
        message = json.loads(text)
    except ValueError as e:
        raise ProtocolError(
            f'a text message is not JSON ({e}); send a JSON object such as {{"type": "end"}}', INVALID
        ) from None
    if not isinstance(message, dict) or not isinstance(message.get("type"), str):
        raise ProtocolError('a text message must be a JSON object with a "type" (open, style or end)', INVALID)
    return message


def _check_fields(message: dict, allowed: tuple[str, ...]) -> None:
    unknown = sorted(set(message) - set(allowed) - {"type"})
    if unknown:
        raise ProtocolError(
            f"{message['type']} message: unknown field(s) {', '.join(unknown)}; the fields are {', '.join(allowed)}"
        )


def _number(value, name: str, low: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ProtocolError(f"{name}={json.dumps(value)}: give a finite number")
    if low is not None and value < low:
        raise ProtocolError(f"{name}={value}: give a number >= {low:g}")
    return float(value)


def _integer(value, name: str, low: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or (low is not None and value < low):
        bound = "" if low is None else f" >= {low}"
        raise ProtocolError(f"{name}={json.dumps(value)}: give a whole number{bound}")
    return value


def parse_points(value, columns: tuple[str, ...], name: str) -> np.ndarray:
    """Rows (N, len(columns)) float64 of a JSON list of [time, ...] rows, times in seconds
    increasing strictly from at most 0."""
    if isinstance(value, dict) and set(value) == {"points"}:
        value = value["points"]
    layout = f"[[{', '.join(columns)}], ...]"
    if not isinstance(value, list) or not 1 <= len(value) <= MAX_POINTS:
        raise ProtocolError(f"{name}: give 1 to {MAX_POINTS} rows {layout} (time in seconds)")
    for row in value:
        if not isinstance(row, list) or len(row) != len(columns):
            raise ProtocolError(
                f"{name}: the row {json.dumps(row)[:40]} is not {len(columns)} numbers; give rows {layout}"
            )
        for cell in row:
            _number(cell, name)
    rows = np.array(value, dtype=np.float64)
    if (np.diff(rows[:, 0]) <= 0).any():
        raise ProtocolError(f"{name}: the times must increase strictly from row to row")
    return rows


def parse_open(message: dict) -> OpenRequest:
    """The open message's settings (see `OpenRequest`)."""
    if message["type"] != "open":
        raise ProtocolError(
            f'a {message["type"]!r} message before the stream is open; the first message is {{"type": "open", ...}}',
            POLICY,
        )
    _check_fields(message, tuple(OpenRequest.__dataclass_fields__))
    fields = {}
    if message.get("checkpoint") is not None:
        if not isinstance(message["checkpoint"], str):
            raise ProtocolError("checkpoint: give the model's id (m0) or file name as a string")
        fields["checkpoint"] = message["checkpoint"]
    if message.get("sample_rate") is not None:
        fields["sample_rate"] = _integer(message["sample_rate"], "sample_rate", 1000)
    for name, choices in (("encoding", tuple(ENCODINGS)), ("frames", FRAME_FORMATS)):
        if name in message:
            if message[name] not in choices:
                raise ProtocolError(f"{name}={json.dumps(message[name])}: use one of {', '.join(choices)}")
            fields[name] = message[name]
    if "seed" in message:
        fields["seed"] = _integer(message["seed"], "seed", 0)
    if "temperature" in message:
        fields["temperature"] = _number(message["temperature"], "temperature", 0.0)
    if "style" in message:
        fields["style"] = parse_style(message["style"], curves=True)
    if message.get("root") is not None:
        fields["root"] = parse_points(message["root"], ("time", "x", "z", "heading"), "root")
    if message.get("speech_level") is not None:
        fields["speech_level"] = _number(message["speech_level"], "speech_level")
    return OpenRequest(**fields)


def parse_style(style, curves: bool) -> dict:
    """{channel: number | "85%" | rows (N, 2)} of a JSON object (rows only when `curves`)."""
    if not isinstance(style, dict):
        raise ProtocolError('style: give an object of channel to value, e.g. {"height": "85%"}')
    parsed = {}
    for name, value in style.items():
        if isinstance(value, str) and value.strip().endswith("%"):
            parsed[name] = value.strip()
        elif curves and isinstance(value, (list, dict)):
            parsed[name] = parse_points(value, ("time", "value"), f"style {name}")
        elif isinstance(value, numbers.Real) and not isinstance(value, bool):
            parsed[name] = _number(value, f"style {name}")
        else:
            curve = ' or a curve {"points": [[time, value], ...]}' if curves else ""
            raise ProtocolError(f'style {name}={json.dumps(value)[:40]}: give a number, a percentile ("85%"){curve}')
    return parsed


@dataclass(frozen=True)
class StyleUpdate:
    """New style values {channel: number | "85%"}, reached `ramp_seconds` after the next frame."""

    style: dict
    ramp_seconds: float = 0.5


def parse_style_update(message: dict) -> StyleUpdate:
    _check_fields(message, ("style", "ramp_seconds"))
    if "style" not in message:
        raise ProtocolError('style message: give "style", e.g. {"type": "style", "style": {"height": "85%"}}')
    ramp = _number(message.get("ramp_seconds", 0.5), "ramp_seconds", 0.0)
    if ramp > MAX_RAMP_SECONDS:
        raise ProtocolError(f"ramp_seconds={ramp:g}: give at most {MAX_RAMP_SECONDS:g} s")
    return StyleUpdate(parse_style(message["style"], curves=False), ramp)


def pcm_samples(data: bytes, encoding: str) -> np.ndarray:
    """Float32 samples (n,) in [-1, 1] of a binary audio message (int16 divided by 32768)."""
    dtype = ENCODINGS[encoding]
    if len(data) % dtype.itemsize:
        raise ProtocolError(
            f"an audio message of {len(data)} bytes is not a whole number of {encoding} samples "
            f"({dtype.itemsize} bytes each); send whole samples",
            INVALID,
        )
    samples = np.frombuffer(data, dtype=dtype)
    if encoding == "int16":
        return samples.astype(np.float32) / np.float32(32768.0)
    if not np.isfinite(samples).all():
        raise ProtocolError("an audio message holds NaN or infinite float32 samples; send finite samples", INVALID)
    return samples.astype(np.float32)
