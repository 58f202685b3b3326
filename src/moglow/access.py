"""Who may use a server that other machines reach (the studio, `moglow serve`, the study).

- `server_token` and `TokenGuard`: the token of `moglow studio` and `moglow serve`, as
  Jupyter's: given with `token` (`--token`) or `$MOGLOW_TOKEN`, else generated at start when
  the server listens beyond loopback. A request presents it as the query parameter
  `?token=...`, the header `Authorization: Bearer ...` (or `token ...`), or the cookie the
  server sets when a browser first opens the tokened address (it then redirects to the address
  without the token, so it stays out of the page's URL and history). Anything else gets 401
  before any work is done, compared in constant time. The token is printed once in the
  address the command shows and is never logged or written to a file.
- `RateLimit`: at most N events per key (a client address) in a sliding window, with the
  seconds until the next one is allowed (429 and Retry-After).
- `Prefix`: an app served behind a reverse proxy under a path prefix (`/study/`), whether
  the proxy strips the prefix or passes it on.
"""

from __future__ import annotations

import hmac
import math
import os
import re
import secrets
import threading
import time
from collections import deque
from http.cookies import SimpleCookie
from urllib.parse import parse_qsl, urlencode, urlsplit

from starlette.datastructures import Headers
from starlette.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from moglow.errors import ConfigError, MoglowError
from moglow.localonly import ALL_INTERFACES, LOCAL_HOSTS

TOKEN_ENV = "MOGLOW_TOKEN"
TOKEN_PARAM = "token"
MIN_TOKEN_CHARS = 16
TOKEN_CHARS = re.compile(r"^[A-Za-z0-9._~-]+$")  # unreserved in URLs and cookies: never escaped


def server_token(host: str, token: str | None = None, environ=os.environ) -> str | None:
    """The token a server on `host` asks for: `token`, else $MOGLOW_TOKEN, else a new random
    one when `host` is not loopback; None (no token) on loopback without either."""
    given = token if token is not None else (environ.get(TOKEN_ENV) or None)
    if given is None:
        return None if host in LOCAL_HOSTS else secrets.token_urlsafe(24)
    source = "`token`" if token is not None else f"${TOKEN_ENV}"
    if len(given) < MIN_TOKEN_CHARS or not TOKEN_CHARS.match(given):
        raise ConfigError(
            f"{source}: the token given has {len(given)} characters; give at least {MIN_TOKEN_CHARS} letters, "
            "digits, '-', '_', '.' or '~' (e.g. python -c 'import secrets; print(secrets.token_urlsafe(24))'), "
            "or leave it out for a generated one",
            field="token" if token is not None else None,
        )
    return given


def cookie_name(scope) -> str:
    """The token cookie's name: one per server port, as browsers share cookies across ports."""
    server = scope.get("server") or (None, None)
    return f"moglow-token-{server[1]}" if server[1] else "moglow-token"


class TokenGuard:
    """ASGI middleware: every HTTP request and WebSocket handshake must present `token` (None:
    the app is passed through). Refused: HTTP 401 with {"error": ...} (an HTML page for a
    browser), a WebSocket denied at its handshake with HTTP 401. A browser's GET of a page with
    `?token=` gets the cookie and a redirect to the same address without it."""

    def __init__(self, app, token: str | None):
        self.app, self.token = app, token
        self._expected = None if token is None else token.encode()

    def presented(self, scope) -> tuple[str | None, str]:
        """(the token the request presents, or None; where: query, header or cookie)."""
        for key, value in parse_qsl(scope.get("query_string", b"").decode("latin-1"), keep_blank_values=True):
            if key == TOKEN_PARAM:
                return value, "query"
        headers = Headers(scope=scope)
        scheme, _, value = headers.get("authorization", "").partition(" ")
        if scheme.lower() in ("bearer", "token") and value.strip():
            return value.strip(), "header"
        cookies = SimpleCookie()
        try:
            cookies.load(headers.get("cookie", ""))
        except Exception:  # a malformed Cookie header presents nothing
            return None, "cookie"
        morsel = cookies.get(cookie_name(scope))
        return (morsel.value if morsel else None), "cookie"

    def matches(self, given: str | None) -> bool:
        """Constant-time comparison with the server's token."""
        return given is not None and hmac.compare_digest(given.encode("utf-8", "replace"), self._expected)

    async def __call__(self, scope, receive, send):
        if self.token is None or scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        given, where = self.presented(scope)
        if not self.matches(given):
            await self.refuse(scope, receive, send, given is None)
            return
        headers = Headers(scope=scope)
        if (
            where == "query"
            and scope["type"] == "http"
            and scope["method"] in ("GET", "HEAD")
            and "text/html" in headers.get("accept", "")
        ):
            await self.remember(scope)(scope, receive, send)
            return
        await self.app(scope, receive, send)

    def remember(self, scope) -> Response:
        """The redirect that sets the cookie: to the same address without `?token=`, given
        relative to it so that it holds behind a proxy that strips a path prefix."""
        query = [(k, v) for k, v in parse_qsl(scope.get("query_string", b"").decode("latin-1"), True) if k != "token"]
        last = scope["path"].rpartition("/")[2]
        response = RedirectResponse("./" + last + ("?" + urlencode(query) if query else ""), 303)
        response.set_cookie(
            cookie_name(scope),
            self.token,
            max_age=30 * 86400,
            path=(scope.get("root_path") or "").rstrip("/") + "/",
            httponly=True,
            samesite="lax",  # sent on the redirected navigation from a link elsewhere ("strict" is not)
            secure=scope.get("scheme") in ("https", "wss"),
        )
        response.headers["cache-control"] = "no-store"
        return response

    async def refuse(self, scope, receive, send, missing: bool) -> None:
        what = "no token" if missing else "a wrong token"
        message = (
            f"{what}: this server needs the token it printed at start; open the address it printed "
            "(.../?token=TOKEN) or send the header `Authorization: Bearer TOKEN`"
        )
        headers = {"www-authenticate": 'Bearer realm="moglow"', "cache-control": "no-store"}
        if scope["type"] == "websocket":
            if "websocket.http.response" in scope.get("extensions", {}):
                await JSONResponse({"error": message}, 401, headers)(scope, receive, send)
            else:  # a server without denial responses: closed before opening (HTTP 403)
                await send({"type": "websocket.close", "code": 1008, "reason": what})
            return
        if "text/html" in Headers(scope=scope).get("accept", ""):
            page = f"<!doctype html><meta charset='utf-8'><title>moglow: token needed</title><p>{message}</p>"
            await HTMLResponse(page, 401, headers)(scope, receive, send)
        else:
            await JSONResponse({"error": message}, 401, headers)(scope, receive, send)


