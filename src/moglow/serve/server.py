"""`moglow serve`: the Starlette app (GET /models, the WebSocket at /stream) and uvicorn."""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.routing import Route, WebSocketRoute

from moglow.localonly import LOCAL_HOSTS, LocalOnly, check_port
from moglow.serve.app import Limits, LiveServer
from moglow.serve.models import LiveModels


def create_app(models: LiveModels, hosts=LOCAL_HOSTS, limits: Limits = Limits()) -> Starlette:
    """The live app over `models`; hosts: the host names it answers to (None: any)."""
    live = LiveServer(models.get, limits)

    def list_models(request: Request) -> JSONResponse:
        return JSONResponse(models.info())

    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        live.close()

    app = Starlette(routes=[Route("/models", list_models), WebSocketRoute("/stream", live.endpoint)], lifespan=lifespan)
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
) -> None:
    """Serve live synthesis for `checkpoints` until Ctrl+C."""
    import uvicorn

    models = LiveModels(checkpoints, threads=threads, quantize=quantize)
    check_port(host, port)
    if host not in LOCAL_HOSTS:
        warnings.warn(
            f"--host {host}: the live server is reachable from other machines on that network, "
            "without a password; use it only on a network you trust"
        )
    hosts = None if host in ("0.0.0.0", "::") else (*LOCAL_HOSTS, host)
    limits = Limits(max_streams=max_streams)
    app = create_app(models, hosts=hosts, limits=limits)
    shown = f"[{host}]" if ":" in host else host
    print(f"moglow serve: ws://{shown}:{port}/stream  ({len(models.paths)} model(s); Ctrl+C stops)")
    uvicorn.run(app, host=host, port=port, log_level="warning", ws_max_size=limits.max_message_bytes + 1024)
