"""Beyond loopback (issue 28): the token of the studio and `moglow serve` (missing or wrong:
401 and no work, HTTP and WebSocket; right: served; a browser keeps it in a cookie), the
bounded job queue and streams per client, the study's limit on new raters per address and the
study served under a path prefix."""

from __future__ import annotations

import time

import pytest
from starlette.testclient import TestClient, WebSocketDenialResponse
from studio_app import BASE, saved_checkpoint, wav_bytes
from test_study_serve import fake_study
from uvicorn_thread import serving

from moglow.access import RateLimit, TooBusy, server_token
from moglow.errors import ConfigError
from moglow.serve.app import Limits
from moglow.serve.models import LiveModels
from moglow.serve.server import create_app as live_app
from moglow.studio.jobs import JobQueue
from moglow.study.app import create_study_app

TOKEN = "s3cret-token_0123456789"
URL = "ws://127.0.0.1:8765/stream"
OPEN = {"type": "open", "checkpoint": "m0"}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return saved_checkpoint(tmp_path_factory.mktemp("access") / "tiny.pt")


@pytest.fixture(scope="module")
def models(checkpoint):
    return LiveModels([checkpoint], threads=1)


def studio(checkpoint, workdir, **kwargs):
    from moglow.studio.app import create_app
    from moglow.studio.models import ModelCatalog
    from moglow.studio.store import Workdir

    return create_app(ModelCatalog([checkpoint], threads=1), Workdir(workdir), **kwargs)


def test_the_token_a_server_asks_for(monkeypatch):
    monkeypatch.delenv("MOGLOW_TOKEN", raising=False)
    assert server_token("127.0.0.1") is None and server_token("localhost") is None  # loopback: as before
    generated = {server_token("0.0.0.0") for _ in range(3)}
    assert len(generated) == 3 and all(len(t) >= 32 for t in generated)
    assert server_token("127.0.0.1", TOKEN) == TOKEN == server_token("0.0.0.0", TOKEN)
    monkeypatch.setenv("MOGLOW_TOKEN", TOKEN)
    assert server_token("127.0.0.1") == TOKEN == server_token("0.0.0.0")
    for bad in ("short", "has space in it 0123456789", "é" * 20):
        with pytest.raises(ConfigError, match="give at least 16") as refused:
            server_token("0.0.0.0", bad)
        assert bad not in str(refused.value)  # the message never repeats a token


def test_studio_without_the_token_is_refused_and_does_no_work(checkpoint, tmp_path, caplog):
    caplog.set_level("DEBUG")
    app = studio(checkpoint, tmp_path / "work", token=TOKEN)
    with TestClient(app, base_url=BASE, follow_redirects=False) as c:
        for headers in ({}, {"authorization": "Bearer wrong-token-0123456789"}, {"cookie": "moglow-token-8000=nope"}):
            for method, path in (("get", "/"), ("get", "/api/models"), ("get", "/static/studio.js")):
                answer = getattr(c, method)(path, headers=headers)
                assert answer.status_code == 401 and TOKEN not in answer.text, (path, headers)
            answer = c.post("/api/speech?name=a.wav", content=wav_bytes(0.5), headers=headers)
            assert answer.status_code == 401 and "token" in answer.json()["error"]
            assert answer.headers["www-authenticate"].startswith("Bearer")
            answer = c.post("/api/generate", json={"model": "m0", "speech": "0" * 12}, headers=headers)
            assert answer.status_code == 401
        assert not (tmp_path / "work" / "uploads").exists() or not any((tmp_path / "work" / "uploads").iterdir())
        assert app.state.jobs.jobs == {}
        page = c.get("/", headers={"accept": "text/html"})
        assert (
            page.status_code == 401 and "?token=" in page.text and page.headers["content-type"].startswith("text/html")
        )
        # the right one, as a header or a query parameter (scripts), is served
        assert c.get("/api/models", headers={"authorization": f"Bearer {TOKEN}"}).status_code == 200
        assert c.get("/api/models", headers={"authorization": f"token {TOKEN}"}).status_code == 200
        assert c.get(f"/api/models?token={TOKEN}").status_code == 200
        assert upload_ok(c, f"/api/speech?name=a.wav&token={TOKEN}")
        assert len(list((tmp_path / "work" / "uploads").glob("*.wav"))) == 1
        assert c.get("/api/models", headers={"origin": "http://evil.example"}).status_code == 403  # still guarded
    server_logs = [r.getMessage() for r in caplog.records if not r.name.startswith(("httpx", "httpcore"))]
    assert not any(TOKEN in m for m in server_logs)  # nor in the logs (the test client logs its own requests)
    stored = [p.read_bytes() for p in (tmp_path / "work").rglob("*") if p.is_file()]
    assert stored and not any(TOKEN.encode() in data for data in stored)  # never in the work folder


