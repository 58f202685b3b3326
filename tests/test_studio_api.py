"""moglow studio's JSON API with a tiny checkpoint: upload, generate, poll, download a BVH that
parses, the style signals, bad uploads and requests, other origins, and two queued requests."""

from __future__ import annotations

import time

import pytest
from starlette.testclient import TestClient
from studio_app import BASE, saved_checkpoint, studio_app, wav_bytes

from moglow.motion.bvh import parse_bvh


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return saved_checkpoint(tmp_path_factory.mktemp("studio") / "tiny.pt")


@pytest.fixture
def client(checkpoint, tmp_path):
    with TestClient(studio_app(checkpoint, tmp_path / "work"), base_url=BASE) as c:
        yield c


def upload(client, data: bytes, name="take.wav"):
    return client.post(f"/api/speech?name={name}", content=data)


def wait(client, job_id, seconds=120.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        status = client.get(f"/api/jobs/{job_id}").json()
        if status["status"] in ("done", "failed"):
            return status
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} still {status}")


def test_models_say_what_inspect_says(client, checkpoint):
    (model,) = client.get("/api/models").json()
    assert model["id"] == "m0" and model["body"] == "upper" and model["root_control"] is False
    assert model["name"] == f"{checkpoint.parent.name}/{checkpoint.name}"  # the run folder: two best.pt differ
    assert model["style"] == [
        {"name": "height", "percentiles": {"5": -10.0, "15": -5.0, "50": 0.0, "85": 5.0, "95": 10.0}}
    ]
    assert "style height: 5%=-10" in model["inspect"] and str(checkpoint) in model["inspect"]


def test_upload_generate_poll_download(client, tmp_path):
    info = upload(client, wav_bytes(2.0), name="../../etc/passwd.wav").json()
    assert info["name"] == "passwd.wav" and abs(info["seconds"] - 2.0) < 1e-3
    stored = list((tmp_path / "work" / "uploads").iterdir())
    assert sorted(p.name for p in stored) == [f"{info['id']}.json", f"{info['id']}.wav"]  # a generated id, no user name
    speech = client.get(f"/api/speech/{info['id']}").json()
    assert len(speech["waveform"]) == 1000 and all(lo <= hi for lo, hi in speech["waveform"])
    assert (
        client.get(f"/api/speech/{info['id']}/audio").content
        == (tmp_path / "work" / "uploads" / f"{info['id']}.wav").read_bytes()
    )

    curve = [[0.0, -5.0], [1.0, 5.0], [2.0, 5.0]]
    job = client.post(
        "/api/generate",
        json={
            "model": "m0",
            "speech": info["id"],
            "takes": 2,
            "seed": 3,
            "temperature": 0.8,
            "style": {"height": {"points": curve}},
        },
    )
    assert job.status_code == 202 and job.json()["status"] in ("queued", "running")
    status = wait(client, job.json()["id"])
    assert status["status"] == "done", status
    generation_id = status["result"]["generation"]

    generation = client.get(f"/api/generations/{generation_id}").json()
    assert generation["takes"] == 2 and generation["seed"] == 3 and generation["speech_name"] == "passwd.wav"
    requested = generation["requested"]["height"]
    assert len(requested) == 40 and requested[0] == -5.0 and requested[-1] == 5.0 and requested[10] == 0.0
    assert len(generation["realised"]) == 2 and len(generation["realised"][1]["height"]) == 40
    assert generation["realised"][0]["height"] != generation["realised"][1]["height"]

    bvh = client.get(f"/api/generations/{generation_id}/takes/1.bvh")
    assert bvh.status_code == 200 and "attachment" in bvh.headers["content-disposition"]
    motion = parse_bvh(bvh.text, "take 1")
    assert motion.num_frames == 40 and motion.fps == 20.0
    assert [g["id"] for g in client.get("/api/generations").json()] == [generation_id]

    again = wait(
        client,
        client.post(
            "/api/generate", json={"model": "m0", "speech": info["id"], "takes": 1, "style": {"height": "85%"}}
        ).json()["id"],
    )
    listed = client.get("/api/generations").json()
    assert [g["id"] for g in listed] == [generation_id, again["result"]["generation"]]  # nothing overwritten
    assert client.get(f"/api/generations/{generation_id}/takes/1.bvh").text == bvh.text
    assert client.get(f"/api/generations/{generation_id}/takes/2.bvh").status_code == 404


