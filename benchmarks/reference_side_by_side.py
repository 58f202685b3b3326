"""The authors' StyleGestures code and moglow, timed in one run at the same shapes: ratios.

    .venv/bin/python benchmarks/reference_side_by_side.py --reference DIR
        [--reference-hparams preferred] [--threads 2] [--steps 3] [--warmup 1] [--frames 30]
        [--interleave 1] [--skip-training] [--skip-sampling] [--preset preferred]
        [--batch 80] [--window 120] [--corpus CORPUS]

DIR is a checkout of https://github.com/simonalexanderson/StyleGestures outside this
repository (DEVELOPERS.md says how). Its licence forbids redistribution: moglow holds none of
its code. This script imports its `glow` package from DIR at run time (`glow.models.Glow`,
`glow.config.JsonConfig` for DIR/hparams/preferred/style_gestures.json, or `paper_version`, or
a JSON path, with `--reference-hparams`; devices set to cpu) and calls it; its own loops below
do what the authors' trainer and generator do with it:

- **Training**, the authors': init_lstm_hidden, forward of x (B, C, T) and cond (B, Ccond, T)
  to nll, `Glow.loss_generative`, backward, `clip_grad_value_` and `clip_grad_norm_` at their
  hparams' Train.max_grad_clip and max_grad_norm, an Adam step at their Optim.args (lr 1.5e-3);
  random standardised tensors, T = window - tau - r = 95 scored frames. As their trainer's first
  step does, one data pass initialises ActNorm before anything is timed. (Their dataset's data
  dropout, a numpy mask per item, is not timed; moglow's windows and dropout are.)
- **Training**, moglow: `train_throughput.py --one` (the real Lightning loop) at the same
  threads, steps, warm-up, batch and window, `--set precision=32-true`, and `bf16-mixed` where
  /proc/cpuinfo has avx512_bf16 or amx_bf16 (otherwise skipped with a note).
- **Sampling**, the authors': per frame `graph(z=None, cond=cond, eps_std=1.0, reverse=True)`
  with cond (B, Ccond, 1) built from the last tau sampled poses and the speech window t - tau ..
  t + r, as their generator's loop does (our own loop), for a model built with
  Train.batch_size = the sampling batch (their prior's z shape). ActNorm is marked initialised.
- **Sampling**, moglow: `synthesis_speed.py`'s `preset_model` and `time_fast` (the synthesis
  rollout through `MoGlow.step`), float32 and int8.

Shapes are moglow's: pose and control widths are what the preset builds from the corpus
prepared as train_throughput.py does it (zeggs-067's upper body: 45 pose channels, 27 mel
bands; `preferred`: K 16, H 512, 2 LSTM layers, tau 5, r 20, so 5 x 45 + 26 x 27 = 927 control
channels in training). For sampling, synthesis_speed.py's model has one style channel (928): the
authors' sampling model gets the same width, a zero style column appended to its cond. The
authors' K and H come from their hparams; the header says both sides' and notes a mismatch
(their FlowNet builds 2-layer LSTMs whatever Glow.num_layers says).

Each system runs in its own process (peak RSS = its maximum resident set size), one at a time;
with `--interleave N` the authors'/moglow pairs run N times alternately, each run is reported
and the median ratio over runs. Training reports the fastest optimiser step of a run (the least
disturbed by other processes) and the median; scored frames/s = batch x 95 / seconds per step;
the ratio is moglow's scored frames/s over the authors' in the same run. Sampling: ms per frame
at batch 1, ms per frame step (8 frames) at batch 8, after 5 warm-up frames; speed-up = the
authors' time over moglow's. Prints Markdown: header lines (CPU model, its amx_tile, amx_bf16,
avx512_bf16 and avx2 flags, threads, torch) and the tables; progress goes to stderr.

Runtime shims for the authors' code on torch 2.13 / numpy 2: none were needed (their
`Permute2d` uses the removed `np.long`, but only for the "shuffle" and "reverse" permutations,
not their hparams' "invconv"; Python's DeprecationWarnings for invalid escape sequences in their
glow/utils.py are harmless). Their files are not modified: bytecode is not written into DIR
and their constructors' prints go to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
FLAGS = ("amx_tile", "amx_bf16", "avx512_bf16", "avx2")
BF16_FLAGS = ("avx512_bf16", "amx_bf16")
BATCHES = (1, 8)  # sampling batches
SAMPLE_WARMUP = 5  # frames, as synthesis_speed.time_fast


def cpu_info(path: str = "/proc/cpuinfo") -> tuple[str, set[str]]:
    """(CPU model name, its flags) from /proc/cpuinfo's first processor."""
    model, flags = platform.processor() or "unknown", set()
    try:
        text = Path(path).read_text()
    except OSError:
        return model, flags
    named = False
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and not named:
            model, named = value.strip(), True
        elif key == "flags" and not flags:
            flags = set(value.split())
    return model, flags


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB on Linux, as train_throughput


