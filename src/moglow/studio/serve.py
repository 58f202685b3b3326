"""`moglow studio`: load the checkpoints, print the address and serve the app with uvicorn."""

from __future__ import annotations

from pathlib import Path

from moglow.access import address, server_token
from moglow.localonly import LOCAL_HOSTS, check_port, served_hosts
from moglow.studio.app import create_app, page_built
from moglow.studio.jobs import MAX_JOBS, MAX_JOBS_PER_CLIENT, JobQueue
from moglow.studio.models import ModelCatalog
from moglow.studio.store import Workdir


def run_studio(
    checkpoints: list[str | Path],
    port: int = 8000,
    host: str = "127.0.0.1",
    workdir: str | Path = "moglow-studio",
    threads: int | None = None,
    token: str | None = None,
    max_jobs: int = MAX_JOBS,
    max_jobs_per_client: int = MAX_JOBS_PER_CLIENT,
) -> None:
    """Serve the studio for `checkpoints` (default: the .pt files in `workdir`) until Ctrl+C.
    token: the token requests must present (default: $MOGLOW_TOKEN, else generated when `host`
    is not loopback; moglow.access)."""
    import uvicorn

    token = server_token(host, token)
    workdir = Path(workdir)
    checkpoints = list(checkpoints) or sorted(workdir.glob("*.pt"))
    catalog = ModelCatalog(checkpoints, threads=threads)
    check_port(host, port)
    hosts = served_hosts(host)
    jobs = JobQueue(max_jobs=max_jobs, max_per_client=max_jobs_per_client)
    app = create_app(catalog, Workdir(workdir), hosts=hosts, token=token, jobs=jobs)
    if not page_built():
        print(
            "moglow studio: the page is not built: install Node.js and npm and run `make studio` in the moglow "
            "source folder; until then only the JSON API under /api answers"
        )
    if host not in LOCAL_HOSTS:
        print(
            "moglow studio: reachable from other machines on that network by whoever has the token in the address "
            "below; plain HTTP, so use it on a network you trust or behind an HTTPS proxy"
        )
    print(
        f"moglow studio: {address('http', host, port, '/', token)}  ({len(catalog.models)} model(s), work folder "
        f"{workdir}; Ctrl+C stops)"
    )
    uvicorn.run(app, host=host, port=port, log_level="warning", ws_max_size=(1 << 20) + 1024, access_log=False)
