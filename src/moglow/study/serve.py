"""`moglow study serve`: the rating page with uvicorn, on 127.0.0.1 unless told otherwise."""

from __future__ import annotations

import warnings
from pathlib import Path

from moglow.access import address
from moglow.localonly import LOCAL_HOSTS, check_port, served_hosts
from moglow.study.app import RATERS_PER_ADDRESS, create_study_app


def run_study_server(
    study_dir: str | Path,
    port: int = 8000,
    host: str = "127.0.0.1",
    public_url: str | None = None,
    raters_per_address: int = RATERS_PER_ADDRESS,
) -> None:
    """Serve the study's rating page until Ctrl+C (or until killed: every rating is already
    stored). public_url: the address raters open through a reverse proxy (docs/study.md)."""
    import uvicorn

    app = create_study_app(
        study_dir,
        hosts=served_hosts(host),
        public_url=public_url,
        raters_per_address=raters_per_address,
    )
    check_port(host, port)
    if host not in LOCAL_HOSTS:
        warnings.warn(
            f"--host {host}: the rating page is reachable from other machines on that network; "
            "anyone with the address can rate"
        )
    link = app.state.public.url if app.state.public else address("http", host, port)
    rated, practice = len(app.state.sessions.stimuli), len(app.state.sessions.manifest["training"])
    counts = f"{rated} rated stimul{'i' if rated != 1 else 'us'}, {practice} practice video{'s' * (practice != 1)}"
    print(
        f"moglow study: send raters to {link}  ({counts}; answers in "
        f"{Path(study_dir) / 'answers.sqlite'}; Ctrl+C stops)"
    )
    uvicorn.run(app, host=host, port=port, log_level="warning", access_log=False)