# ---- the authors' code, in its own process -------------------------------------------------


def authors_model(args, spec: dict, batch: int):
    """(graph, hparams, Glow) of the authors' model from --reference, on the CPU, with
    Train.batch_size = batch; --hidden and --K (for tests) override their hparams."""
    sys.dont_write_bytecode = True  # write nothing into their checkout
    sys.path.insert(0, str(args.reference))
    from glow.config import JsonConfig
    from glow.models import Glow

    d = JsonConfig(str(args.hparams_path)).to_dict()
    d["Device"] = {**d.get("Device", {}), "glow": ["cpu"], "data": "cpu"}
    d["Train"]["batch_size"] = batch
    if args.hidden:
        d["Glow"]["hidden_channels"] = args.hidden
    if args.K:
        d["Glow"]["K"] = args.K
    hparams = JsonConfig(d)
    with contextlib.redirect_stdout(sys.stderr):  # their constructors print shapes
        graph = Glow(spec["pose"], spec["control"], hparams)
    return graph, hparams, Glow


def authors_train(args, spec: dict) -> dict:
    import torch

    torch.set_num_threads(args.threads)
    graph, hparams, Glow = authors_model(args, spec, args.batch)
    scored = args.window - spec["tau"] - spec["lookahead"]
    generator = torch.Generator().manual_seed(0)
    x = torch.randn(args.batch, spec["pose"], scored, generator=generator)
    cond = torch.randn(args.batch, spec["control"], scored, generator=generator)
    optimizer = torch.optim.Adam(graph.parameters(), **hparams.Optim.args.to_dict())
    clip, norm = hparams.Train.max_grad_clip, hparams.Train.max_grad_norm
    graph.train()
    graph.init_lstm_hidden()  # their first step: a data pass initialises ActNorm
    with torch.no_grad():
        graph(x, cond)
    times = []
    for _ in range(args.warmup + args.steps):
        start = time.perf_counter()
        graph.init_lstm_hidden()
        _, nll = graph(x=x, cond=cond)
        loss = Glow.loss_generative(nll)
        optimizer.zero_grad()
        loss.backward()
        if clip is not None and clip > 0:
            torch.nn.utils.clip_grad_value_(graph.parameters(), clip)
        if norm is not None and norm > 0:
            torch.nn.utils.clip_grad_norm_(graph.parameters(), norm)
        optimizer.step()
        times.append(time.perf_counter() - start)
    if not torch.isfinite(loss):
        raise RuntimeError(f"the authors' loss is {loss.item()}")
    timed = times[args.warmup :]
    best = min(timed)
    return {
        "precision": "32-true",
        "batch": args.batch,
        "micro_batch": args.batch,
        "window": args.window,
        "parameters": sum(p.numel() for p in graph.parameters()),
        "seconds_per_step_best": best,
        "seconds_per_step_median": statistics.median(timed),
        "scored_frames_per_s": args.batch * scored / best,
        "peak_rss_gb": peak_rss_gb(),
    }


