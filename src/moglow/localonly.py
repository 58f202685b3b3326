"""ASGI middleware that keeps a local server local: the studio's and `moglow serve`'s guard."""

from __future__ import annotations

import socket

from starlette.datastructures import Headers
from starlette.responses import JSONResponse

from moglow.errors import ConfigError

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
ALL_INTERFACES = ("0.0.0.0", "::")


def served_hosts(host: str) -> tuple[str, ...] | None:
    """The Host names a server bound to `host` answers to (`LocalOnly`'s hosts): loopback's
    and its own, or any (None) for a server on all interfaces."""
    return None if host in ALL_INTERFACES else (*LOCAL_HOSTS, host)


class LocalOnly:
    """Refuse requests and WebSocket connections whose Host is not one of `hosts` (DNS
    rebinding; None: any host) and those carrying an Origin other than the server's own (other
    sites' pages; programs that send no Origin, such as game engines, pass; `origins`: more
    allowed, e.g. the public https:// origin of a reverse proxy). HTTP is answered 403 with
    {"error": reason}; a WebSocket is closed before it opens (HTTP 403)."""

    def __init__(self, app, hosts, origins=()):
        self.app, self.hosts, self.origins = app, None if hosts is None else set(hosts), set(origins)

    def problem(self, scope) -> str | None:
        """Why a request is refused, or None."""
        headers = Headers(scope=scope)
        host = headers.get("host", "")
        name = host.rpartition("]")[0].lstrip("[") if host.startswith("[") else host.partition(":")[0]
        origin = headers.get("origin")
        scheme = {"ws": "http", "wss": "https"}.get(scope.get("scheme", "http"), scope.get("scheme", "http"))
        if self.hosts is not None and name not in self.hosts:
            return f"host {host!r}: this server answers at {', '.join(sorted(self.hosts))} only"
        if origin is not None and origin != f"{scheme}://{host}" and origin not in self.origins:
            return f"origin {origin!r}: this server answers its own page only"
        return None

    async def __call__(self, scope, receive, send):
        if scope["type"] in ("http", "websocket"):
            problem = self.problem(scope)
            if problem and scope["type"] == "http":
                await JSONResponse({"error": problem}, 403)(scope, receive, send)
                return
            if problem:
                await send({"type": "websocket.close", "code": 1008, "reason": problem[:123]})
                return
        await self.app(scope, receive, send)


def check_port(host: str, port: int) -> None:
    """ConfigError if the address cannot be bound (in use, or not this machine's)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds: a just-killed server's port is free
        try:
            s.bind((host, port))
        except OSError as e:
            raise ConfigError(
                f"`host={host}` `port={port}`: cannot serve there ({e.strerror}); give another `port`, e.g. `port=8001`"
            ) from None
