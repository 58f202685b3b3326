"""moglow study serve: the rating API (sessions, balanced orders, ratings stored at once,
refusals, the host guard) and a server killed mid-session that resumes where the rater was."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from starlette.testclient import TestClient
from uvicorn_thread import free_port

from moglow.errors import ConfigError
from moglow.formats.atomic import write_json
from moglow.study.answers import ANSWERS, Answers
from moglow.study.app import create_study_app
from moglow.study.manifest import FORMAT_VERSION, MANIFEST, load_manifest, question

ROOT = Path(__file__).resolve().parents[1]
BASE = "http://127.0.0.1:8000"


def fake_study(folder: Path, stimuli: int = 6, training: int = 1) -> Path:
    """A study folder with `stimuli` rated and `training` practice stimuli, tiny files as videos
    (the API does not decode them)."""
    (folder / "stimuli").mkdir(parents=True)
    items, practice = [], []
    for k in range(training):
        (folder / "stimuli" / f"p{k:02d}.mp4").write_bytes(b"practice %d" % k)
        practice.append({"id": f"p{k:02d}", "condition": "GT", "segment": "s09", "video": f"stimuli/p{k:02d}.mp4"})
    for k in range(stimuli):
        (folder / "stimuli" / f"v{k:03d}.mp4").write_bytes(b"not really a video %d" % k)
        items.append(
            {
                "id": f"v{k:03d}",
                "condition": "BL" if k == 0 else "GT",
                "segment": "s00",
                "video": f"stimuli/v{k:03d}.mp4",
                "bottom_line": k == 0,
            }
        )
    write_json(
        folder / MANIFEST,
        {
            "format_version": FORMAT_VERSION,
            "question": question("human-likeness"),
            "conditions": ["GT", "BL"],
            "bottom_line_conditions": ["BL"],
            "stimuli": items,
            "practice": practice,
            "training": [p["id"] for p in practice],
            "seed": 0,
        },
    )
    return folder


def client(folder):
    return TestClient(create_study_app(folder), base_url=BASE)


def test_sessions_orders_and_storage(tmp_path):
    folder = fake_study(tmp_path / "study")
    c = client(folder)
    assert "Rating gesture motion" in c.get("/").text
    assert c.get("/static/rate.js").status_code == 200
    assert c.get("/api/study").json() == {"question": question("human-likeness"), "training": 1, "stimuli": 6}
    first = c.post("/api/raters").json()
    assert first["total"] == 7 and first["done"] == 0
    assert first["rated"] == 6 and first["training"] == 1
    assert first["next"] == {
        "phase": "training",
        "stimulus": "p00",
        "video": "stimuli/p00.mp4",
        "position": 0,
        "number": 1,
    }
    assert c.get("/" + first["next"]["video"]).content == b"practice 0"
    orders = []
    for _ in range(3):
        state = c.post("/api/raters").json()
        seen, numbers = [], []
        while state["next"]:
            seen.append(state["next"]["stimulus"])
            numbers.append(state["next"]["number"])
            state = c.post(
                f"/api/raters/{state['rater']}/ratings",
                json={"stimulus": state["next"]["stimulus"], "phase": state["next"]["phase"], "score": 4},
            ).json()
        assert state["done"] == 7 and seen[0] == "p00" and sorted(seen[1:]) == [f"v{k:03d}" for k in range(6)]
        assert numbers == [1, 1, 2, 3, 4, 5, 6]  # "Practice video 1 of 1", then "Video 1 of 6" ... "6 of 6"
        orders.append(seen[1:])
    assert len({tuple(o) for o in orders}) == 3  # a different balanced order per rater
    assert [o[0] for o in orders] == list(dict.fromkeys(o[0] for o in orders))  # each starts elsewhere
    answers = Answers(folder / ANSWERS)
    assert len(answers.ratings("main")) == 18 and len(answers.ratings("training")) == 3


def test_practice_is_never_rated(tmp_path):
    """A manifest whose practice video is also a rated stimulus (as format 1 made them: a rater
    saw v004 at positions 1 and 3), or names none of the practice stimuli, is refused; a format-1
    study is not served (its analysis still runs)."""
    folder = fake_study(tmp_path / "study")
    manifest = json.loads((folder / MANIFEST).read_text())
    for training, practice in (
        (["v004"], manifest["practice"]),
        (["p00"], manifest["practice"] + [{"id": "v004", "video": "stimuli/v004.mp4"}]),
        (["p07"], manifest["practice"]),
    ):
        write_json(folder / MANIFEST, {**manifest, "training": training, "practice": practice})
        with pytest.raises(ConfigError, match="is not one of the practice stimuli or is also rated"):
            create_study_app(folder)
    write_json(folder / MANIFEST, {**manifest, "format_version": 1, "practice": [], "training": ["v004"]})
    with pytest.raises(ConfigError, match="format 1 showed practice videos that were also rated"):
        create_study_app(folder)
    assert load_manifest(folder)["format_version"] == 1  # what `study analyse` reads


def test_a_tampered_manifest_is_a_clear_error(tmp_path, capsys):
    from moglow.cli import main

    folder = fake_study(tmp_path / "study")
    (folder / MANIFEST).write_text("[" * 100000 + "]" * 100000)
    assert main(["study", "serve", str(folder), "--port", "1"]) == 2
    err = capsys.readouterr().err
    assert str(folder / MANIFEST) in err and "nested 100000 levels deep" in err and "Traceback" not in err
    with open(folder / MANIFEST, "wb") as f:  # sparse: 300 MiB on disk in no time, never read
        f.truncate(300 * 2**20)
    assert main(["study", "analyse", str(folder)]) == 2
    err = capsys.readouterr().err
    assert str(folder / MANIFEST) in err and "300.0 MiB, more than" in err
    write_json(
        folder / MANIFEST,
        {
            **json.loads("{}"),
            "format_version": 2,
            "stimuli": [{"id": "v0", "video": "../../etc/passwd"}],
            "question": {},
        },
    )
    assert main(["study", "analyse", str(folder)]) == 2
    assert "not a path inside the study folder" in capsys.readouterr().err


def test_refusals_and_guard(tmp_path):
    c = client(fake_study(tmp_path / "study"))
    state = c.post("/api/raters").json()
    url = f"/api/raters/{state['rater']}/ratings"
    n = state["next"]
    r = c.post(url, json={"stimulus": "v004", "phase": "main", "score": 3})
    assert r.status_code == 400 and "not the next one" in r.json()["error"]
    for bad in (0, 6, 2.5, "3", True):
        r = c.post(url, json={"stimulus": n["stimulus"], "phase": n["phase"], "score": bad})
        assert r.status_code == 400 and "whole number from 1 to 5" in r.json()["error"]
    ok = c.post(url, json={"stimulus": n["stimulus"], "phase": n["phase"], "score": 2}).json()
    again = c.post(url, json={"stimulus": n["stimulus"], "phase": n["phase"], "score": 5}).json()
    assert ok == again and ok["done"] == 1  # a repeated answer (double click, resent request) is ignored
    answers = c.app.state.sessions.answers
    answers.add(state["rater"], n["stimulus"], n["phase"], 0, 5)  # a racing duplicate: ignored, no error
    assert [r for r in answers.ratings("training")] == [(state["rater"], n["stimulus"], 2)]
    assert c.get("/api/raters/nobody").status_code == 404
    assert c.get("/stimuli/v999.mp4").status_code == 404
    assert c.post("/api/raters", headers={"host": "evil.example"}).status_code == 403
    assert c.post("/api/raters", headers={"origin": "http://evil.example"}).status_code == 403


def serve(folder, port):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "moglow.cli", "study", "serve", str(folder), "--port", str(port)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            call(port, "/api/study")
            return proc
        except OSError:
            time.sleep(0.2)
    proc.kill()
    raise AssertionError(proc.communicate()[0])


def call(port, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}",
        data=data,
        method="POST" if data is not None else "GET",
        headers={"Content-Type": "application/json"},
    )
    with urllib.request.urlopen(request, timeout=10) as response:
        return json.loads(response.read())


def test_serve_refuses_a_busy_port_and_a_folder_without_a_study(tmp_path, capsys):
    from moglow.cli import main

    folder = fake_study(tmp_path / "study")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        assert main(["study", "serve", str(folder), "--port", str(s.getsockname()[1])]) == 2
    assert "cannot serve there (Address already in use)" in capsys.readouterr().err
    assert main(["study", "serve", str(tmp_path), "--port", "1"]) == 2
    assert "no study.json; make the study first" in capsys.readouterr().err


@pytest.mark.slow
def test_killed_server_resumes(tmp_path):
    folder = fake_study(tmp_path / "study")
    port = free_port()
    proc = serve(folder, port)
    try:
        state = call(port, "/api/raters", {})
        rater, seen = state["rater"], []
        for score in (3, 1, 4):
            n = state["next"]
            seen.append(n["stimulus"])
            state = call(
                port, f"/api/raters/{rater}/ratings", {"stimulus": n["stimulus"], "phase": n["phase"], "score": score}
            )
        waiting = state["next"]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert [r[2] for r in Answers(folder / ANSWERS).ratings("main")] == [1, 4]  # acknowledged = stored
    proc = serve(folder, port)
    try:
        state = call(port, f"/api/raters/{rater}")
        assert state["done"] == 3 and state["next"] == waiting
        while state["next"]:
            n = state["next"]
            seen.append(n["stimulus"])
            state = call(
                port, f"/api/raters/{rater}/ratings", {"stimulus": n["stimulus"], "phase": n["phase"], "score": 2}
            )
    finally:
        proc.terminate()
        proc.wait(10)
    assert sorted(seen[1:]) == [f"v{k:03d}" for k in range(6)] and len(Answers(folder / ANSWERS).ratings("main")) == 6