def test_workdir_wav_is_picked_by_listed_name_only(client, tmp_path):
    (tmp_path / "work" / "mine.wav").write_bytes(wav_bytes(1.0))
    assert client.get("/api/speech").json()["workdir"] == ["mine.wav"]
    picked = client.post("/api/speech/pick", json={"name": "mine.wav"})
    assert picked.status_code == 201 and picked.json()["name"] == "mine.wav"
    refused = client.post("/api/speech/pick", json={"name": "../work/mine.wav"})
    assert refused.status_code == 404 and "pick one of: mine.wav" in refused.json()["error"]


def test_bad_uploads_get_the_cli_message(checkpoint, tmp_path):
    with TestClient(
        studio_app(checkpoint, tmp_path / "work", max_upload_bytes=200_000, max_speech_seconds=3.0), base_url=BASE
    ) as client:
        mp3 = upload(client, b"ID3\x04\x00\x00\x00\x00\x00\x00" + bytes(2000), name="song.wav")
        assert mp3.status_code == 400 and mp3.json()["error"].startswith("song.wav: ") and "MP3" in mp3.json()["error"]
        text = upload(client, b"hello, this is not audio\n" * 10, name="notes.wav")
        assert text.status_code == 400 and text.json()["error"].startswith("notes.wav: ")
        big = upload(client, bytes(300_000))
        assert big.status_code == 413 and "limit of" in big.json()["error"]
        long = upload(client, wav_bytes(4.0))
        assert long.status_code == 400 and "min of audio" in long.json()["error"]
        curve = client.post("/api/curves?name=c.csv", content=b"time,value\n0,1\n1,high\n")
        assert curve.status_code == 400
        assert curve.json()["error"] == "c.csv, line 3: '1,high' is not 2 numbers (time,value)"
        assert client.post("/api/curves?name=c.csv", content=b"0,1\n2,3\n").json()["rows"] == [[0.0, 1.0], [2.0, 3.0]]
        root = client.post("/api/curves?name=walk.csv&kind=root", content=b"time,value\n0,1\n1,2\n")
        assert root.status_code == 400
        assert (
            root.json()["error"] == "walk.csv, line 1: header 'time,value' should be 'time,x,z,heading' (or no header)"
        )
        assert not [
            p
            for p in (tmp_path / "work").rglob("*")
            if p.is_file() and p.suffix != ".json" and p.parent.name == "uploads"
        ]  # nothing refused is kept


def test_bad_generation_requests(client):
    info = upload(client, wav_bytes(1.0)).json()
    cases = [
        ({"model": "m9", "speech": info["id"]}, "no such model; choose one of m0"),
        ({"model": "m0", "speech": "../../x"}, "not found"),
        ({"model": "m0", "speech": info["id"], "takes": 0}, "takes=0: give a whole number from 1 to 8"),
        ({"model": "m0", "speech": info["id"], "temperature": "hot"}, "temperature='hot'"),
        ({"model": "m0", "speech": info["id"], "style": {"height": "/etc/passwd"}}, "give a number, a percentile"),
        ({"model": "m0", "speech": info["id"], "style": {"height": "99%"}}, "outside the percentiles"),
        ({"model": "m0", "speech": info["id"], "style": {"speed": 1}}, "unknown channel; this checkpoint has: height"),
        (
            {"model": "m0", "speech": info["id"], "style": {"height": {"points": [[0, 1], [1, "2\n3,4"]]}}},
            "style height curve, point 1: [1, '2\\n3,4'] is not 2 numbers (time,value)",
        ),
        (
            {"model": "m0", "speech": info["id"], "style": {"height": {"points": [[0, 1], [0.5, 2]]}}},
            "the rows cover 0.00-0.50 s but the speech needs 0.00-0.95 s",
        ),
        ({"model": "m0", "speech": info["id"], "root": {"points": [[0, 0, 0, 0], [1, 0, 1, 0]]}}, "upper-body"),
    ]
    for body, message in cases:
        answer = client.post("/api/generate", json=body)
        assert answer.status_code in (400, 404) and message in answer.json()["error"], (body, answer.json())
    assert client.post("/api/generate", content=b"{not json").status_code == 400
    assert client.get("/api/jobs/nope").status_code == 404


def test_other_origins_and_hosts_are_refused(client):
    assert client.get("/api/models", headers={"origin": "http://evil.example"}).status_code == 403
    assert client.post("/api/speech", content=b"x", headers={"origin": "null"}).status_code == 403
    assert client.get("/api/models", headers={"host": "evil.example:8000"}).status_code == 403
    assert client.get("/api/models", headers={"origin": BASE}).status_code == 200


