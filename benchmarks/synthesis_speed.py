"""Synthesis speed: milliseconds per frame and real-time factor, float32 and int8.

    .venv/bin/python benchmarks/synthesis_speed.py [--frames 100] [--threads 1,2] [--repeats 1]
        [--checkpoint RUN/best.pt --corpus CORPUS]

For the `preferred` and `cpu-small` presets (randomly initialised weights of the preset's
size: speed does not depend on their values) it samples `--frames` frames frame by frame at
batch 1 and 8 with 1 and 2 threads, through the synthesis rollout
(`moglow.synthesis.rollout.Rollout` over `MoGlow.step` through its frame flow, on
`moglow.flows.FrameFlow`) in float32 and int8 (dynamic quantisation), and through a loop of
`MoGlow.step` (the model's own step, on its FlowStack) for reference, and streaming at batch 1 with audio in
chunks of one frame (each frame's speech inputs then cost a product of their own). A frame
step at batch 8 gives 8 frames. With --repeats N each configuration is timed N times and the fastest reported (on a busy
machine the slower ones measure the other processes). Real-time factor = (1 / fps) /
(seconds per frame step): above 1 is faster than real time. Streaming latency, from a frame's instant in the audio to
its pose: `StreamingSynthesizer.latency_seconds` (r / fps, 1 s for r = 20, plus half an FFT
window, 64 ms) plus the measured time per streamed frame.

With --checkpoint and --corpus it also reports the mean log-likelihood per frame (nats) of
the corpus's test split under the float32 and int8 weights, in windows of --window frames.
Prints a Markdown report.
"""

from __future__ import annotations

import argparse
import time

import torch

from moglow.audio import SpeechFeatureConfig
from moglow.data.corpus import Corpus
from moglow.model.moglow import MoGlow
from moglow.synthesis.checkpoint import load_checkpoint
from moglow.synthesis.rollout import Rollout
from moglow.synthesis.speech_stream import StreamingSpeechFeatures
from moglow.training.presets import PRESETS

FPS = 20.0
MOTION_DIM = 45  # the paper's shape: zeggs-067's upper body, 15 joints of 3 exponential-map channels
SPEECH_DIM = 27
STYLE_DIM = 1


def preset_model(preset: str) -> MoGlow:
    config = PRESETS[preset].model_config(MOTION_DIM, SPEECH_DIM, STYLE_DIM)
    return MoGlow(config, generator=0).eval()


def time_fast(model: MoGlow, frame_flow, batch: int, frames: int, warmup: int = 5) -> float:
    """Seconds per frame step of the offline frame loop (speech inputs prepared in one block)."""
    speech = torch.randn(warmup + frames + model.config.lookahead, SPEECH_DIM)
    style = torch.zeros(len(speech), STYLE_DIM)
    generators = [torch.Generator().manual_seed(i) for i in range(batch)]
    rollout = Rollout(model, frame_flow, torch.zeros(MOTION_DIM), generators, lambda a, b: style[a:b])
    rollout.push(speech[: warmup + model.config.lookahead])
    with model.sampling():
        start = time.perf_counter()
        rollout.push(speech[warmup + model.config.lookahead :])
        return (time.perf_counter() - start) / frames


def time_stream(model: MoGlow, frame_flow, frames: int, warmup: int = 5) -> float:
    """Seconds per frame when streaming audio in chunks of one frame (800 samples at 16 kHz):
    incremental speech features, then one frame's speech inputs and step."""
    config = SpeechFeatureConfig()
    hop = int(config.hop_length)
    audio = 0.1 * torch.randn(
        (warmup + frames + model.config.lookahead + 2) * hop, generator=torch.Generator().manual_seed(0)
    )
    audio = audio.numpy()
    features = StreamingSpeechFeatures(config, config.sample_rate)
    rollout = Rollout(
        model,
        frame_flow,
        torch.zeros(MOTION_DIM),
        [torch.Generator().manual_seed(0)],
        lambda a, b: torch.zeros(b - a, STYLE_DIM),
    )
    chunks = [audio[i : i + hop] for i in range(0, len(audio), hop)]
    for chunk in chunks[: warmup + model.config.lookahead + 2]:
        rollout.push(torch.from_numpy(features.push(chunk)))
    start, done = time.perf_counter(), rollout.frames_done
    for chunk in chunks[warmup + model.config.lookahead + 2 :]:
        rollout.push(torch.from_numpy(features.push(chunk)))
    return (time.perf_counter() - start) / (rollout.frames_done - done)


