"""Live latency of `moglow serve`, measured from the client's side.

    .venv/bin/python benchmarks/serve_latency.py [--preset cpu-small] [--lookaheads 20,5]
        [--streams 1,4,8] [--seconds 10] [--threads 2]

For each lookahead (frames) it saves a checkpoint of the preset's size with random weights
(speed does not depend on their values) on an upper-body pipeline fitted to a zeggs-9j take,
starts `moglow serve` on it in its own process (float32, then --quantize for int8; --threads
torch threads), and plays the take's speech to it from N client threads at once, in real time,
in 20 ms chunks of int16 at 16 kHz. Latency of frame t: the time its pose arrives minus the
time the chunk holding the audio of its instant (t / fps) was sent. A stream keeps real time
when its latency does not grow: the median latency of its last quarter of frames is within
0.1 s of its first quarter's. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from moglow.audio import SpeechFeatureConfig, load_wav
from moglow.formats.checkpoint import save_checkpoint
from moglow.model.moglow import MoGlow
from moglow.motion.bvh import read_bvh
from moglow.motion.pipeline import MotionPipeline, PipelineConfig
from moglow.training.presets import PRESETS

TAKE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "zeggs-9j" / "001_Neutral_0_x_1_0"
CHUNK_SECONDS = 0.02


def checkpoint(path: Path, preset: str, lookahead: int) -> Path:
    """A random-weight checkpoint of the preset with `lookahead` frames, one style channel."""
    motion = read_bvh(TAKE.with_suffix(".bvh"))
    motion = motion.slice(0, int(8 * motion.fps))
    pipeline = MotionPipeline(PipelineConfig(fps=20.0, joints="upper-body", root="hip-centric"), motion.skeleton)
    pipeline.fit(pipeline.to_target_rate(motion))
    speech = SpeechFeatureConfig()
    config = replace(PRESETS[preset].model_config(pipeline.num_features, speech.num_features, 1), lookahead=lookahead)
    model = MoGlow(config, generator=0).eval()
    model.set_normalisation(np.zeros(speech.num_features), np.ones(speech.num_features), [0.0], [1.0])
    style = {
        "names": ["height"],
        "channels": [{"name": "height", "source": "height"}],
        "percentiles": {"height": {"5": -1.0, "50": 0.0, "95": 1.0}},
    }
    style["window_seconds"] = 4.0
    save_checkpoint(path, model, pipeline.to_dict(), speech.to_dict(), style, PRESETS[preset].to_dict(), 0)
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve(path: Path, port: int, threads: int, quantize: bool) -> subprocess.Popen:
    command = [sys.executable, "-m", "moglow", "serve", str(path), "--port", str(port), "--threads", str(threads)]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    process = subprocess.Popen(command + (["--quantize"] if quantize else []), env=env, stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return process
        except OSError:
            time.sleep(0.2)
    process.kill()
    raise RuntimeError("moglow serve did not start")


def one_stream(url: str, pcm: np.ndarray, rate: int, out: list) -> None:
    """Play pcm in real time; append (latencies (T,) seconds, latency_seconds) to out."""
    from websockets.sync.client import connect

    chunk = round(CHUNK_SECONDS * rate)
    with connect(url, max_size=None) as ws:
        ws.send(json.dumps({"type": "open", "sample_rate": rate}))
        skeleton = json.loads(ws.recv())
        if skeleton["type"] != "skeleton":
            raise RuntimeError(skeleton["message"])
        fps = skeleton["fps"]
        sent = np.zeros(len(range(0, len(pcm), chunk)))

        def sender():
            start = time.perf_counter()
            for k, i in enumerate(range(0, len(pcm), chunk)):
                time.sleep(max(0.0, start + i / rate - time.perf_counter()))
                sent[k] = time.perf_counter()
                ws.send(pcm[i : i + chunk].tobytes())

        thread = threading.Thread(target=sender)
        thread.start()
        received = []
        frames = int(len(pcm) / rate * fps) - 2 * round(fps)  # those before the end padding
        while len(received) < frames:
            data = ws.recv()
            if isinstance(data, bytes):
                received.append(time.perf_counter())
        thread.join()
        ws.send(json.dumps({"type": "end"}))
        while not isinstance(data := ws.recv(), str) or json.loads(data)["type"] != "end":
            pass
    instants = (np.arange(frames) / fps * rate).round().astype(int) // chunk
    out.append((np.array(received) - sent[instants], skeleton["latency_seconds"]))


def run(url: str, streams: int, pcm: np.ndarray, rate: int) -> dict:
    results: list = []
    threads = [threading.Thread(target=one_stream, args=(url, pcm, rate, results)) for _ in range(streams)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    latencies = np.concatenate([r[0] for r in results])
    quarter = [len(r[0]) // 4 for r in results]
    keeps = sum(np.median(r[0][-q:]) - np.median(r[0][:q]) < 0.1 for r, q in zip(results, quarter))
    return {
        "median": float(np.median(latencies)),
        "p95": float(np.percentile(latencies, 95)),
        "model": results[0][1],
        "keeps": int(keeps),
        "streams": streams,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="cpu-small")
    parser.add_argument("--lookaheads", default="20,5")
    parser.add_argument("--streams", default="1,4,8")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    samples, rate = load_wav(TAKE.with_suffix(".wav"))
    samples = samples[int(10 * rate) : int((10 + args.seconds) * rate)]
    pcm = np.clip(np.round(samples * 32768), -32768, 32767).astype("<i2")
    print(
        f"{args.preset}, {args.threads} threads, {args.seconds:g} s of speech per stream, {CHUNK_SECONDS * 1000:g} ms chunks\n"
    )
    print("| lookahead | weights | streams | model latency (s) | median (s) | p95 (s) | streams keeping real time |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as folder:
        for lookahead in map(int, args.lookaheads.split(",")):
            path = checkpoint(Path(folder) / f"r{lookahead}.pt", args.preset, lookahead)
            for quantize in (True, False):
                port = free_port()
                process = serve(path, port, args.threads, quantize)
                try:
                    for streams in map(int, args.streams.split(",")):
                        r = run(f"ws://127.0.0.1:{port}/stream", streams, pcm, rate)
                        weights = "int8" if quantize else "float32"
                        print(
                            f"| {lookahead / 20:.2f} s | {weights} | {streams} | {r['model']:.3f} | {r['median']:.3f} "
                            f"| {r['p95']:.3f} | {r['keeps']} of {streams} |",
                            flush=True,
                        )
                finally:
                    process.terminate()
                    process.wait(10)


if __name__ == "__main__":
    main()
