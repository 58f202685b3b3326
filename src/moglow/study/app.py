"""The rating page's Starlette app (the studio's web stack and Host/Origin guard):

GET / (the page), GET /api/study (question, number of practice videos and stimuli), POST /api/raters (a new rater: {"rater": id}), GET /api/raters/{id} (the
session state), POST /api/raters/{id}/ratings ({"stimulus", "phase", "score"}: stored at once,
answers the new state), GET /stimuli/{id}.mp4. Errors a rater can fix are {"error": ...}.
New raters are limited per client address (429 with Retry-After past it); behind a reverse
proxy, `public_url` (https://HOST/PREFIX/) names the address raters open: its origin is
allowed, its host answered, and its path prefix served whether the proxy strips it or not."""

from __future__ import annotations

from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from moglow.access import Prefix, PublicUrl, RateLimit, TooBusy, client_address, too_busy
from moglow.errors import MoglowError
from moglow.localonly import LOCAL_HOSTS, LocalOnly
from moglow.studio.app import _error, _internal, _json
from moglow.studio.store import NotFound
from moglow.study.session import StudySessions

WEB = Path(__file__).parent / "web"
RATERS_PER_ADDRESS = 20  # new raters per client address and hour: a lab behind one address, not a script
RATER_WINDOW_SECONDS = 3600.0


def create_study_app(
    study_dir: str | Path,
    hosts=LOCAL_HOSTS,
    public_url: str | None = None,
    raters_per_address: int = RATERS_PER_ADDRESS,
    rater_window_seconds: float = RATER_WINDOW_SECONDS,
) -> Starlette:
    """The rating app of the study in `study_dir`; hosts: names it answers to (None: any);
    public_url: the address raters open through a reverse proxy (None: this server's own);
    raters_per_address: new raters per client address in any `rater_window_seconds`."""
    sessions = StudySessions(study_dir)
    public = PublicUrl(public_url) if public_url else None
    new_raters = RateLimit(raters_per_address, rater_window_seconds, "new raters")

    def index(request: Request) -> HTMLResponse:
        return HTMLResponse((WEB / "rate.html").read_text())

    def info(request: Request) -> JSONResponse:
        m = sessions.manifest
        return JSONResponse({"question": m["question"], "training": len(m["training"]), "stimuli": len(m["stimuli"])})

    def new_rater(request: Request) -> JSONResponse:
        new_raters.take(client_address(request.scope))
        rater, _ = sessions.answers.new_rater()
        return JSONResponse(sessions.state(rater), 201)

    def state(request: Request) -> JSONResponse:
        return JSONResponse(sessions.state(request.path_params["id"]))

    async def rate(request: Request) -> JSONResponse:
        body = await _json(request)
        return JSONResponse(
            sessions.rate(
                request.path_params["id"], str(body.get("stimulus")), str(body.get("phase")), body.get("score")
            )
        )

    def video(request: Request) -> FileResponse:
        return FileResponse(sessions.video(request.path_params["id"]), media_type="video/mp4")

    routes = [
        Route("/", index),
        Route("/api/study", info),
        Route("/api/raters", new_rater, methods=["POST"]),
        Route("/api/raters/{id}", state),
        Route("/api/raters/{id}/ratings", rate, methods=["POST"]),
        Route("/stimuli/{id}.mp4", video),
        Mount("/static", StaticFiles(directory=WEB)),
    ]
    app = Starlette(
        routes=routes,
        exception_handlers={NotFound: _error(404), TooBusy: too_busy, MoglowError: _error(400), Exception: _internal},
    )
    if public is not None:
        app.add_middleware(Prefix, prefix=public.prefix)
        hosts = None if hosts is None else (*hosts, public.host)
    app.add_middleware(LocalOnly, hosts=hosts, origins=() if public is None else (public.origin,))
    app.state.sessions, app.state.public, app.state.new_raters = sessions, public, new_raters
    return app
