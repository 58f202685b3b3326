"""A Python client of `moglow serve` (docs/serve.md); needs numpy and websockets only.

    from moglow.serve.client import LiveClient
    with LiveClient("ws://127.0.0.1:8765/stream", sample_rate=16000, style={"height": "85%"}) as live:
        live.send_audio(chunk)            # float32 in [-1, 1] or int16, mono, any length
        for frame in live.poll():         # the frames ready so far
            apply(frame.root, frame.rotations)
        live.style({"height": "15%"})
        rest = live.end()                 # the last frames, after the end of the audio

`stream_wav` plays a whole recording through a server (as if live when `realtime`). A server
beyond loopback asks for its token: `LiveClient(url, token=...)` (default: $MOGLOW_TOKEN) sends
it as the header `Authorization: Bearer TOKEN`; a `?token=` in the url works as well.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass

import numpy as np

from moglow.errors import MoglowError
from moglow.serve.frames import decode_binary


class LiveError(MoglowError):
    """The server closed the stream: `code` (docs/serve.md) and its message."""

    def __init__(self, message: str, code: int | None = None):
        super().__init__(message)
        self.code = code


@dataclass
class Frame:
    """One pose frame: index (model frames from the start), root position (3,) BVH units,
    joint rotations (J, 4) quaternions (x, y, z, w), local, in the skeleton's joint order."""

    index: int
    root: np.ndarray
    rotations: np.ndarray


class LiveClient:
    """One stream. Fields of the open message as keyword arguments (checkpoint, sample_rate,
    encoding, frames, seed, temperature, style, root); `skeleton` holds the server's first
    message once connected. token: the server's token (default: $MOGLOW_TOKEN; None for a
    server without one), sent in the Authorization header."""

    def __init__(
        self,
        url: str = "ws://127.0.0.1:8765/stream",
        open_timeout: float = 30.0,
        token: str | None = None,
        **fields,
    ):
        self.url, self.open_timeout = url, open_timeout
        self.shown = url.split("?")[0]  # for messages: never a ?token=
        self.token = token if token is not None else os.environ.get("MOGLOW_TOKEN") or None  # moglow.access.TOKEN_ENV
        self.fields = {"type": "open", **{k: v for k, v in fields.items() if v is not None}}
        if "root" in self.fields:
            self.fields["root"] = np.asarray(self.fields["root"], dtype=float).tolist()
        self.encoding = self.fields.get("encoding", "int16")
        self.socket = None
        self.skeleton: dict | None = None
        self.ended = False

    def __enter__(self) -> LiveClient:
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.close()

    def connect(self) -> LiveClient:
        from websockets.exceptions import InvalidStatus
        from websockets.sync.client import connect

        self._exit = contextlib.ExitStack()
        headers = {"Authorization": f"Bearer {self.token}"} if self.token else None
        try:
            self.socket = self._exit.enter_context(
                connect(self.url, open_timeout=self.open_timeout, max_size=None, additional_headers=headers)
            )
        except InvalidStatus as e:
            status = e.response.status_code
            try:
                why = json.loads(e.response.body)["error"]
            except (ValueError, KeyError, TypeError):
                why = f"HTTP {status}"
            raise LiveError(f"{self.shown}: the server refused the connection ({why})", status) from None
        self.socket.send(json.dumps(self.fields))
        first = self._message(self.open_timeout)
        if not isinstance(first, dict) or first.get("type") != "skeleton":
            raise LiveError(f"{self.shown}: expected the skeleton message first, got {str(first)[:80]}")
        self.skeleton = first
        return self

    def close(self) -> None:
        if self.socket is not None:
            self._exit.close()

    def send_audio(self, samples: np.ndarray) -> None:
        """Mono samples: float in [-1, 1] (sent as the stream's encoding) or int16."""
        samples = np.asarray(samples)
        if self.encoding == "int16" and samples.dtype != np.int16:
            samples = np.clip(np.round(samples * 32768.0), -32768, 32767).astype(np.int16)
        dtype = "<i2" if self.encoding == "int16" else "<f4"
        self.socket.send(samples.astype(dtype).tobytes())

    def style(self, values: dict, ramp_seconds: float = 0.5) -> None:
        """New style values {channel: number | "85%"}, reached ramp_seconds after the next frame."""
        self.socket.send(json.dumps({"type": "style", "style": values, "ramp_seconds": ramp_seconds}))

    def poll(self, timeout: float = 0.0) -> list[Frame]:
        """The frames that have arrived (waiting up to `timeout` seconds for the first)."""
        frames = []
        while not self.ended:
            message = self._message(timeout if not frames else 0.0)
            if message is None:
                break
            if isinstance(message, Frame):
                frames.append(message)
        return frames

    def end(self, timeout: float = 60.0) -> list[Frame]:
        """Say the audio has ended; the frames until the server's end message."""
        self.socket.send(json.dumps({"type": "end"}))
        frames = []
        while not self.ended:
            message = self._message(timeout)
            if message is None:
                raise LiveError(f"{self.shown}: no end message within {timeout:g} s")
            if isinstance(message, Frame):
                frames.append(message)
        return frames

    def _message(self, timeout: float):
        """The next message: a Frame, a dict (JSON), or None when none came within timeout."""
        from websockets.exceptions import ConnectionClosed

        try:
            data = self.socket.recv(timeout=timeout)
        except TimeoutError:
            return None
        except ConnectionClosed as e:
            raise LiveError(
                f"{self.shown}: the server closed the stream ({e})", getattr(e.rcvd, "code", None)
            ) from None
        if isinstance(data, bytes):
            return Frame(*decode_binary(data, len(self.skeleton["joints"])))
        message = json.loads(data)
        if message.get("type") == "frame":
            rotations = np.asarray(message["rotations"], np.float32)
            return Frame(message["frame"], np.asarray(message["root"], np.float32), rotations)
        if message.get("type") == "error":
            raise LiveError(message["message"], message["code"])
        if message.get("type") == "end":
            self.ended = True
        return message


def stream_wav(
    url: str, samples: np.ndarray, sample_rate: int, chunk_seconds: float = 0.02, realtime: bool = False, **fields
) -> tuple[dict, list[Frame]]:
    """(skeleton message, every frame) of mono `samples` sent in chunks, paced as spoken when
    `realtime`."""
    frames = []
    with LiveClient(url, sample_rate=sample_rate, **fields) as live:
        chunk = max(1, round(chunk_seconds * sample_rate))
        start = time.perf_counter()
        for i in range(0, len(samples), chunk):
            if realtime:
                time.sleep(max(0.0, start + i / sample_rate - time.perf_counter()))
            live.send_audio(samples[i : i + chunk])
            frames += live.poll()
        frames += live.end()
        return live.skeleton, frames
