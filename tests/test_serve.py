"""moglow serve: frames over the WebSocket equal offline synthesis (upper body, FB-C, a live
style change), and every kind of bad client gets its own clear close while the others go on."""

from __future__ import annotations

import json
import time
import tracemalloc

import numpy as np
import pytest
import soundfile as sf
from starlette.testclient import TestClient
from studio_app import saved_checkpoint
from synthesis_checkpoints import speech_clip
from uvicorn_thread import serving

from moglow.audio import SpeechFeatureConfig
from moglow.audio.features import DEFAULT_LEVEL_RANGE
from moglow.serve.app import Limits
from moglow.serve.frames import decode_binary
from moglow.serve.models import LiveModels
from moglow.serve.protocol import OpenRequest, close_reason
from moglow.serve.server import create_app
from moglow.serve.stream import LiveStream
from moglow.synthesis import Synthesizer

URL = "ws://127.0.0.1:8765/stream"
CURVE = [[0.0, -5.0], [1.0, 5.0], [3.0, 8.0]]


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    folder = tmp_path_factory.mktemp("serve")
    return {
        "upper": saved_checkpoint(folder / "upper.pt"),
        "fbc": saved_checkpoint(folder / "fbc.pt", kind="full", root_control=True),
    }


@pytest.fixture(scope="module")
def models(paths):
    return LiveModels([paths["upper"], paths["fbc"]], threads=1)


def client(models, **limits):
    return TestClient(create_app(models, limits=Limits(**limits)), base_url="http://127.0.0.1:8765")


def speech_wav(tmp_path, kind="upper", seconds=2.6):
    """(int16 samples, rate, path of the 16-bit WAV holding them)."""
    samples, rate = speech_clip(kind, seconds=seconds)
    pcm = np.clip(np.round(samples * 32768), -32768, 32767).astype(np.int16)
    path = tmp_path / f"{kind}.wav"
    sf.write(path, pcm, rate, subtype="PCM_16")
    return pcm, rate, path


def until_close(ws) -> tuple[list, int, str]:
    """(messages: bytes or parsed JSON, close code, reason) up to the server's close."""
    messages = []
    while True:
        message = ws.receive()
        if message["type"] == "websocket.close":
            return messages, message["code"], message.get("reason", "")
        messages.append(message["bytes"] if message.get("bytes") is not None else json.loads(message["text"]))


