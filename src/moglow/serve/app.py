"""The live WebSocket endpoint: many streams at once, each with its own state.

Each connection is served in order: a message is read, its frames are computed (on one shared
compute thread, so that streams take turns on torch's threads) and sent, then the next message
is read. A client that sends audio faster than it can be synthesised is therefore not read
(TCP pushes back), and a client that does not read its frames stalls its own stream: one
message is held per stream, whatever the clients do. A stream that fails is closed with a code
and a reason (`protocol.py`), after an error message holding the whole explanation; the others
go on.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from starlette.websockets import WebSocket, WebSocketDisconnect

from moglow.access import client_address
from moglow.errors import MoglowError
from moglow.serve import protocol
from moglow.serve.protocol import ProtocolError, close_reason
from moglow.serve.stream import LiveStream

log = logging.getLogger("moglow.serve")


@dataclass(frozen=True)
class Limits:
    """max_streams: streams open at once (more are closed with 1013), max_streams_per_client:
    of them from one client address (likewise); max_message_bytes: of a
    client message; idle_seconds: the longest wait for a client's next message; send_seconds:
    the longest wait for a client to take a frame; max_seconds: audio per stream."""

    max_streams: int = 16
    max_streams_per_client: int = 4
    max_message_bytes: int = 1 << 20
    idle_seconds: float = 30.0
    send_seconds: float = 30.0
    max_seconds: float = 3600.0


class LiveServer:
    """The endpoint over `lookup(checkpoint name or None) -> Synthesizer` (MoglowError for an
    unknown one). `endpoint` is the WebSocket handler; `close()` stops the compute thread."""

    def __init__(self, lookup: Callable, limits: Limits = Limits()):
        self.lookup, self.limits = lookup, limits
        self.active = 0
        self.clients: dict[str, int] = {}  # open streams per client address
        self.opened = 0  # streams ever accepted (tests and logs)
        self._compute = ThreadPoolExecutor(1, thread_name_prefix="moglow-serve")

    def close(self) -> None:
        self._compute.shutdown(wait=False, cancel_futures=True)

    async def _run(self, function, *args):
        return await asyncio.get_running_loop().run_in_executor(self._compute, function, *args)

    async def endpoint(self, websocket: WebSocket) -> None:
        await websocket.accept()
        if self.active >= self.limits.max_streams:
            await self._fail(
                websocket,
                ProtocolError(
                    f"the server holds {self.limits.max_streams} streams, its limit; try again later", protocol.BUSY
                ),
            )
            return
        client = client_address(websocket.scope)
        if self.clients.get(client, 0) >= self.limits.max_streams_per_client:
            await self._fail(
                websocket,
                ProtocolError(
                    f"this client holds {self.limits.max_streams_per_client} streams, its limit; end one first",
                    protocol.BUSY,
                ),
            )
            return
        self.active += 1
        self.opened += 1
        self.clients[client] = self.clients.get(client, 0) + 1
        try:
            await self._serve(websocket)
        except WebSocketDisconnect:
            pass  # the client left: nothing to tell it
        except ProtocolError as e:
            await self._fail(websocket, e)
        except MoglowError as e:
            await self._fail(websocket, ProtocolError(str(e), protocol.BAD_REQUEST))
        except Exception:
            log.exception("live stream failed")
            await self._fail(websocket, ProtocolError("internal error; the server's log shows it", protocol.INTERNAL))
        finally:
            self.active -= 1
            self.clients[client] -= 1
            if not self.clients[client]:
                del self.clients[client]

    async def _serve(self, websocket: WebSocket) -> None:
        message = await self._receive(websocket)
        if "text" not in message:
            raise ProtocolError(
                'audio before the stream is open; send {"type": "open", ...} first', protocol.UNSUPPORTED
            )
        request = protocol.parse_open(protocol.parse_json(message["text"]))
        synthesizer = self.lookup(request.checkpoint)
        stream = await self._run(LiveStream, synthesizer, request, self.limits.max_seconds)
        await self._send(websocket, stream.opening())
        while True:
            message = await self._receive(websocket)
            if message.get("bytes") is not None:
                await self._send_all(websocket, await self._run(stream.audio, message["bytes"]))
                continue
            parsed = protocol.parse_json(message["text"])
            if parsed["type"] == "style":
                stream.update_style(protocol.parse_style_update(parsed))
            elif parsed["type"] == "end":
                await self._send_all(websocket, await self._run(stream.end))
                await websocket.close(protocol.NORMAL, "end of stream")
                return
            else:
                raise ProtocolError(
                    f'a {parsed["type"]!r} message in an open stream; send audio, "style" or "end"', protocol.POLICY
                )

    async def _receive(self, websocket: WebSocket) -> dict:
        """The next text or bytes message; ProtocolError when it is too big or late."""
        try:
            message = await asyncio.wait_for(websocket.receive(), self.limits.idle_seconds)
        except asyncio.TimeoutError:
            raise ProtocolError(
                f"no message for {self.limits.idle_seconds:g} s; send audio as it is spoken, and "
                '{"type": "end"} when it ends',
                protocol.POLICY,
            ) from None
        if message["type"] == "websocket.disconnect":
            raise WebSocketDisconnect(message.get("code", 1000))
        size = len(message.get("bytes") or b"") + len(message.get("text") or "")
        if size > self.limits.max_message_bytes:
            raise ProtocolError(
                f"a message of {size} bytes; the limit is {self.limits.max_message_bytes}: send smaller chunks",
                protocol.TOO_BIG,
            )
        return message

    async def _send(self, websocket: WebSocket, message) -> None:
        send = websocket.send_bytes(message) if isinstance(message, bytes) else websocket.send_text(json.dumps(message))
        try:
            await asyncio.wait_for(send, self.limits.send_seconds)
        except asyncio.TimeoutError:
            raise ProtocolError(
                f"the client took no frame for {self.limits.send_seconds:g} s; read the frames as they come",
                protocol.POLICY,
            ) from None

    async def _send_all(self, websocket: WebSocket, messages) -> None:
        for message in messages:
            await self._send(websocket, message)

    async def _fail(self, websocket: WebSocket, error: ProtocolError) -> None:
        """Tell the client what was wrong, then close with the error's code (if it still listens)."""
        try:
            message = {"type": "error", "code": error.code, "message": str(error)}
            await asyncio.wait_for(websocket.send_text(json.dumps(message)), 5.0)
            await asyncio.wait_for(websocket.close(error.code, close_reason(str(error))), 5.0)
        except (WebSocketDisconnect, RuntimeError, OSError, asyncio.TimeoutError):
            pass  # the client is gone
