"""Training throughput and peak memory of MoGlow presets on CPU (or GPU with --accelerator).

    .venv/bin/python benchmarks/train_throughput.py [--presets preferred] [--threads 2]
        [--steps 3] [--warmup 1] [--window 120] [--batch 80] [--corpus CORPUS]
        [--set key=value ...] [--accelerator cpu]

The defaults are the paper's shapes: zeggs-067's upper body (45 pose channels, 27 mel bands,
prepared into a temporary folder), K = 16, H = 512, 2 LSTM layers, tau 5, r 20 (`preferred`),
batch 80, windows of 120 frames, of which 95 are scored. Each preset runs in its own process
(so peak memory is its own): the real Lightning training loop (MoGlowModule: data dropout,
teacher-forced NLL, value + norm clipping, Adam, Noam) at the run's precision (`--set
precision=...`; auto: bf16-mixed where the hardware runs bfloat16 fast). It times `--steps`
optimiser steps after `--warmup` and reports the fastest (the least disturbed by other
processes) and the median, as

    scored frames/s = batch x (window - tau - r) / seconds per step (the teacher-forced frames
    that carry the loss: the unit to compare), and
    window frames/s = batch x window frames / seconds per step;

peak memory is the process's maximum resident set size. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "zeggs-067"


def run_one(args) -> dict:
    """Time one preset in this process; returns the figures."""
    import lightning.pytorch as pl
    import torch

    from moglow.data.corpus import Corpus
    from moglow.data.windows import WindowDataset
    from moglow.model.moglow import MoGlow
    from moglow.training.module import MoGlowModule
    from moglow.training.overrides import apply_overrides
    from moglow.training.precision import check_precision, resolve_precision
    from moglow.training.presets import preset_config

    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # as `moglow.training.train` does
    overrides = [f"window_frames={args.window}", f"max_steps={args.warmup + args.steps}", *args.set]
    if args.batch:
        overrides.append(f"batch_size={args.batch}")
    config = apply_overrides(preset_config(args.one), overrides)
    corpus = Corpus.load(args.corpus)
    dims = corpus.dims()
    model_config = config.model_config(dims["motion"], dims["speech"], 0)
    windows = WindowDataset(corpus, "train", config.window_frames, 0)
    gpu = args.accelerator == "gpu"
    check_precision(config.precision, gpu)
    precision = resolve_precision(config.precision, gpu)
    micro = config.micro_batch_size(gpu)
    model = MoGlow(model_config, generator=0)
    norm = corpus.manifest["normalisation"]["speech"]
    model.set_normalisation(norm["mean"], norm["std"])
    module = MoGlowModule(model, config, windows, [], micro)

    class Clock(pl.Callback):
        """Wall time at the end of each optimiser step (data loading included)."""

        ends: list[float] = []

        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
            if (batch_idx + 1) % pl_module.accumulate == 0:
                self.ends.append(time.perf_counter())

    clock = Clock()
    start = time.perf_counter()
    trainer = pl.Trainer(
        accelerator=args.accelerator,
        devices=1,
        max_steps=config.max_steps,
        max_epochs=-1,
        logger=False,
        accumulate_grad_batches=module.accumulate,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
        num_sanity_val_steps=0,
        callbacks=[clock],
        use_distributed_sampler=False,
        precision=precision,
    )
    trainer.fit(module)
    timed = [b - a for a, b in zip([start, *clock.ends], clock.ends)][args.warmup :]
    window, predicted = config.window_frames, config.window_frames - config.tau - config.lookahead
    best, median = min(timed), statistics.median(timed)
    return {
        "preset": args.one,
        "precision": precision,
        "batch": config.batch_size,
        "micro_batch": micro,
        "window": window,
        "threads": args.threads,
        "parameters": sum(p.numel() for p in module.model.parameters()),
        "seconds_per_step_best": best,
        "seconds_per_step_median": median,
        "window_frames_per_s": config.batch_size * window / best,
        "scored_frames_per_s": config.batch_size * predicted / best,
        "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
    }


def one_command(preset: str, corpus, args, accelerator: str, sets: list[str]) -> list[str]:
    """The command that times `preset` on `corpus` in a process of its own, at args.threads,
    steps, warmup, window and batch; its last stdout line is its figures as JSON."""
    command = [sys.executable, str(Path(__file__).resolve()), "--one", preset, "--corpus", str(corpus)]
    for option in ("threads", "steps", "warmup", "window", "batch"):
        command += [f"--{option}", str(getattr(args, option))]
    command += ["--accelerator", accelerator]
    for item in sets:
        command += ["--set", item]
    return command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", default="preferred")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--window", type=int, default=120)
    parser.add_argument("--batch", type=int, default=80, help="batch size (0: the preset's)")
    parser.add_argument("--corpus", type=Path, help="a prepared corpus (default: zeggs-067 upper body, prepared here)")
    parser.add_argument("--set", action="append", default=[], help="TrainConfig override key=value")
    parser.add_argument("--accelerator", default="cpu")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(run_one(args)))
        return

    with tempfile.TemporaryDirectory() as tmp:
        if args.corpus is None:
            from moglow.data.prepare import prepare_corpus

            args.corpus = prepare_corpus(DATA, Path(tmp) / "corpus", progress=False)  # upper body
        rows = []
        for preset in args.presets.split(","):
            command = one_command(preset, args.corpus, args, args.accelerator, args.set)
            out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
            rows.append(json.loads(out.strip().splitlines()[-1]))

    print(
        "| preset | precision | batch (micro) x window | threads | parameters | s/step (best, median) | "
        "scored frames/s | window frames/s | peak RSS |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['preset']} | {r['precision']} | {r['batch']} ({r['micro_batch']}) x {r['window']} | {r['threads']} | "
            f"{r['parameters'] / 1e6:.1f} M | {r['seconds_per_step_best']:.2f}, {r['seconds_per_step_median']:.2f} | "
            f"**{r['scored_frames_per_s']:.0f}** | {r['window_frames_per_s']:.0f} | {r['peak_rss_gb']:.2f} GB |"
        )


if __name__ == "__main__":
    main()
