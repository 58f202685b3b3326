"""`moglow serve`: the Starlette app (GET /models, the WebSocket at /stream) and uvicorn."""

from __future__ import annotations

import contextlib
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.routing import Route, WebSocketRoute

from moglow.access import TokenGuard, address, server_token
from moglow.localonly import LOCAL_HOSTS, LocalOnly, check_port, served_hosts
from moglow.serve.app import Limits, LiveServer
from moglow.serve.models import LiveModels


def create_app(models: LiveModels, hosts=LOCAL_HOSTS, limits: Limits = Limits(), token: str | None = None) -> Starlette:
    """The live app over `models`; hosts: the host names it answers to (None: any); token: the
    token every request and WebSocket must present (None: none; moglow.access)."""
    live = LiveServer(models.get, limits)

    def list_models(request: Request) -> JSONResponse:
        return JSONResponse(models.info())

    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        live.close()

    app = Starlette(routes=[Route("/models", list_models), WebSocketRoute("/stream", live.endpoint)], lifespan=lifespan)
    app.add_middleware(TokenGuard, token=token)
    app.add_middleware(LocalOnly, hosts=hosts)
    app.state.live = live
    return app


def run_serve(
    checkpoints: list[str | Path],
    port: int = 8765,
    host: str = "127.0.0.1",
    threads: int | None = None,
    quantize: bool = False,
    max_streams: int = Limits.max_streams,
    max_streams_per_client: int = Limits.max_streams_per_client,
    token: str | None = None,
) -> None:
    """Serve live synthesis for `checkpoints` until Ctrl+C. token: the token clients must
    present (default: $MOGLOW_TOKEN, else generated when `host` is not loopback)."""
    import uvicorn

    token = server_token(host, token)
    models = LiveModels(checkpoints, threads=threads, quantize=quantize)
    check_port(host, port)
    hosts = served_hosts(host)
    limits = Limits(max_streams=max_streams, max_streams_per_client=max_streams_per_client)
    app = create_app(models, hosts=hosts, limits=limits, token=token)
    if host not in LOCAL_HOSTS:
        print(
            "moglow serve: reachable from other machines on that network by whoever has the token in the address "
            "below (or sends it as `Authorization: Bearer TOKEN`); plain ws://, so use it on a network you trust "
            "or behind a wss:// proxy"
        )
    print(f"moglow serve: {address('ws', host, port, '/stream', token)}  ({len(models.paths)} model(s); Ctrl+C stops)")
    uvicorn.run(
        app, host=host, port=port, log_level="warning", access_log=False, ws_max_size=limits.max_message_bytes + 1024
    )