def authors_sample(args, spec: dict) -> dict:
    """Seconds per frame step at each sampling batch through the authors' reverse flow."""
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)
    tau, lookahead, pose, speech_dim = spec["tau"], spec["lookahead"], spec["pose"], spec["speech"]
    out = {}
    for batch in BATCHES:
        graph, _, _ = authors_model(args, spec, batch)
        graph.set_actnorm_init(True)
        graph.eval()
        rng = np.random.default_rng(0)
        frames = SAMPLE_WARMUP + args.frames
        speech = rng.standard_normal((batch, frames + tau + lookahead, speech_dim), dtype=np.float32)
        style = np.zeros((batch, spec["style"]), np.float32)
        past = np.zeros((batch, tau, pose), np.float32)  # a mean pose
        graph.init_lstm_hidden()
        for i in range(frames):
            if i == SAMPLE_WARMUP:
                start = time.perf_counter()
            window = speech[:, i : i + tau + 1 + lookahead]
            cond = np.concatenate([past.reshape(batch, -1), window.reshape(batch, -1), style], axis=1)
            sampled = graph(z=None, cond=torch.from_numpy(cond[:, :, None]), eps_std=1.0, reverse=True)
            sampled = sampled.numpy()[:, :, 0]
            past = np.concatenate([past[:, 1:], sampled[:, None]], axis=1)
        out[str(batch)] = (time.perf_counter() - start) / args.frames
        if not np.isfinite(past).all():
            raise RuntimeError("the authors' samples are not finite")
        del graph
    return {"seconds": {"float32": out}, "peak_rss_gb": peak_rss_gb()}


# ---- moglow, in its own process -------------------------------------------------------------


def moglow_sample(args) -> dict:
    """synthesis_speed.py's timing of the preset, float32 and int8, at each sampling batch."""
    import synthesis_speed
    import torch

    torch.set_num_threads(args.threads)
    model = synthesis_speed.preset_model(args.preset)
    seconds = {}
    for name in ("float32", "int8"):
        frame_flow = model.frame_flow("fast" if name == "float32" else name)
        seconds[name] = {
            str(b): synthesis_speed.time_fast(model, frame_flow, b, args.frames, SAMPLE_WARMUP) for b in BATCHES
        }
    return {"seconds": seconds, "peak_rss_gb": peak_rss_gb()}


def moglow_train_command(args, precision: str) -> list[str]:
    import train_throughput

    return train_throughput.one_command(args.preset, args.corpus, args, "cpu", [f"precision={precision}"])


# ---- the run --------------------------------------------------------------------------------