class TooBusy(MoglowError):
    """A client's or the server's limit on work is reached: answered 429 with Retry-After."""

    def __init__(self, message: str, retry_after: float):
        super().__init__(message)
        self.retry_after = max(1, math.ceil(retry_after))


async def too_busy(request, exc: TooBusy) -> JSONResponse:
    """The exception handler of TooBusy: 429, the message and Retry-After (seconds)."""
    return JSONResponse({"error": str(exc), "retry_after": exc.retry_after}, 429, {"retry-after": str(exc.retry_after)})


class RateLimit:
    """At most `count` events per key in any `seconds`; `take(key)` records one or raises
    TooBusy with the seconds until the oldest leaves the window. Keys without recent events are
    forgotten, so memory follows the active clients."""

    def __init__(self, count: int, seconds: float, what: str = "requests", clock=time.monotonic):
        if count < 1 or seconds <= 0:
            raise ConfigError(f"a limit of {count} {what} per {seconds:g} s: give at least 1 per a positive time")
        self.count, self.seconds, self.what, self.clock = count, seconds, what, clock
        self._events: dict[str, deque] = {}
        self._lock = threading.Lock()

    def take(self, key: str) -> None:
        now = self.clock()
        with self._lock:
            for k in [k for k, q in self._events.items() if q and q[-1] <= now - self.seconds]:
                del self._events[k]
            events = self._events.setdefault(key, deque())
            while events and events[0] <= now - self.seconds:
                events.popleft()
            if len(events) >= self.count:
                wait = events[0] + self.seconds - now
                raise TooBusy(
                    f"{self.count} {self.what} from this address in {self.seconds / 60:g} min, its limit; "
                    f"try again in {math.ceil(wait)} s",
                    wait,
                )
            events.append(now)


def client_address(scope) -> str:
    """The client's address (uvicorn gives the proxy's X-Forwarded-For where the proxy is trusted)."""
    client = scope.get("client")
    return str(client[0]) if client else "unknown"


class PublicUrl:
    """The address raters (or users) reach a server at through a reverse proxy, e.g.
    https://raters.example.org/study/: its origin, host name and path prefix."""

    def __init__(self, url: str):
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname or parts.query or parts.fragment:
            raise ConfigError(
                f"`public_url={url}`: give the address people open, as https://HOST[:PORT]/[PREFIX/]",
                field="public_url",
            )
        self.origin = f"{parts.scheme}://{parts.netloc}"
        self.host = parts.hostname
        self.prefix = parts.path.rstrip("/")  # "" or "/study"
        self.url = self.origin + self.prefix + "/"


class Prefix:
    """ASGI middleware serving `app` under `prefix` ("/study"): a path under it is served with
    the prefix as root_path (a proxy that passes the prefix on), any other path as it is
    (a proxy that strips it), and the bare prefix is redirected to prefix + "/" so that the
    page's relative addresses resolve under it."""

    def __init__(self, app, prefix: str):
        self.app, self.prefix = app, prefix.rstrip("/")

    async def __call__(self, scope, receive, send):
        if self.prefix and scope["type"] in ("http", "websocket"):
            path = scope["path"]
            if path == self.prefix and scope["type"] == "http":
                query = scope.get("query_string", b"").decode("latin-1")
                await RedirectResponse(self.prefix + "/" + ("?" + query if query else ""), 308)(scope, receive, send)
                return
            if path.startswith(self.prefix + "/"):
                scope = {**scope, "root_path": scope.get("root_path", "") + self.prefix}  # ASGI: path keeps it
        await self.app(scope, receive, send)


def address(scheme: str, host: str, port: int, path: str = "/", token: str | None = None) -> str:
    """The address a command prints: the machine's name for a server on all interfaces, and
    the token as `?token=` where there is one."""
    import socket

    name = socket.gethostname() if host in ALL_INTERFACES else host
    name = f"[{name}]" if ":" in name else name
    return f"{scheme}://{name}:{port}{path}" + (f"?{TOKEN_PARAM}={token}" if token else "")