def test_two_requests_queue_and_report_their_place(checkpoint, tmp_path):
    app = studio_app(checkpoint, tmp_path / "work", start_worker=False)
    with TestClient(app, base_url=BASE) as client:
        info = upload(client, wav_bytes(1.0)).json()
        first, second = (
            client.post("/api/generate", json={"model": "m0", "speech": info["id"], "seed": s}).json() for s in (0, 1)
        )
        assert (first["status"], first["place"]) == ("queued", 0)
        assert (second["status"], second["place"]) == ("queued", 1)
        assert client.get("/api/models").status_code == 200  # the server answers while they wait
        app.state.jobs.start()
        done = [wait(client, j["id"]) for j in (first, second)]
        assert [d["status"] for d in done] == ["done", "done"]
        ids = [d["result"]["generation"] for d in done]
        takes = [client.get(f"/api/generations/{i}/takes/0.bvh").text for i in ids]
        assert takes[0] != takes[1]  # seeds 0 and 1


def test_internal_errors_hide_the_trace(client, monkeypatch):
    from moglow.studio.store import Workdir

    def broken(self):
        raise RuntimeError("secret detail /home/user")

    monkeypatch.setattr(Workdir, "speeches", broken)
    answer = TestClient(client.app, base_url=BASE, raise_server_exceptions=False).get("/api/speech")
    assert answer.status_code == 500 and "secret" not in answer.text and "Traceback" not in answer.text


def test_cli_refuses_without_checkpoints_or_with_a_busy_port(tmp_path, capsys, checkpoint):
    import socket

    from moglow.cli import main

    assert main(["studio", "--workdir", str(tmp_path / "empty")]) == 2
    assert "no checkpoint given" in capsys.readouterr().err
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["studio", str(checkpoint), "--port", str(port), "--workdir", str(tmp_path / "w")]) == 2
    assert "give another --port" in capsys.readouterr().err


def test_a_root_control_model_follows_the_drawn_path(tmp_path):
    from moglow.motion.kinematics import forward_kinematics

    checkpoint = saved_checkpoint(tmp_path / "fbc.pt", kind="full", root_control=True)
    with TestClient(studio_app(checkpoint, tmp_path / "work"), base_url=BASE) as client:
        (model,) = client.get("/api/models").json()
        assert model["body"] == "full" and model["root_control"] is True
        info = upload(client, wav_bytes(2.0)).json()
        missing = client.post("/api/generate", json={"model": "m0", "speech": info["id"]})
        assert missing.status_code == 400 and "give one" in missing.json()["error"]
        short = client.post(
            "/api/generate",
            json={"model": "m0", "speech": info["id"], "root": {"points": [[0, 0, 0, 0], [0.5, 0, 20, 0]]}},
        )
        assert short.status_code == 400 and "the rows cover 0.00-0.50 s" in short.json()["error"]
        path = [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 100.0, 0.0], [2.0, 100.0, 100.0, 90.0]]
        status = wait(
            client,
            client.post("/api/generate", json={"model": "m0", "speech": info["id"], "root": {"points": path}}).json()[
                "id"
            ],
        )
        assert status["status"] == "done", status
        motion = parse_bvh(client.get(f"/api/generations/{status['result']['generation']}/takes/0.bvh").text, "take")
        hips = forward_kinematics(motion)[:, 0]
        assert abs(hips[0, 0]) < 15 and abs(hips[0, 2]) < 15  # cm: starts at the centre
        assert abs(hips[-1, 0] - 100) < 15 and abs(hips[-1, 2] - 100) < 15  # and ends where the path does


def test_progress_reports_each_second_and_changes_nothing():
    import numpy as np
    from synthesis_checkpoints import speech_clip, tiny_checkpoint

    from moglow.synthesis import Synthesizer

    synthesizer = Synthesizer(tiny_checkpoint("upper"))
    speech = speech_clip("upper", seconds=3.0)
    seen = []
    with_progress = synthesizer.generate(speech, samples=2, seed=5, progress=seen.append)
    plain = synthesizer.generate(speech, samples=2, seed=5)
    np.testing.assert_allclose(with_progress.motion, plain.motion, atol=1e-5)
    assert len(seen) == 3 and seen == sorted(seen) and 0 < seen[0] < 1 and seen[-1] <= 1


def test_a_take_becomes_an_mp4(client):
    info = upload(client, wav_bytes(1.0)).json()
    done = wait(client, client.post("/api/generate", json={"model": "m0", "speech": info["id"]}).json()["id"])
    url = f"/api/generations/{done['result']['generation']}/takes/0.mp4"
    assert client.get(url).status_code == 404
    video = wait(client, client.post(url).json()["id"])
    assert video["status"] == "done" and video["result"] == {"url": url}
    clip = client.get(url)
    assert clip.status_code == 200 and clip.content[4:8] == b"ftyp"
    at = clip.content.index(b"tkhd")  # the track header's last 8 bytes: width, height (16.16 fixed point)
    end = at - 4 + int.from_bytes(clip.content[at - 4 : at], "big")
    width, height = (int.from_bytes(clip.content[i : i + 4], "big") >> 16 for i in (end - 8, end - 4))
    assert (width, height) == (640, 800)  # large enough to judge hands (it was 320x400)