def run_process(command: list[str], what: str) -> dict:
    """Run one measurement process; its last stdout line is its JSON figures."""
    print(f"  {what} ...", file=sys.stderr, flush=True)
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        sys.stderr.write(done.stderr[-4000:])
        raise SystemExit(f"reference_side_by_side: {what} failed (exit {done.returncode}); its stderr is above")
    print(f"  {what}: {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def own_command(args, one: str, spec: dict) -> list[str]:
    command = [sys.executable, __file__, "--one", one, "--spec", json.dumps(spec), "--reference", str(args.reference)]
    command += ["--reference-hparams", str(args.hparams_path), "--threads", str(args.threads)]
    command += ["--steps", str(args.steps), "--warmup", str(args.warmup), "--frames", str(args.frames)]
    command += ["--batch", str(args.batch), "--window", str(args.window), "--preset", args.preset]
    if args.hidden:
        command += ["--hidden", str(args.hidden)]
    if args.K:
        command += ["--K", str(args.K)]
    return command


def spec_of(model_config) -> dict:
    """The shapes both systems get, from a sized MoGlowConfig."""
    c = model_config
    spec = {
        "pose": c.pose_dim,
        "speech": c.external_dim,
        "style": c.style_dim,
        "tau": c.tau,
        "lookahead": c.lookahead,
        "control": c.control_dim,
    }
    built = c.tau * c.pose_dim + c.speech_window * c.external_dim + c.style_dim
    if built != c.control_dim:  # the authors' loop builds cond in this order and width
        raise SystemExit(f"reference_side_by_side: moglow's control has {c.control_dim} channels, not {built}")
    return spec


def describe_authors(args) -> list[str]:
    """Header lines on the authors' checkout and hparams, and moglow's preset."""
    from moglow.training.presets import preset_config

    hp = json.loads(Path(args.hparams_path).read_text())
    glow, train, optim = hp["Glow"], hp["Train"], hp["Optim"]["args"]
    K, hidden = args.K or glow["K"], args.hidden or glow["hidden_channels"]
    git = subprocess.run(
        ["git", "-C", str(args.reference), "rev-parse", "--show-toplevel", "--short", "HEAD"],
        capture_output=True,
        text=True,
    ).stdout.split()
    commit = git[1] if len(git) == 2 and Path(git[0]).resolve() == args.reference else ""  # its own repository
    m = preset_config(args.preset).moglow
    lines = [
        f"- Authors': {args.reference}" + (f" (commit {commit})" if commit else "") + f", hparams {args.hparams_path}:"
        f" K {K}, H {hidden}, LSTM layers 2, Adam lr {optim['lr']}, grad clip value {train['max_grad_clip']},"
        f" norm {train['max_grad_norm']}.",
        f"- moglow: preset `{args.preset}`: K {m.num_steps}, H {m.hidden}, LSTM layers {m.conditioner_layers}.",
    ]
    if (K, hidden, 2) != (m.num_steps, m.hidden, m.conditioner_layers):
        lines.append("- **Note: the two models' sizes differ**; the ratios compare different models.")
    return lines


def training_table(runs: list[list[dict]]) -> list[str]:
    lines = [
        "| run | system | precision | batch (micro) x window | parameters | s/step (best, median) "
        "| scored frames/s | vs authors' | peak RSS |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    ratios: dict[str, list[tuple[float, float]]] = {}
    for i, rows in enumerate(runs, 1):
        authors = rows[0]["scored_frames_per_s"]
        for r in rows:
            key = f"{r['system']} | {r['precision']}"
            ratios.setdefault(key, []).append((r["scored_frames_per_s"], r["scored_frames_per_s"] / authors))
            lines.append(
                f"| {i} | {key} | {r['batch']} ({r['micro_batch']}) x {r['window']} | {r['parameters'] / 1e6:.2f} M "
                f"| {r['seconds_per_step_best']:.2f}, {r['seconds_per_step_median']:.2f} "
                f"| {r['scored_frames_per_s']:.0f} | **{r['scored_frames_per_s'] / authors:.2f}x** "
                f"| {r['peak_rss_gb']:.2f} GB |"
            )
    if len(runs) > 1:
        for key, values in ratios.items():
            speed = statistics.median(v[0] for v in values)
            if key.startswith("authors'"):
                lines.append(f"| median of {len(runs)} | {key} | | | | {speed:.0f} | | |")
            else:
                each = ", ".join(f"{v[1]:.2f}" for v in values)
                median = statistics.median(v[1] for v in values)
                lines.append(f"| median of {len(runs)} | {key} | | | | {speed:.0f} | **{median:.2f}x** ({each}) | |")
    return lines


def sampling_table(runs: list[tuple[dict, dict]]) -> list[str]:
    lines = [
        "| run | system | weights | ms / frame, batch 1 | ms / frame step, batch 8 | speed-up vs authors' (batch 1, 8) "
        "| peak RSS |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    speedups: dict[str, list[tuple[float, float]]] = {}
    for i, (authors, moglow) in enumerate(runs, 1):
        a = authors["seconds"]["float32"]
        rows = [("authors'", "float32", a, authors["peak_rss_gb"])]
        rows += [("moglow", name, s, moglow["peak_rss_gb"]) for name, s in moglow["seconds"].items()]
        for system, weights, s, rss in rows:
            up = tuple(a[str(b)] / s[str(b)] for b in BATCHES)
            speedups.setdefault(f"{system} | {weights}", []).append(up)
            lines.append(
                f"| {i} | {system} | {weights} | {1000 * s['1']:.1f} | {1000 * s['8']:.1f} "
                f"| **{up[0]:.2f}x, {up[1]:.2f}x** | {rss:.2f} GB |"
            )
    if len(runs) > 1:
        for key, values in speedups.items():
            if not key.startswith("authors'"):
                medians = [statistics.median(v[j] for v in values) for j in range(len(BATCHES))]
                lines.append(f"| median of {len(runs)} | {key} | | | **{medians[0]:.2f}x, {medians[1]:.2f}x** | |")
    return lines


def parse_args(argv: list[str] | None = None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reference", type=Path, required=True, help="a checkout of the authors' StyleGestures")
    parser.add_argument(
        "--reference-hparams",
        default="preferred",
        help="preferred or paper_version (DIR/hparams/NAME/style_gestures.json), or a JSON file",
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=3, help="timed optimiser steps per run")
    parser.add_argument("--warmup", type=int, default=1, help="untimed optimiser steps before them")
    parser.add_argument("--frames", type=int, default=30, help="timed sampling frame steps per configuration")
    parser.add_argument("--interleave", type=int, default=1, help="run the authors'/moglow pair N times alternately")
    parser.add_argument("--skip-training", action="store_true")
    parser.add_argument("--skip-sampling", action="store_true")
    parser.add_argument("--preset", default="preferred", help="moglow's preset")
    parser.add_argument("--batch", type=int, default=80, help="training batch")
    parser.add_argument("--window", type=int, default=120, help="training window frames (tau + r of them unscored)")
    parser.add_argument("--corpus", type=Path, help="a prepared corpus (default: zeggs-067 upper body, prepared here)")
    parser.add_argument("--hidden", type=int, help=argparse.SUPPRESS)  # override the authors' H (tests)
    parser.add_argument("--K", type=int, help=argparse.SUPPRESS)  # override the authors' K (tests)
    parser.add_argument("--one", choices=["authors-train", "authors-sample", "moglow-sample"], help=argparse.SUPPRESS)
    parser.add_argument("--spec", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if not (args.reference / "glow" / "models.py").is_file():
        parser.error(
            f"--reference {args.reference}: no glow/models.py there; it must be a checkout of "
            "https://github.com/simonalexanderson/StyleGestures (see DEVELOPERS.md)"
        )
    args.reference = args.reference.resolve()
    if not args.one and args.reference.is_relative_to(HERE.parent):
        print(
            f"warning: --reference {args.reference} is inside moglow's repository: its licence forbids "
            "redistribution, never commit it (DEVELOPERS.md)",
            file=sys.stderr,
        )
    name = args.reference_hparams
    path = Path(name) if name.endswith(".json") else args.reference / "hparams" / name / "style_gestures.json"
    if not path.is_file():
        parser.error(f"--reference-hparams {name}: no {path}")
    args.hparams_path = path.resolve()
    if args.skip_training and args.skip_sampling:
        parser.error("--skip-training and --skip-sampling leave nothing to time")
    for option in ("threads", "steps", "frames", "interleave", "batch"):
        if getattr(args, option) < 1:
            parser.error(f"--{option} must be at least 1")
    if args.warmup < 0:
        parser.error("--warmup must be at least 0")
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.one:
        spec = json.loads(args.spec) if args.spec else {}
        if args.one == "authors-train":
            result = authors_train(args, spec)
        elif args.one == "authors-sample":
            result = authors_sample(args, spec)
        else:
            result = moglow_sample(args)
        print(json.dumps(result))
        return

    import torch

    model, flags = cpu_info()
    present = [f for f in FLAGS if f in flags]
    absent = [f for f in FLAGS if f not in flags]
    bf16 = any(f in flags for f in BF16_FLAGS)
    precisions = ["32-true", *(["bf16-mixed"] if bf16 else [])]
    load_before = os.getloadavg()
    training_runs, sampling_runs, notes = [], [], []

    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_training:
            from train_throughput import DATA

            from moglow.data.corpus import Corpus
            from moglow.training.overrides import apply_overrides
            from moglow.training.presets import preset_config

            if args.corpus is None:
                from moglow.data.prepare import prepare_corpus

                print(f"preparing {DATA.resolve()} ...", file=sys.stderr, flush=True)
                args.corpus = prepare_corpus(DATA, Path(tmp) / "corpus", progress=False)  # upper body
            config = apply_overrides(preset_config(args.preset), [f"window_frames={args.window}"])
            dims = Corpus.load(args.corpus).dims()
            train_spec = spec_of(config.model_config(dims["motion"], dims["speech"], 0))  # as run_one builds it
            if args.window <= train_spec["tau"] + train_spec["lookahead"]:
                raise SystemExit(f"reference_side_by_side: --window {args.window} leaves no scored frame")
            if not bf16:
                notes.append(
                    "bf16-mixed: not run (no avx512_bf16 or amx_bf16 in /proc/cpuinfo: this CPU has no fast bfloat16)."
                )
        if not args.skip_sampling:
            import synthesis_speed

            from moglow.training.presets import PRESETS

            sample_spec = spec_of(
                PRESETS[args.preset].model_config(
                    synthesis_speed.MOTION_DIM, synthesis_speed.SPEECH_DIM, synthesis_speed.STYLE_DIM
                )
            )

        for run in range(1, args.interleave + 1):
            print(f"run {run} of {args.interleave}", file=sys.stderr, flush=True)
            if not args.skip_training:
                authors = run_process(own_command(args, "authors-train", train_spec), "authors' training")
                rows = [{"system": "authors'", **authors}]
                for precision in precisions:
                    r = run_process(moglow_train_command(args, precision), f"moglow training, {precision}")
                    rows.append({"system": "moglow", **r})
                training_runs.append(rows)
            if not args.skip_sampling:
                authors = run_process(own_command(args, "authors-sample", sample_spec), "authors' sampling")
                moglow = run_process(own_command(args, "moglow-sample", sample_spec), "moglow sampling")
                sampling_runs.append((authors, moglow))
    load_after = os.getloadavg()

    out = [
        "## The authors' StyleGestures and moglow, side by side",
        "",
        f"- CPU: {model}; flags: {', '.join(present) or 'none'} present"
        + (f", {', '.join(absent)} absent" if absent else "")
        + f"; {os.cpu_count()} logical CPUs.",
        f"- Threads: {args.threads}; torch {torch.__version__}, Python {platform.python_version()}; "
        f"load average (1 min) {load_before[0]:.2f} before, {load_after[0]:.2f} after.",
        *describe_authors(args),
    ]
    if training_runs:
        out += [
            f"- Training: {train_spec['pose']} pose channels, {train_spec['control']} control channels "
            f"({train_spec['tau']} x {train_spec['pose']} poses + {train_spec['tau'] + train_spec['lookahead'] + 1} "
            f"x {train_spec['speech']} speech), batch {args.batch}, windows of {args.window} frames, "
            f"{args.window - train_spec['tau'] - train_spec['lookahead']} scored; {args.steps} timed steps after "
            f"{args.warmup} warm-up; scored frames/s from the fastest step.",
            *[f"- {n}" for n in notes],
            "",
            *training_table(training_runs),
        ]
    if sampling_runs:
        out += [
            "",
            f"Sampling: {args.frames} frame steps after {SAMPLE_WARMUP}, control of {sample_spec['control']} channels "
            f"(moglow's synthesis model has {sample_spec['style']} style channel(s); the authors' cond gets as many "
            "zero columns); moglow float32 and int8 in one process.",
            "",
            *sampling_table(sampling_runs),
        ]
    print("\n".join(out))


if __name__ == "__main__":
    main()