def speed_table(presets: list[str], threads: list[int], frames: int, repeats: int = 1) -> None:
    """Print the speed table row by row, each time the fastest of `repeats`."""

    def best(timer, *args):
        return min(timer(*args) for _ in range(repeats))

    print("| preset | threads | weights | batch | ms / frame step | real-time factor | streaming latency (ms) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    config = SpeechFeatureConfig()
    audio_latency = StreamingSpeechFeatures(config, config.sample_rate).latency_seconds  # half a window
    for preset in presets:
        model = preset_model(preset)
        lookahead = model.config.lookahead / FPS
        samplers = {"float32": model.frame_flow(), "int8": model.frame_flow("int8")}
        reference = model.frame_flow("reference")
        for n in threads:
            torch.set_num_threads(n)
            for batch in (1, 8):
                timings = {name: best(time_fast, model, s, batch, frames) for name, s in samplers.items()}
                timings["float32, reference (StackFrames)"] = best(
                    time_fast, model, reference, batch, max(10, frames // 5)
                )
                if batch == 1:
                    timings.update(
                        {f"{name}, streaming": best(time_stream, model, s, frames) for name, s in samplers.items()}
                    )
                for name, seconds in timings.items():
                    latency = f"{1000 * (lookahead + audio_latency + seconds):.0f}" if "streaming" in name else ""
                    print(
                        f"| {preset} | {n} | {name} | {batch} | {1000 * seconds:.1f} | {1 / FPS / seconds:.2f} "
                        f"| {latency} |",
                        flush=True,
                    )


def test_windows(corpus: Corpus, window: int) -> list[dict[str, torch.Tensor]]:
    """Non-overlapping windows of `window` frames covering the test split."""
    out = []
    for segment in corpus.segments("test"):
        for offset in range(0, segment.length - window + 1, window):
            arrays = corpus.window(segment, offset, window)
            out.append({k: torch.from_numpy(v.copy())[None] for k, v in arrays.items()})
    return out


def likelihood_table(checkpoint_path: str, corpus_dir: str, window: int) -> list[str]:
    checkpoint = load_checkpoint(checkpoint_path)
    corpus = Corpus.load(corpus_dir)
    columns = [corpus.style_names.index(n) for n in checkpoint.style["names"]]
    windows = test_windows(corpus, window)
    if not windows:
        return [f"(no test windows of {window} frames in {corpus_dir})"]
    model = checkpoint.model
    samplers = {"float32": model.frame_flow(), "int8": model.frame_flow("int8")}
    per_frame = {name: [] for name in ["MoGlow.log_likelihood", *samplers]}
    with torch.inference_mode():
        for w in windows:
            style = w["style"][..., columns]
            per_frame["MoGlow.log_likelihood"].append(model.log_likelihood(w["motion"], w["speech"], style))
            for name, sampler in samplers.items():
                per_frame[name].append(model.log_likelihood(w["motion"], w["speech"], style, frames=sampler))
    ll = {name: torch.cat(v, dim=1) for name, v in per_frame.items()}
    gap = ll["int8"] - ll["float32"]
    frames = ll["float32"].numel()
    return [
        f"Test split of {corpus_dir}: {len(windows)} windows of {window} frames ({frames} scored frames), "
        f"checkpoint {checkpoint_path} (step {checkpoint.step}).",
        "",
        "| weights | mean log-likelihood (nats / frame) |",
        "| --- | --- |",
        *[f"| {name} | {v.mean().item():.4f} |" for name, v in ll.items()],
        "",
        f"int8 - float32: mean {gap.mean().item():+.4f} nats / frame, mean |difference| per frame "
        f"{gap.abs().mean().item():.4f}, largest {gap.abs().max().item():.4f}; fast float32 vs "
        f"MoGlow.log_likelihood: largest |difference| "
        f"{(ll['float32'] - ll['MoGlow.log_likelihood']).abs().max().item():.2e}.",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100, help="timed frame steps per configuration")
    parser.add_argument("--threads", default="1,2", help="comma-separated torch thread counts")
    parser.add_argument("--repeats", type=int, default=1, help="timings per configuration; the fastest is reported")
    parser.add_argument("--presets", default="preferred,cpu-small")
    parser.add_argument("--checkpoint", default=None, help="trained checkpoint for the int8 likelihood check")
    parser.add_argument("--corpus", default=None, help="its corpus (the test split is scored)")
    parser.add_argument("--window", type=int, default=80, help="frames per scored test window")
    args = parser.parse_args()

    print("## Synthesis speed\n")
    speed_table(args.presets.split(","), [int(n) for n in args.threads.split(",")], args.frames, args.repeats)
    if args.checkpoint and args.corpus:
        print("\n## int8 log-likelihood check\n")
        print("\n".join(likelihood_table(args.checkpoint, args.corpus, args.window)))


if __name__ == "__main__":
    main()