def upload_ok(client, url):
    return client.post(url, content=wav_bytes(0.5)).status_code == 201


def test_a_browser_keeps_the_token_in_a_cookie_and_the_url_is_clean(checkpoint, tmp_path):
    app = studio(checkpoint, tmp_path / "work", token=TOKEN, start_worker=False)
    with TestClient(app, base_url=BASE, follow_redirects=False) as c:
        first = c.get(f"/?token={TOKEN}&x=1", headers={"accept": "text/html,*/*"})
        assert first.status_code == 303 and first.headers["location"] == "./?x=1"
        cookie = first.headers["set-cookie"]
        assert cookie.startswith(f"moglow-token-8000={TOKEN};") and "HttpOnly" in cookie and "SameSite=lax" in cookie
        assert "Path=/" in cookie and "Secure" not in cookie  # plain http here; https sets Secure
        assert c.get("/?x=1").status_code == 200  # the cookie is sent from now on
        assert c.get("/api/models").status_code == 200
        wrong = c.get(f"/api/models?token={TOKEN}x")  # a wrong token presented beats the cookie
        assert wrong.status_code == 401
    with TestClient(app, base_url="https://127.0.0.1:8000", follow_redirects=False) as c:
        assert "Secure" in c.get(f"/?token={TOKEN}", headers={"accept": "text/html"}).headers["set-cookie"]


def test_live_server_without_the_token_is_refused_before_opening(models):
    with TestClient(live_app(models, token=TOKEN), base_url="http://127.0.0.1:8765") as c:
        for url, headers in (
            (URL, {}),
            (URL + "?token=wrong-token-0123456789", {}),
            (URL, {"authorization": "Bearer wrong"}),
            (URL, {"cookie": "moglow-token-8765=" + TOKEN[:-1]}),
        ):
            with pytest.raises(WebSocketDenialResponse) as denied, c.websocket_connect(url, headers=headers):
                pass
            assert denied.value.status_code == 401 and "token" in denied.value.json()["error"]
        assert c.app.state.live.opened == 0  # no stream was made
        assert c.get("/models").status_code == 401
        for url, headers in ((URL + f"?token={TOKEN}", {}), (URL, {"authorization": f"Bearer {TOKEN}"})):
            with c.websocket_connect(url, headers=headers) as ws:
                ws.send_json(OPEN)
                assert ws.receive_json()["type"] == "skeleton"
        assert c.get("/models", headers={"authorization": f"Bearer {TOKEN}"}).status_code == 200


def test_the_python_client_sends_the_token_over_uvicorn(models, monkeypatch):
    from moglow.serve.client import LiveClient, LiveError

    app = live_app(models, token=TOKEN)
    with serving(app) as port:
        url = f"ws://127.0.0.1:{port}/stream"
        monkeypatch.delenv("MOGLOW_TOKEN", raising=False)
        with pytest.raises(LiveError, match="no token: this server needs the token") as refused, LiveClient(url):
            pass
        assert refused.value.code == 401
        with pytest.raises(LiveError, match="a wrong token") as refused, LiveClient(url, token="x" * 20):
            pass
        with LiveClient(url, token=TOKEN) as live:
            assert live.skeleton["type"] == "skeleton"
        with LiveClient(f"{url}?token={TOKEN}") as live:
            assert live.skeleton["type"] == "skeleton"
        monkeypatch.setenv("MOGLOW_TOKEN", TOKEN)
        with LiveClient(url) as live:
            assert live.skeleton["type"] == "skeleton"
        assert app.state.live.opened == 3