def test_a_take_downloads_as_glb(client, tmp_path):
    """The .glb of a take is moglow export's glTF: the take's joints as nodes, one clip of its
    frames, a capsule mesh; its joint positions are the BVH's forward kinematics (in metres)."""
    import numpy as np
    import pygltflib

    from moglow.export.gltf import read_gltf_skeleton
    from moglow.motion.bvh import read_bvh

    info = upload(client, wav_bytes(1.0)).json()
    done = wait(client, client.post("/api/generate", json={"model": "m0", "speech": info["id"]}).json()["id"])
    generation = done["result"]["generation"]
    answer = client.get(f"/api/generations/{generation}/takes/0.glb")
    assert answer.status_code == 200 and answer.content[:4] == b"glTF"
    assert answer.headers["content-type"] == "model/gltf-binary"
    assert f'filename="{generation}_sample_000.glb"' in answer.headers["content-disposition"]
    saved = tmp_path / "take.glb"
    saved.write_bytes(answer.content)
    gltf = pygltflib.GLTF2().load(str(saved))
    take = read_bvh(tmp_path / "work" / "generations" / generation / "sample_000.bvh")
    (animation,) = gltf.animations
    times = gltf.accessors[animation.samplers[0].input]
    assert times.count == take.num_frames and gltf.meshes and gltf.skins  # a moving figure in any viewer
    rest = read_gltf_skeleton(saved)
    assert list(rest.skeleton.names) == list(take.skeleton.names)
    assert np.allclose(rest.skeleton.offsets, take.skeleton.offsets[:] * 0.01, atol=1e-6)  # cm -> m
    assert client.get(f"/api/generations/{generation}/takes/0.glb").content == answer.content  # written once
    assert client.get(f"/api/generations/{generation}/takes/5.glb").status_code == 404


def test_without_the_built_page_the_api_still_answers(client, monkeypatch, tmp_path):
    import moglow.studio.app as app_module

    monkeypatch.setattr(app_module, "BUNDLE", tmp_path / "missing.js")
    page = client.get("/")
    assert page.status_code == 200 and "make studio" in page.text and "node" in page.text.lower()
    assert client.get("/api/models").status_code == 200


LIVE = "ws://127.0.0.1:8000/api/live"


def test_the_live_endpoint_on_the_studio_origin_equals_a_generation(client, tmp_path):
    """/api/live is moglow serve's stream over the studio's models: its frames are the take that
    /api/generate makes of the same speech and seed (the page's live view uses it)."""
    import io

    import numpy as np
    import soundfile as sf

    from moglow.motion.bvh import read_bvh
    from moglow.serve.frames import decode_binary

    data = wav_bytes(2.0)
    samples, rate = sf.read(io.BytesIO(data), dtype="float32")
    (model,) = client.get("/api/models").json()
    assert model["sample_rate"] == rate
    info = upload(client, data).json()
    status = wait(
        client, client.post("/api/generate", json={"model": "m0", "speech": info["id"], "takes": 1}).json()["id"]
    )
    take = read_bvh(tmp_path / "work" / "generations" / status["result"]["generation"] / "sample_000.bvh")

    with client.websocket_connect(LIVE, headers={"origin": BASE}) as ws:  # the page's own origin passes
        ws.send_text('{"type": "open", "checkpoint": "m0", "encoding": "float32", "seed": 0}')
        skeleton = ws.receive_json()
        assert skeleton["type"] == "skeleton" and skeleton["joints"] == list(take.skeleton.names)
        for start in range(0, len(samples), 800):
            ws.send_bytes(samples[start : start + 800].astype("<f4").tobytes())
        ws.send_text('{"type": "end"}')
        frames = []
        while (message := ws.receive()).get("bytes") is not None:
            frames.append(decode_binary(message["bytes"], len(skeleton["joints"])))
        assert '"end"' in message["text"] and ws.receive()["code"] == 1000
    assert [f[0] for f in frames] == list(range(take.num_frames))
    roots = np.array([f[1] for f in frames])
    assert np.abs(roots - take.positions[:, 0]).max() < 1e-3  # BVH text rounds to 6 digits

    from starlette.websockets import WebSocketDisconnect

    evil = {"origin": "http://evil.example"}
    with pytest.raises(WebSocketDisconnect) as refused, client.websocket_connect(LIVE, headers=evil):
        pass
    assert refused.value.code == 1008  # other sites' pages are refused, as for the API
