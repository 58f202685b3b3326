"""The studio's Starlette app: the JSON API under /api (docs/studio.md) and the bundled page.

Every error a user can fix is answered as {"error": message} with the message the CLI gives
(400, 404 for unknown ids, 413 for oversized uploads); anything else is logged on the server
and answered with a generic 500, so no stack trace reaches the browser. Requests naming
another host, or sent from another origin, are refused (403); with a token (moglow.access),
requests without it are refused (401); a client past its share of the job queue gets 429.
`/api/live` is `moglow serve`'s WebSocket endpoint (docs/serve.md) over the studio's models, on
the studio's own origin (behind the same guards).
"""

from __future__ import annotations

import contextlib
import logging
import shutil
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles

from moglow.access import RateLimit, TokenGuard, TooBusy, client_address, too_busy
from moglow.errors import ConfigError, MoglowError
from moglow.export.gltf import write_gltf
from moglow.formats.jsonfile import loads
from moglow.localonly import LOCAL_HOSTS, LocalOnly
from moglow.motion.bvh import read_bvh
from moglow.render import render_files
from moglow.serve.app import LiveServer
from moglow.studio.generate import GenerationRequest
from moglow.studio.jobs import JobQueue
from moglow.studio.models import ModelCatalog
from moglow.studio.store import DiskFull, NotFound, TooLarge, Workdir, label, new_id, read_store_file
from moglow.synthesis.output import sample_name
from moglow.synthesis.root_path import ROOT_COLUMNS

log = logging.getLogger("moglow.studio")
WEB = Path(__file__).parent / "web"
BUNDLE = WEB / "dist" / "studio.js"
NOT_BUILT = """<!doctype html><meta charset="utf-8"><title>moglow studio</title>
<h1>moglow studio: the page is not built</h1>
<p>The JSON API under <code>/api</code> works. To get the page, install Node.js and npm, then run
<code>make studio</code> in the moglow source folder (it bundles three.js from npm; nothing is fetched at run
time) and restart <code>moglow studio</code>.</p>"""


UPLOADS_PER_HOUR = 120  # per client address: with the size limit, what one client can add to the disk
VIDEO_SIZE = (640, 800)  # width, height of a take's MP4 (moglow render's default, 320x400, is too small to judge hands)


def page_built() -> bool:
    return BUNDLE.is_file()


def _error(status: int):
    async def handler(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"error": str(exc)}, status)

    return handler


async def _internal(request: Request, exc: Exception) -> JSONResponse:
    log.error("studio request %s %s failed", request.method, request.url.path, exc_info=exc)
    return JSONResponse({"error": "internal error; the server's terminal shows the details"}, 500)