def test_the_job_queue_is_bounded_per_client_and_in_all(checkpoint, tmp_path):
    jobs = JobQueue(max_jobs=3, max_per_client=2)
    app = studio(checkpoint, tmp_path / "work", start_worker=False, jobs=jobs)
    one = TestClient(app, base_url=BASE, client=("10.0.0.1", 5000))
    other = TestClient(app, base_url=BASE, client=("10.0.0.2", 5000))
    speech = one.post("/api/speech?name=a.wav", content=wav_bytes(0.5)).json()["id"]

    def generate(c):
        return c.post("/api/generate", json={"model": "m0", "speech": speech})

    assert [generate(one).status_code for _ in range(2)] == [202, 202]
    refused = generate(one)
    assert refused.status_code == 429 and int(refused.headers["retry-after"]) >= 1
    assert "this client has 2 jobs waiting or running, its limit" in refused.json()["error"]
    assert refused.json()["retry_after"] == int(refused.headers["retry-after"])
    assert generate(other).status_code == 202  # another client still has its share
    full = generate(other)
    assert full.status_code == 429 and "the studio holds 3 jobs waiting or running, its limit" in full.json()["error"]
    assert len(jobs.jobs) == 3  # the refused ones were never queued
    jobs.start()
    try:
        deadline = time.monotonic() + 120
        while any(j.status in ("queued", "running") for j in jobs.jobs.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert generate(one).status_code == 202  # done jobs free the places
    finally:
        jobs.stop()


def test_uploads_are_bounded_per_client_and_by_the_free_disk(checkpoint, tmp_path):
    from moglow.studio.app import create_app
    from moglow.studio.models import ModelCatalog
    from moglow.studio.store import Workdir

    app = studio(checkpoint, tmp_path / "work", uploads_per_hour=2)
    with TestClient(app, base_url=BASE) as c:
        assert upload_ok(c, "/api/speech") and upload_ok(c, "/api/speech")
        third = c.post("/api/speech", content=wav_bytes(0.5))
        assert third.status_code == 429 and "2 uploads from this address" in third.json()["error"]
        assert int(third.headers["retry-after"]) > 3000
    full = Workdir(tmp_path / "full", min_free_bytes=2**62)  # more than any disk holds
    app = create_app(ModelCatalog([checkpoint], threads=1), full)
    with TestClient(app, base_url=BASE) as c:
        for url in ("/api/speech", "/api/curves"):
            answer = c.post(url, content=wav_bytes(0.5))
            assert answer.status_code == 507 and "GiB free, under its margin" in answer.json()["error"]
        assert c.post("/api/generate", json={"model": "m0"}).status_code == 507
    assert not any((tmp_path / "full" / "uploads").iterdir())  # nothing written


def test_live_streams_are_bounded_per_client(models):
    from test_serve import closed

    app = live_app(models, limits=Limits(max_streams=8, max_streams_per_client=2))
    with TestClient(app, base_url="http://127.0.0.1:8765") as c:
        held = [c.websocket_connect(URL).__enter__() for _ in range(2)]
        for ws in held:
            ws.send_json(OPEN)
            assert ws.receive_json()["type"] == "skeleton"
        code, reason, error = closed(c, OPEN)
        assert code == 1013 and reason == "this client holds 2 streams, its limit; end one first"
        other = TestClient(app, base_url="http://127.0.0.1:8765", client=("10.0.0.7", 1))
        with other.websocket_connect(URL) as ws:
            ws.send_json(OPEN)
            assert ws.receive_json()["type"] == "skeleton"
        for ws in held:
            ws.__exit__(None, None, None)


def test_new_raters_are_limited_per_address(tmp_path):
    folder = fake_study(tmp_path / "study")
    app = create_study_app(folder, raters_per_address=3)
    one = TestClient(app, base_url=BASE, client=("10.0.0.1", 1))
    raters = [one.post("/api/raters") for _ in range(3)]
    assert [r.status_code for r in raters] == [201, 201, 201]
    refused = one.post("/api/raters")
    assert refused.status_code == 429 and 3500 <= int(refused.headers["retry-after"]) <= 3600
    assert "3 new raters from this address in 60 min, its limit; try again in" in refused.json()["error"]
    assert one.get(f"/api/raters/{raters[0].json()['rater']}").status_code == 200  # started sessions go on
    assert TestClient(app, base_url=BASE, client=("10.0.0.2", 1)).post("/api/raters").status_code == 201
    assert len(app.state.sessions.answers.db.execute("SELECT id FROM raters").fetchall()) == 4

    now = [0.0]
    limit = RateLimit(2, 10.0, "new raters", clock=lambda: now[0])
    limit.take("a"), limit.take("a")
    with pytest.raises(TooBusy) as busy:
        limit.take("a")
    assert busy.value.retry_after == 10
    now[0] = 10.5
    limit.take("a")  # the window has passed
    assert set(limit._events) == {"a"}


def test_the_study_under_a_path_prefix(tmp_path):
    folder = fake_study(tmp_path / "study")
    app = create_study_app(folder, public_url="https://raters.example.org/study/")
    assert app.state.public.url == "https://raters.example.org/study/"
    c = TestClient(app, base_url=BASE, follow_redirects=False)
    bare = c.get("/study?rater=abc")
    assert bare.status_code == 308 and bare.headers["location"] == "/study/?rater=abc"
    for prefix in ("/study", ""):  # a proxy that passes the prefix on, and one that strips it
        assert "Rating gesture motion" in c.get(prefix + "/").text
        assert c.get(prefix + "/static/rate.js").status_code == 200
        assert c.get(prefix + "/api/study").json()["stimuli"] == 6
        state = c.post(prefix + "/api/raters", headers={"origin": "https://raters.example.org"}).json()
        assert c.get(f"{prefix}/{state['next']['video']}").content.startswith((b"practice", b"not really a video"))
    assert c.get("/api/study", headers={"host": "raters.example.org"}).status_code == 200
    assert c.post("/api/raters", headers={"origin": "https://evil.example"}).status_code == 403
    assert c.get("/api/study", headers={"host": "evil.example"}).status_code == 403
    with pytest.raises(ConfigError, match="give the address people open"):
        create_study_app(folder, public_url="raters.example.org/study")


def test_the_commands_print_the_tokened_address_and_refuse_a_weak_token(checkpoint, tmp_path, monkeypatch, capsys):
    import socket

    import uvicorn

    from moglow.cli import main

    served = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: served.append((app, kw)))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv("MOGLOW_TOKEN", TOKEN)
    work = str(tmp_path / "w")
    assert main(["studio", str(checkpoint), "--host", "0.0.0.0", "--port", str(port), "--workdir", work]) == 0
    assert main(["serve", str(checkpoint), "--host", "0.0.0.0", "--port", str(port)]) == 0
    out = capsys.readouterr().out
    assert f":{port}/?token={TOKEN}  (1 model(s)" in out and f":{port}/stream?token={TOKEN}  (1 model(s)" in out
    for app, kw in served:
        assert kw["access_log"] is False  # no request, and so no ?token=, is logged
        assert TestClient(app, base_url=f"http://127.0.0.1:{port}").get("/api/models").status_code == 401
    monkeypatch.delenv("MOGLOW_TOKEN")
    assert main(["studio", str(checkpoint), "--port", str(port), "--workdir", work]) == 0  # loopback: no token
    assert TestClient(served[-1][0], base_url=f"http://127.0.0.1:{port}").get("/api/models").status_code == 200
    assert "token=" not in capsys.readouterr().out
    assert main(["serve", str(checkpoint), "--host", "0.0.0.0", "--port", str(port), "--token", "weak-one"]) == 2
    err = capsys.readouterr().err
    assert "--token: the token given has 8 characters; give at least 16" in err and "weak-one" not in err
