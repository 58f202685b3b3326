"""Wall time of `moglow experiment` by stage, to size a cross-validated study (issue 22).

Runs `moglow experiment` with the arguments given after `--`, then reads when each stage
ended from what it leaves: the fold corpora (manifest.json), each system's training
(runs/<system>.seconds, written as it ends; done.json records the training's own seconds),
the test speech's samples, the held-out speakers' samples, and the evaluations (the NLL is in
the first). Prints the machine (CPU model, cores, torch threads), the load average and the
seconds of every stage of every run; a stage already done by an earlier call shows 0.
`--stages OUT` prints the stages of a finished experiment folder without running anything
(from the time its fold corpora were ready). With `--jobs J` (J > 1) runs overlap, so a stage's
seconds are from the latest stage before it in any run: read the wall time and each
training's own seconds.

    .venv/bin/python benchmarks/experiment_time.py -- CORPUS --data DIR --out OUT --folds 2 ...
    .venv/bin/python benchmarks/experiment_time.py --stages OUT
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

from moglow.cli import main


def _cpu() -> str:
    lines = Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").is_file() else []
    names = [line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")]
    return names[0] if names else platform.processor()


def _latest(paths) -> float | None:
    times = [p.stat().st_mtime for p in paths]
    return max(times) if times else None


def _stages(run: Path, systems: list[str]) -> list[tuple[str, float | None]]:
    """(stage, when it ended) of one run, in the order the experiment runs them."""
    stages = [(f"train {s}", _latest([run / "runs" / f"{s}.seconds"])) for s in systems]
    stages.append(("sample test speech", _latest(run.glob("samples/*/settings.json"))))
    stages.append(("sample --speech", _latest(run.glob("speech-samples/*/*/settings.json"))))
    stages.append(("NLL + evaluate", _latest([run / "evaluation" / "report.json"])))
    stages.append(("evaluate --speech", _latest(run.glob("speech-evaluation/*/report.json"))))
    return stages


def stages(out: Path, started: float | None = None) -> None:
    """Print the seconds of every stage of the experiment in `out` (from `started`, a time,
    or from when its fold corpora, or its one fold's conditions, were ready)."""
    state = json.loads((out / "experiment.json").read_text())
    prepared = _latest(out.glob("fold*/corpus/manifest.json"))
    previous = started or prepared or _latest(out.glob("conditions/GT"))
    if started is not None and prepared is not None and prepared > started:
        print(f"fold corpora          {prepared - started:8.1f} s")
        previous = prepared
    for r in state["runs"]:
        for stage, ended in _stages(Path(r["folder"]), list(r["systems"])):
            if ended is None:
                continue
            print(f"fold {r['fold']} seed {r['seed']}  {stage:20s} {max(0.0, ended - previous):8.1f} s")
            previous = max(previous, ended)
        for name, record in r["systems"].items():
            print(
                f"fold {r['fold']} seed {r['seed']}  {name} trained {record['steps_run']} steps in {record['seconds']} s"
            )


def run(args: list[str]) -> None:
    """Run `moglow experiment` with `args`; print the machine, the load and `stages`."""
    load = os.getloadavg()
    started = time.time()
    code = main(["experiment", *args])
    wall = time.time() - started
    if code:
        sys.exit(code)
    print(f"cpu: {_cpu()}, {os.cpu_count()} cores, torch threads {torch.get_num_threads()}")
    print(f"load average before: {load[0]:.2f} (1 min), after: {os.getloadavg()[0]:.2f}; wall {wall:.0f} s")
    stages(Path(args[args.index("--out") + 1]), started)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--stages"]:
        stages(Path(sys.argv[2]))
    else:
        run(sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:])
