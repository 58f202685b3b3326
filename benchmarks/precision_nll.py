"""bf16-mixed against float32 training: the same held-out NLL after the same steps?

    .venv/bin/python benchmarks/precision_nll.py [--preset cpu-small] [--steps 250]
        [--threads 2] [--accelerator cpu] [--set key=value ...]

Prepares zeggs-9j with the study's splits (train: 001 + 003 0-70 s, val 70-90 s, test 90-130 s)
into a temporary folder, trains the preset twice from the same seed for `--steps` steps, with
`precision=32-true` and `precision=bf16-mixed` (no early stopping), and scores both last
checkpoints on the validation and test splits (`moglow.evaluation.nll.flow_nll`, float32, as
validation scores). Reports nats per channel, the relative difference (the target: within 2 %)
and the seconds per step of each. bf16-mixed needs a GPU or a CPU with bfloat16 instructions
(AMX-BF16, AVX512-BF16, Arm BF16): elsewhere it stops and says so.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import torch

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "zeggs-9j"
SPLIT = "test=003_Neutral_2_x_1_0:90-130,val=003_Neutral_2_x_1_0:70-90"


def main() -> None:
    from moglow.data.prepare import prepare_corpus
    from moglow.errors import ConfigError
    from moglow.evaluation.nll import flow_nll
    from moglow.training.precision import check_precision
    from moglow.training.train import train

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="cpu-small")
    parser.add_argument("--steps", type=int, default=250)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--accelerator", default="cpu")
    parser.add_argument("--set", action="append", default=[], help="TrainConfig override key=value")
    args = parser.parse_args()
    try:
        check_precision("bf16-mixed", gpu=args.accelerator == "gpu")
    except ConfigError as e:
        sys.exit(f"precision_nll.py: {e}")

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        corpus = prepare_corpus(DATA, Path(tmp) / "corpus", split=SPLIT, progress=False)
        for precision in ("32-true", "bf16-mixed"):
            overrides = [
                f"max_steps={args.steps}",
                "patience=0",
                f"threads={args.threads}",
                f"accelerator={args.accelerator}",
                f"precision={precision}",
                "progress_bar=false",
                "dev_samples=0",
                *args.set,
            ]
            start = time.perf_counter()
            run = train(corpus, Path(tmp) / precision, preset=args.preset, overrides=overrides).parent
            seconds = time.perf_counter() - start
            scores = {
                split: flow_nll(run / "last.pt", corpus, split)["flow"]["nll_channel"] for split in ("val", "test")
            }
            rows.append({"precision": precision, "seconds_per_step": seconds / args.steps, **scores})
    print(json.dumps(rows))
    print(f"\n{args.preset}, {args.steps} steps, {args.threads} threads, torch {torch.__version__}\n")
    print("| precision | val NLL / channel | test NLL / channel | s / step |")
    print("| --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['precision']} | {r['val']:.4f} | {r['test']:.4f} | {r['seconds_per_step']:.2f} |")
    base, mixed = rows
    for split in ("val", "test"):
        print(f"\n{split}: bf16-mixed differs from float32 by {abs(mixed[split] / base[split] - 1):.2%}", end="")
    print()


if __name__ == "__main__":
    main()
