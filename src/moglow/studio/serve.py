"""`moglow studio`: load the checkpoints, print the address and serve the app with uvicorn."""

from __future__ import annotations

import warnings
from pathlib import Path

from moglow.localonly import LOCAL_HOSTS, check_port
from moglow.studio.app import create_app, page_built
from moglow.studio.models import ModelCatalog
from moglow.studio.store import Workdir


def run_studio(
    checkpoints: list[str | Path],
    port: int = 8000,
    host: str = "127.0.0.1",
    workdir: str | Path = "moglow-studio",
    threads: int | None = None,
) -> None:
    """Serve the studio for `checkpoints` (default: the .pt files in `workdir`) until Ctrl+C."""
    import uvicorn

    workdir = Path(workdir)
    checkpoints = list(checkpoints) or sorted(workdir.glob("*.pt"))
    catalog = ModelCatalog(checkpoints, threads=threads)
    check_port(host, port)
    if host not in LOCAL_HOSTS:
        warnings.warn(
            f"--host {host}: the studio is reachable from other machines on that network, "
            "without a password; use it only on a network you trust"
        )
    hosts = None if host in ("0.0.0.0", "::") else (*LOCAL_HOSTS, host)
    app = create_app(catalog, Workdir(workdir), hosts=hosts)
    if not page_built():
        print(
            "moglow studio: the page is not built: install Node.js and npm and run `make studio` in the moglow "
            "source folder; until then only the JSON API under /api answers"
        )
    shown = f"[{host}]" if ":" in host else host
    print(
        f"moglow studio: http://{shown}:{port}/  ({len(catalog.models)} model(s), work folder {workdir}; Ctrl+C stops)"
    )
    uvicorn.run(app, host=host, port=port, log_level="warning", ws_max_size=(1 << 20) + 1024)