def create_app(
    models: ModelCatalog,
    workdir: Workdir,
    hosts=LOCAL_HOSTS,
    start_worker: bool = True,
    token: str | None = None,
    jobs: JobQueue | None = None,
    uploads_per_hour: int = UPLOADS_PER_HOUR,
) -> Starlette:
    """The studio app serving `models` with files in `workdir`. hosts: the host names it
    answers to (None: any, for a server on all interfaces); token: the token every request
    must present (None: none); jobs: the queue with its limits (default JobQueue());
    uploads_per_hour: speech files and curves a client address may add in any hour (429 past
    it); start_worker=False leaves the job queue stopped until app.state.jobs.start()."""
    jobs = JobQueue() if jobs is None else jobs
    uploads = RateLimit(uploads_per_hour, 3600.0, "uploads")
    live = LiveServer(models.live_lookup)

    def index(request: Request) -> Response:
        return HTMLResponse((WEB / "index.html").read_text() if page_built() else NOT_BUILT)

    def list_models(request: Request) -> JSONResponse:
        return JSONResponse(models.info())

    def list_speech(request: Request) -> JSONResponse:
        return JSONResponse({"uploads": workdir.speeches(), "workdir": workdir.workdir_wavs()})

    def uploading(request: Request) -> None:
        """TooBusy past the client's uploads per hour; DiskFull when the disk is nearly full."""
        uploads.take(client_address(request.scope))
        workdir.check_space()

    async def upload_speech(request: Request) -> JSONResponse:
        uploading(request)
        name = label(request.query_params.get("name"), "speech.wav")
        item_id, tmp = await workdir.receive(request.stream(), "uploads", ".wav")
        return JSONResponse(workdir.add_speech(item_id, tmp, name), 201)

    async def pick_speech(request: Request) -> JSONResponse:
        uploading(request)
        body = await _json(request)
        source = workdir.workdir_wav(str(body.get("name", "")))
        item_id = new_id()
        tmp = workdir.root / "uploads" / f".{item_id}.partial.wav"
        shutil.copyfile(source, tmp)
        return JSONResponse(workdir.add_speech(item_id, tmp, source.name), 201)

    def get_speech(request: Request) -> JSONResponse:
        return JSONResponse(workdir.speech(request.path_params["id"]))

    def speech_audio(request: Request) -> FileResponse:
        return FileResponse(workdir.path("uploads", request.path_params["id"], ".wav"), media_type="audio/wav")

    async def upload_curve(request: Request) -> JSONResponse:
        uploading(request)
        root = request.query_params.get("kind") == "root"
        name = label(request.query_params.get("name"), "curve.csv")
        item_id, tmp = await workdir.receive(request.stream(), "curves", ".csv")
        if root:
            return JSONResponse(workdir.add_table(item_id, tmp, name, ROOT_COLUMNS, ConfigError), 201)
        return JSONResponse(workdir.add_table(item_id, tmp, name), 201)

    async def generate(request: Request) -> JSONResponse:
        workdir.check_space()
        generation = GenerationRequest(await _json(request), models.get, workdir)
        return JSONResponse(jobs.status(jobs.submit("generate", generation.run, client_address(request.scope))), 202)

    def job_status(request: Request) -> JSONResponse:
        job = jobs.jobs.get(request.path_params["id"])
        if job is None:
            raise NotFound(f"job {request.path_params['id'][:40]!r}: no such job in this studio session")
        return JSONResponse(jobs.status(job))

    def list_generations(request: Request) -> JSONResponse:
        keys = (
            "id",
            "created",
            "model",
            "model_name",
            "speech",
            "speech_name",
            "takes",
            "seed",
            "temperature",
            "style",
        )
        return JSONResponse([{k: g[k] for k in keys} for g in workdir.generations()])

    def get_generation(request: Request) -> Response:
        return FileResponse(workdir.generation(request.path_params["id"]), media_type="application/json")

    def take_file(request: Request) -> Path:
        path = workdir.generation(request.path_params["id"]).parent / sample_name(request.path_params["take"])
        if not path.is_file():
            raise NotFound(f"take {request.path_params['take']}: this generation has no such take")
        return path

    def take_bvh(request: Request) -> FileResponse:
        path = take_file(request)
        return FileResponse(path, media_type="text/plain", filename=f"{path.parent.name}_{path.name}")

    def take_glb(request: Request) -> FileResponse:
        """The take as glTF 2.0 binary (`moglow export TAKE.bvh TAKE.glb`: skeleton, clip,
        capsule mesh), written once next to the BVH and kept."""
        bvh = take_file(request)
        path = bvh.with_suffix(".glb")
        if not path.is_file():
            write_gltf(read_bvh(bvh), path, source=f"take {request.path_params['take']}")
        return FileResponse(path, media_type="model/gltf-binary", filename=f"{path.parent.name}_{path.name}")

    def take_video(request: Request) -> FileResponse:
        path = take_file(request).with_suffix(".mp4")
        if not path.is_file():
            raise NotFound(f"take {request.path_params['take']}: no video yet; ask for one (POST to this address)")
        return FileResponse(path, media_type="video/mp4", filename=f"{path.parent.name}_{path.name}")

    def render_take(request: Request) -> JSONResponse:
        bvh = take_file(request)
        info = read_store_file(bvh.parent / "studio.json")
        speech = workdir.path("uploads", info["speech"], ".wav")
        url = request.url.path

        def run(job) -> dict:
            if not bvh.with_suffix(".mp4").is_file():
                render_files([bvh], bvh.with_suffix(".mp4"), wav=speech, size=VIDEO_SIZE)
            return {"url": url}

        return JSONResponse(jobs.status(jobs.submit("video", run, client_address(request.scope))), 202)

    take = "/api/generations/{id}/takes/{take:int}"
    routes = [
        Route("/", index),
        Route("/api/models", list_models),
        Route("/api/speech", list_speech),
        Route("/api/speech", upload_speech, methods=["POST"]),
        Route("/api/speech/pick", pick_speech, methods=["POST"]),
        Route("/api/speech/{id}", get_speech),
        Route("/api/speech/{id}/audio", speech_audio),
        Route("/api/curves", upload_curve, methods=["POST"]),
        Route("/api/generate", generate, methods=["POST"]),
        Route("/api/jobs/{id}", job_status),
        Route("/api/generations", list_generations),
        Route("/api/generations/{id}", get_generation),
        Route(take + ".bvh", take_bvh),
        Route(take + ".glb", take_glb),
        Route(take + ".mp4", take_video),
        Route(take + ".mp4", render_take, methods=["POST"]),
        WebSocketRoute("/api/live", live.endpoint),
    ]
    if (WEB / "dist").is_dir():
        routes.append(Mount("/static", StaticFiles(directory=WEB / "dist")))

    @contextlib.asynccontextmanager
    async def lifespan(app):
        if start_worker:
            jobs.start()
        yield
        jobs.stop()
        live.close()

    app = Starlette(
        routes=routes,
        lifespan=lifespan,
        exception_handlers={
            NotFound: _error(404),
            TooLarge: _error(413),
            DiskFull: _error(507),
            TooBusy: too_busy,
            MoglowError: _error(400),
            Exception: _internal,
        },
    )
    app.add_middleware(TokenGuard, token=token)
    app.add_middleware(LocalOnly, hosts=hosts)  # outermost: a foreign host or origin is refused first
    app.state.jobs, app.state.workdir, app.state.models, app.state.live = jobs, workdir, models, live
    return app


MAX_JSON_BODY_BYTES = 2**20  # a request's JSON body (style values, curve ids); uploads have their own limit


async def _json(request: Request) -> dict:
    """The JSON object of a request body of at most MAX_JSON_BODY_BYTES, nested at most
    `jsonfile.MAX_DEPTH` deep; TooLarge or ConfigError otherwise (413 or 400, never a 500)."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_JSON_BODY_BYTES:
            raise TooLarge(f"the request body is over {MAX_JSON_BODY_BYTES // 1024} KiB; send a smaller JSON object")
        chunks.append(chunk)
    try:
        body = loads(b"".join(chunks))
    except (ValueError, UnicodeDecodeError):
        raise ConfigError('the request body is not JSON; send an object such as {"model": "m0", ...}') from None
    if not isinstance(body, dict):
        raise ConfigError("the request body must be a JSON object")
    return body