def frames_of(messages, joints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indices (T,), roots (T, 3), rotations (T, J, 4)) of the frame messages, binary or JSON."""
    out = []
    for m in messages:
        if isinstance(m, bytes):
            out.append(decode_binary(m, joints))
        elif m["type"] == "frame":
            out.append((m["frame"], np.array(m["root"]), np.array(m["rotations"])))
    return np.array([o[0] for o in out]), np.stack([o[1] for o in out]), np.stack([o[2] for o in out])


def send_chunks(ws, data: bytes, seed=0, step=4):
    """Send `data` in random chunk sizes (whole samples of `step` bytes)."""
    rng = np.random.default_rng(seed)
    i = 0
    while i < len(data):
        n = step * int(rng.integers(1, 1200))
        ws.send_bytes(data[i : i + n])
        i += n


def assert_same_motion(messages, motion, atol=1e-5):
    joints = motion.skeleton.num_joints
    index, roots, rotations = frames_of(messages, joints)
    assert index.tolist() == list(range(motion.num_frames))
    np.testing.assert_allclose(roots, motion.positions[:, 0], rtol=0, atol=atol * max(1, np.abs(roots).max()))
    np.testing.assert_allclose(rotations, motion.rotations, rtol=0, atol=atol)


def test_upper_body_frames_equal_synthesize(models, paths, tmp_path):
    pcm, rate, wav = speech_wav(tmp_path)
    curve = tmp_path / "height.csv"
    curve.write_text("".join(f"{t},{v}\n" for t, v in CURVE))
    (offline,) = Synthesizer(paths["upper"]).synthesize(wav, seed=5, style={"height": str(curve)})
    with client(models) as c, c.websocket_connect(URL) as ws:
        ws.send_json(
            {"type": "open", "checkpoint": "upper.pt", "sample_rate": rate, "seed": 5, "style": {"height": CURVE}}
        )
        send_chunks(ws, pcm.tobytes(), step=2)
        ws.send_json({"type": "end"})
        messages, code, reason = until_close(ws)
    skeleton, end = messages[0], messages[-1]
    assert skeleton["type"] == "skeleton" and skeleton["joints"] == offline.skeleton.names
    assert skeleton["frame_bytes"] == 16 + 16 * offline.skeleton.num_joints == len(messages[1])
    assert end == {"type": "end", "frames": offline.num_frames} and (code, reason) == (1000, "end of stream")
    assert_same_motion(messages[1:-1], offline)


def test_a_relative_level_model_given_the_speech_level_equals_synthesize(tmp_path):
    """A model whose drive reads the speech relative to its level (what `moglow prepare` makes):
    given the recording's speech_level the frames equal offline synthesis; estimating it live
    they differ."""
    speech = SpeechFeatureConfig(level_range=DEFAULT_LEVEL_RANGE)
    path = saved_checkpoint(tmp_path / "relative.pt", speech_dynamics=True, speech=speech)
    pcm, rate, wav = speech_wav(tmp_path)
    synth = Synthesizer(path)
    (offline,) = synth.synthesize(wav, seed=3)
    level = synth.speech_level(wav)
    received = []
    with client(LiveModels([path], threads=1)) as c:
        for given in (level, None):
            with c.websocket_connect(URL) as ws:
                ws.send_json({"type": "open", "sample_rate": rate, "seed": 3, "speech_level": given})
                send_chunks(ws, pcm.tobytes(), step=2)
                ws.send_json({"type": "end"})
                received.append(until_close(ws)[0])
    # the drive reads the speech features, which streamed equal offline's to float32 rounding
    assert_same_motion(received[0][1:-1], offline, atol=1e-4)
    live = frames_of(received[1][1:-1], offline.skeleton.num_joints)[2]
    assert np.abs(live - offline.rotations).max() > 1e-3


def test_fbc_frames_equal_synthesize_as_json(models, paths, tmp_path):
    samples, rate = speech_clip("full", seconds=2.4)
    wav = tmp_path / "full.wav"
    sf.write(wav, samples, rate, subtype="FLOAT")
    rows = [[0.0, 0.0, 0.0, 0.0], [1.0, 20.0, 5.0, 30.0], [2.5, 35.0, 30.0, 80.0]]
    path = tmp_path / "walk.csv"
    path.write_text("time,x,z,heading\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    (offline,) = Synthesizer(paths["fbc"]).synthesize(wav, seed=2, root=str(path), style={"height": "85%"})
    with client(models) as c, c.websocket_connect(URL) as ws:
        ws.send_json(
            {
                "type": "open",
                "checkpoint": "m1",
                "sample_rate": rate,
                "encoding": "float32",
                "frames": "json",
                "seed": 2,
                "style": {"height": "85%"},
                "root": {"points": rows},
            }
        )
        send_chunks(ws, samples.astype("<f4").tobytes(), seed=1)
        ws.send_json({"type": "end"})
        messages, code, _ = until_close(ws)
    assert code == 1000 and messages[-1]["frames"] == offline.num_frames
    assert np.abs(offline.positions[:, 0, [0, 2]]).max() > 10  # the root walks
    assert_same_motion(messages[1:-1], offline)


def test_a_style_change_ramps_from_the_next_frame(models, paths, tmp_path):
    pcm, rate, wav = speech_wav(tmp_path, seconds=3.0)
    half = len(pcm) // 2
    synthesizer = Synthesizer(paths["upper"])
    counter = synthesizer.stream(seed=1, sample_rate=rate)
    counter.push(pcm[:half] / np.float32(32768))
    f, ramp = counter.frames_done, 6  # the frame the change starts at; 0.3 s at 20 fps
    with client(models) as c, c.websocket_connect(URL) as ws:
        ws.send_json({"type": "open", "checkpoint": "upper", "seed": 1, "style": {"height": -5.0}})
        ws.send_bytes(pcm[:half].tobytes())
        ws.send_json({"type": "style", "style": {"height": "95%"}, "ramp_seconds": 0.3})
        ws.send_bytes(pcm[half:].tobytes())
        ws.send_json({"type": "end"})
        messages, code, _ = until_close(ws)
    frames = messages[-1]["frames"]
    t = np.arange(frames)
    expected = np.where(t < f, -5.0, -5.0 + 15.0 * np.minimum(1.0, (t - f + 1) / ramp))  # 95% is 10
    assert 0 < f < frames - ramp
    (offline,) = synthesizer.synthesize(wav, seed=1, style={"height": expected})
    assert code == 1000
    assert_same_motion(messages[1:-1], offline)


def closed(c, first, *more, **open_fields) -> tuple[int, str, dict]:
    """(close code, reason, error message) of a stream sent `first` and `more` messages."""
    with c.websocket_connect(URL) as ws:
        for message in (first, *more):
            if isinstance(message, bytes):
                ws.send_bytes(message)
            elif isinstance(message, dict):
                ws.send_json(message)
            else:
                ws.send_text(message)
        messages, code, reason = until_close(ws)
    return code, reason, messages[-1]


OPEN = {"type": "open", "checkpoint": "m0"}


@pytest.mark.parametrize(
    "messages, code, says",
    [
        (["hello"], 1007, "not JSON"),
        ([b"\x00\x01"], 1003, "audio before the stream is open"),
        ([{"type": "end"}], 1008, "before the stream is open"),
        ([{**OPEN, "rate": 16000}], 4400, "unknown field(s) rate; the fields are checkpoint, sample_rate"),
        ([{**OPEN, "style": {"speed": "50%"}}], 4400, "style speed: unknown channel; this checkpoint has: height"),
        ([{**OPEN, "style": {"height": "99%"}}], 4400, "outside the percentiles saved"),
        ([{**OPEN, "checkpoint": "nope"}], 4400, "no checkpoint named 'nope'; choose one of m0 (upper.pt), m1"),
        ([{"type": "open"}], 4400, "several checkpoints; name one"),
        ([{**OPEN, "encoding": "mp3"}], 4400, 'encoding="mp3": use one of int16, float32'),
        ([{**OPEN, "root": [[0, 0, 0, 0]]}], 4400, "not an FB-C model"),
        ([{**OPEN, "checkpoint": "m1"}], 4400, "follows a given root path (FB-C): give one"),
        ([OPEN, b"\x00\x01\x02"], 1007, "not a whole number of int16 samples"),
        ([{**OPEN, "encoding": "float32"}, np.array([0, np.nan], "<f4").tobytes()], 1007, "NaN"),
        ([OPEN, OPEN], 1008, "'open' message in an open stream"),
        ([OPEN, {"type": "style", "style": {"height": True}}], 4400, "style height=true: give a number"),
        ([OPEN, b"\x00" * 5000], 1009, "a message of 5000 bytes; the limit is 4096"),
    ],
)
def test_bad_messages_close_with_a_code_and_reason(models, messages, code, says):
    with client(models, max_message_bytes=4096) as c:
        got, reason, error = closed(c, *messages)
        assert got == code and error["type"] == "error" and error["code"] == code, error
        assert says in error["message"] and reason == close_reason(error["message"])
        assert c.app.state.live.active == 0


def test_idle_client_is_closed_and_a_fast_one_is_served(models, tmp_path):
    pcm, rate, _ = speech_wav(tmp_path, seconds=2.0)
    with client(models, idle_seconds=0.3) as c:
        with c.websocket_connect(URL) as slow:
            slow.send_json(OPEN)
            time.sleep(0.6)  # too slow: nothing sent
            messages, code, reason = until_close(slow)
        assert code == 1008 and reason.startswith("no message for 0.3 s")
        with c.websocket_connect(URL) as fast:  # all at once in 10 ms chunks, nothing read until the end
            fast.send_json(OPEN)
            for i in range(0, len(pcm), 160):
                fast.send_bytes(pcm[i : i + 160].tobytes())
            fast.send_json({"type": "end"})
            messages, code, _ = until_close(fast)
        assert code == 1000 and len(messages) == 2 + 40


def test_a_client_that_leaves_does_not_stop_the_others(models, tmp_path):
    pcm, rate, _ = speech_wav(tmp_path, seconds=2.0)
    with client(models) as c, c.websocket_connect(URL) as stays:
        stays.send_json(OPEN)
        with c.websocket_connect(URL) as leaves:
            leaves.send_json(OPEN)
            leaves.send_bytes(pcm[: len(pcm) // 2].tobytes())
            leaves.receive()  # the skeleton; then gone mid-stream
        stays.send_bytes(pcm.tobytes())
        stays.send_json({"type": "end"})
        messages, code, _ = until_close(stays)
        assert code == 1000 and messages[-1]["frames"] == 40
        deadline = time.monotonic() + 5
        while c.app.state.live.active and time.monotonic() < deadline:
            time.sleep(0.01)
        assert c.app.state.live.active == 0


def test_fifty_streams_past_the_limit_are_refused_and_the_first_go_on(models, tmp_path):
    pcm, rate, _ = speech_wav(tmp_path, seconds=1.0)
    with client(models, max_streams=4) as c:
        open_streams = [c.websocket_connect(URL).__enter__() for _ in range(4)]
        for ws in open_streams:
            ws.send_json(OPEN)
            assert ws.receive_json()["type"] == "skeleton"
        for _ in range(46):
            code, reason, error = closed(c, OPEN)
            assert code == 1013 and reason == "the server holds 4 streams, its limit; try again later"
        for ws in open_streams:
            ws.send_bytes(pcm.tobytes())
            ws.send_json({"type": "end"})
            messages, code, _ = until_close(ws)
            assert code == 1000 and messages[-1]["frames"] == 20
            ws.__exit__(None, None, None)
        assert c.app.state.live.opened == 4


def test_other_hosts_and_origins_are_refused(models):
    from starlette.websockets import WebSocketDisconnect

    with client(models) as c:
        for headers in ({"origin": "http://evil.example"}, {"host": "evil.example:8765"}):
            with pytest.raises(WebSocketDisconnect) as refused, c.websocket_connect(URL, headers=headers):
                pass
            assert refused.value.code == 1008
        with c.websocket_connect(URL, headers={"origin": "http://127.0.0.1:8765"}) as ws:
            ws.send_json(OPEN)
            assert ws.receive_json()["type"] == "skeleton"
        info = c.get("/models").json()
        assert [m["id"] for m in info] == ["m0", "m1"] and info[1]["root_control"] is True


def test_a_long_stream_holds_constant_memory(models):
    synthesizer = models.get("m0")
    stream = LiveStream(synthesizer, OpenRequest(seed=0))
    samples, rate = speech_clip(seconds=5.0)
    chunk = (np.clip(samples, -1, 1) * 32767).astype(np.int16).tobytes()
    tracemalloc.start()
    try:
        sizes = []
        for i in range(12):  # 60 s of audio
            stream.audio(chunk)
            if i in (3, 11):
                sizes.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    assert sizes[1] - sizes[0] < 200_000  # bytes: 40 s more audio keep nothing
    assert stream.stream.frames_done > 1100
    with pytest.raises(Exception, match="keeps no past frames"):
        stream.stream.poses()


def test_the_python_client_over_uvicorn(models, paths, tmp_path):
    from moglow.serve.client import LiveClient, LiveError, stream_wav

    pcm, rate, wav = speech_wav(tmp_path, seconds=2.0)
    with serving(create_app(models)) as port:
        url = f"ws://127.0.0.1:{port}/stream"
        skeleton, frames = stream_wav(url, pcm, rate, checkpoint="m0", seed=3)
        (offline,) = Synthesizer(paths["upper"]).synthesize(wav, seed=3)
        assert [f.index for f in frames] == list(range(offline.num_frames)) and skeleton["fps"] == 20.0
        np.testing.assert_allclose(np.stack([f.rotations for f in frames]), offline.rotations, rtol=0, atol=1e-5)
        with (
            pytest.raises(LiveError, match="unknown channel") as refused,
            LiveClient(url, checkpoint="m0", style={"x": 1}),
        ):
            pass
        assert refused.value.code == 4400
