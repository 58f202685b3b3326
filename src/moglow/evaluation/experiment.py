"""`moglow experiment`: the paper's objective study on a corpus in one command.

Stages, each skipped when its output exists (so a stopped experiment resumes where it was):
1. conditions/: the held-out truth of the corpus's (longest) test interval, cut from the takes
   folder the corpus was prepared from: `GT` (truth with its speech), `MM` (the truth with
   speech from elsewhere in the corpus: another take's first seconds), `mean-pose` (the corpus
   mean pose held still, a bottom line);
2. runs/<system>/: each system trained by `moglow.training.train.train` (a started run is
   resumed); runs/<system>.done.json records its best checkpoint, steps and training time;
3. samples/<system>[_<level>]/: `synthesize_to_dir` of the test speech, `samples` samples,
   each style system at its 15, 50 and 85 % levels;
4. evaluation/: `moglow evaluate` of every sample folder and condition against GT (FGD encoder
   in fgd_encoder.pt), remade when the set of folders changed;
5. report.md and experiment.json: the table of systems by metrics (the paper's Table 1) and
   the Figure 4 plots of the style systems (in evaluation/).
Baselines (`lstm`, `cvae`, `arp`) need `train(model=...)`; without it they are skipped with a
note. On a full-body corpus the systems are FB-U and FB-C.
"""

from __future__ import annotations

import inspect
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import soundfile as sf
from tqdm import tqdm

from moglow.audio import load_wav
from moglow.data.corpus import Corpus
from moglow.data.takes import find_takes
from moglow.errors import ConfigError, CorpusError
from moglow.evaluation.evaluate import evaluate
from moglow.evaluation.nll import flow_nll
from moglow.evaluation.report import REPORT_JSON, fmt, table
from moglow.evaluation.systems import System, select_systems
from moglow.formats.atomic import atomic_folder, write_json, write_text
from moglow.motion.bvh import read_bvh, write_bvh
from moglow.motion.skeleton import Motion

STATE = "experiment.json"


def _write_json(path: Path, data: dict) -> None:
    write_json(path, data, indent=2, sort_keys=False)


def _test_interval(corpus: Corpus) -> tuple[str, float, float]:
    """(take, start, end seconds) of the longest test interval of the corpus."""
    intervals = [
        (take, a, b)
        for take, info in corpus.manifest["takes"].items()
        for split, a, b in info["splits"]
        if split == "test"
    ]
    if not intervals:
        raise CorpusError(
            f"{corpus.directory}: no test split; prepare it with one (moglow prepare's `split=test=TAKE:START-END`)"
        )
    return max(intervals, key=lambda i: i[2] - i[1])


def _conditions(corpus: Corpus, data_dir: Path, folder: Path) -> tuple[str, float, float]:
    """Write conditions/GT, MM (if another take is long enough) and mean-pose (once, all or
    nothing); returns the test interval."""
    take, start, end = _test_interval(corpus)
    if folder.is_dir():
        return take, start, end
    takes = {t.name: t for t in find_takes(data_dir)}
    if take not in takes:
        raise CorpusError(
            f"`data_dir={data_dir}`: no take {take} (the corpus's test take); give the takes folder the "
            "corpus was prepared from"
        )
    motion = read_bvh(takes[take].bvh)
    truth = motion.slice(round(start * motion.fps), round(end * motion.fps))
    samples, rate = load_wav(takes[take].wav)
    seconds = end - start
    others = [
        t
        for name, t in takes.items()
        if name != take and corpus.manifest["takes"].get(name, {}).get("duration_seconds", 0) >= seconds
    ]
    with atomic_folder(folder) as staging:
        stem = f"{take}_{start:g}-{end:g}"
        (staging / "GT").mkdir(parents=True)
        write_bvh(truth, staging / "GT" / f"{stem}.bvh")
        sf.write(staging / "GT" / f"{stem}.wav", samples[round(start * rate) : round(end * rate)], rate)
        if others:  # MM: the truth with the first seconds of another take's speech
            (staging / "MM").mkdir()
            write_bvh(truth, staging / "MM" / f"{stem}.bvh")
            other, other_rate = load_wav(others[0].wav)
            sf.write(staging / "MM" / f"{stem}.wav", other[: round(seconds * other_rate)], other_rate)
            (staging / "MM" / "source.txt").write_text(f"speech: the first {seconds:g} s of {others[0].wav}\n")
        mean = corpus.pipeline.mean_pose()
        hold = np.zeros(round(seconds * mean.fps), dtype=np.int64)
        (staging / "mean-pose").mkdir()
        write_bvh(
            Motion(mean.skeleton, mean.fps, mean.rotations[hold], mean.positions[hold]),
            staging / "mean-pose" / f"{stem}.bvh",
        )
    return take, start, end


def _train(
    system: System, corpus_dir: Path, runs: Path, preset: str, overrides: list[str], notes: list[str]
) -> dict | None:
    """Train (or resume) one system; its done record, or None if it cannot be trained here."""
    from moglow.training.train import train

    done = runs / f"{system.name}.done.json"
    if done.is_file():
        return json.loads(done.read_text())
    kwargs = {}
    if system.model != "moglow":
        if "model" not in inspect.signature(train).parameters:
            notes.append(
                f"{system.name}: skipped: this moglow has no `{system.model}` baseline "
                f"(`moglow train --model {system.model}`)."
            )
            return None
        kwargs["model"] = system.model
    run = runs / system.name
    progress = runs / f"{system.name}.seconds"
    before = float(progress.read_text()) if progress.is_file() else 0.0
    started = time.perf_counter()
    try:
        best = train(
            corpus_dir,
            run,
            preset=preset,
            style=[system.style] if system.style else [],
            overrides=overrides,
            resume=(run / "resume.pt").is_file(),
            root_control=system.root_control,
            **kwargs,
        )
    finally:
        progress.write_text(f"{before + time.perf_counter() - started:.1f}")
    from moglow.synthesis.checkpoint import load_checkpoint

    checkpoint = load_checkpoint(best)
    record = {
        "checkpoint": str(best),
        "step": checkpoint.step,
        "seconds": float(progress.read_text()),
        "max_steps": checkpoint.train_config["max_steps"],
        "parameters": int(sum(p.numel() for p in checkpoint.model.parameters())),
        "tau": checkpoint.model_config.tau,
        "lookahead": checkpoint.model_config.lookahead,
        "steps_run": _steps_run(run),
    }
    _write_json(done, record)
    return record


def _steps_run(run: Path) -> int | None:
    """The last step in the run's metrics.csv (what training ran, early stop included)."""
    log = run / "logs" / "metrics.csv"
    if not log.is_file():
        return None
    rows = [line.split(",") for line in log.read_text().splitlines()]
    if len(rows) < 2 or "step" not in rows[0]:
        return None
    k = rows[0].index("step")
    steps = [int(float(r[k])) for r in rows[1:] if len(r) > k and r[k]]
    return max(steps) + 1 if steps else None


def _folder(system: System, level: str) -> str:
    return f"{system.name}_{level.rstrip('%')}" if level else system.name


def run_experiment(
    corpus_dir: str | Path,
    out: str | Path,
    data_dir: str | Path,
    preset: str = "cpu-small",
    systems: list[str] | None = None,
    samples: int = 5,
    seed: int = 0,
    overrides: list[str] | None = None,
) -> Path:
    """Run (or resume) the study of `systems` (default: all of the corpus's study) on the corpus
    prepared from `data_dir`, into `out`; returns out/report.md."""
    corpus_dir, out, data_dir = Path(corpus_dir), Path(out), Path(data_dir)
    corpus = Corpus.load(corpus_dir)
    from moglow.training.train import corpus_fingerprint

    fingerprint = corpus_fingerprint(corpus_dir)
    full_body = corpus.pipeline.config.root == "deltas"
    chosen = select_systems(full_body, systems)
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / STATE
    state = json.loads(state_path.read_text()) if state_path.is_file() else {}
    if state and (state.get("corpus_sha256") != fingerprint or state.get("preset") != preset):
        raise ConfigError(
            f"{out}: holds an experiment on another corpus or preset ({state.get('corpus')}, "
            f"{state.get('preset')}); give a new `out` folder"
        )
    state.update({"corpus": str(corpus_dir), "corpus_sha256": fingerprint, "preset": preset, "notes": []})
    notes = state["notes"]
    take, start, end = _conditions(corpus, data_dir, out / "conditions")
    speech = out / "conditions" / "GT" / f"{take}_{start:g}-{end:g}.wav"
    (out / "runs").mkdir(exist_ok=True)
    (out / "samples").mkdir(exist_ok=True)
    records: dict[str, dict] = {}
    work = [(s, level) for s in chosen for level in s.levels]
    bar = tqdm(total=len(chosen) + len(work), desc="experiment", disable=None)
    for system in chosen:
        bar.set_postfix_str(f"train {system.name}")
        record = _train(system, corpus_dir, out / "runs", preset, list(overrides or []), notes)
        bar.update()
        if record is not None:
            records[system.name] = record
    from moglow.synthesis import synthesize_to_dir

    for system, level in work:
        bar.set_postfix_str(f"sample {_folder(system, level)}")
        folder = out / "samples" / _folder(system, level)
        if system.name in records and not folder.is_dir():
            root = out / "conditions" / "GT" / f"{take}_{start:g}-{end:g}.bvh" if system.root_control else None
            synthesize_to_dir(
                records[system.name]["checkpoint"],
                speech,
                folder,
                samples=samples,
                seed=seed,
                style={system.style: level} if system.style else None,
                root=root,
            )
        bar.update()
    bar.close()
    for system in chosen:
        if system.name in records and system.model == "moglow" and "test_nll" not in records[system.name]:
            records[system.name]["test_nll"] = flow_nll(records[system.name]["checkpoint"], corpus, "test")
            _write_json(out / "runs" / f"{system.name}.done.json", records[system.name])
    folders = [out / "samples" / _folder(s, lv) for s, lv in work if s.name in records]
    names = ("GT",) if full_body else ("GT", "MM", "mean-pose")
    conditions = [out / "conditions" / c for c in names if (out / "conditions" / c).is_dir()]
    if not full_body and not (out / "conditions" / "MM").is_dir():
        notes.append("MM: not evaluated: no other take is as long as the test interval to lend it speech.")
    report = _evaluation(
        folders + conditions, out / "conditions" / "GT", out / "evaluation", corpus_dir, out / "fgd_encoder.pt"
    )
    state["systems"] = {s.name: records.get(s.name) for s in chosen}
    state["test"] = {"take": take, "start_seconds": start, "end_seconds": end}
    _write_json(state_path, state)
    return write_text(
        out / "report.md", _markdown(chosen, records, report, state, "full-body" if full_body else "hip-centric")
    )


def _evaluation(folders: list[Path], reference: Path, target: Path, corpus_dir: Path, encoder: Path) -> dict:
    """The evaluation report of `folders`, made again only when the folders changed."""
    names = sorted(str(f) for f in folders)
    if (target / REPORT_JSON).is_file():
        report = json.loads((target / REPORT_JSON).read_text())
        if sorted(g["path"] for g in report["groups"].values()) == names:
            return report
    fresh = target.with_name(f"{target.name}.new")
    shutil.rmtree(fresh, ignore_errors=True)
    evaluate(folders, [reference], fresh, corpus=corpus_dir, fgd_encoder=encoder)
    shutil.rmtree(target, ignore_errors=True)
    os.replace(fresh, target)
    return json.loads((target / REPORT_JSON).read_text())


def _markdown(chosen: list[System], records: dict, report: dict, state: dict, variant: str) -> str:
    test = state["test"]
    lines = [
        "# moglow experiment",
        "",
        f"Corpus {state['corpus']}, preset {state['preset']}; test speech: {test['take']} "
        f"{test['start_seconds']:g}-{test['end_seconds']:g} s; "
        f"{report['reference']['frames']} frames at {report['fps']:g} fps. Style systems at their 50 % level; "
        f"kinematics {variant} (the other variant and every level in evaluation/report.md).",
        "",
    ]
    rows = []
    fgd = (report.get("fgd") or {}).get("groups", {})
    beats = (report.get("beats") or {}).get("groups", {})
    for system in chosen:
        group = _folder(system, "50%" if system.style else "")
        r = records.get(system.name)
        rows.append(_row(system.name, "yes" if system.probabilistic else "no", r, group, report, fgd, beats, variant))
    for condition in ("GT", "MM", "mean-pose"):
        if condition in report["groups"]:
            rows.append(_row(condition, "-", None, condition, report, fgd, beats, variant))
    lines += table(
        [
            "system",
            "probabilistic",
            "context (past+future)",
            "parameters",
            "steps",
            "train s",
            "test NLL/ch",
            "hand speed x",
            "hand accel x",
            "hand jerk x",
            "speed Hellinger",
            "FGD",
            "beat consistency",
            "beat p (shifted)",
            "diversity",
        ],
        rows,
    )
    lines += [
        "- context: tau past poses + r future speech frames the model sees; steps: training steps run "
        "(the best checkpoint's step in brackets); train s: wall seconds of training.",
        "- test NLL/ch: held-out negative log-likelihood per channel on the test split (nats; flows only); bottom "
        "lines on the same frames in experiment.json.",
        "- x: ratio to the held-out truth (GT) of the hands' mean speed, acceleration and jerk; speed Hellinger: "
        "distance of the hands' speed histogram to GT's (0 same); FGD: Frechet Gesture Distance to GT.",
        "- beat consistency: speech onsets against hand-speed minima (sigma 0.1 s); beat p (shifted): the fraction "
        "of circular shifts of the speech onsets (every 0.5 s) under which the same beats score at least as well "
        "(small: the hands follow this speech; evaluation/report.md has the shifted mean); diversity: mean joint "
        "distance between two samples for the same speech (cm).",
        "",
    ]
    for entry in report.get("style", []):
        lines += [
            f"## {entry['channel']} control ({Path(entry['checkpoint']).parent.name})",
            "",
            f"Medians ordered: {fmt(entry['ordered'])}; each IQR narrower than the level gaps: "
            f"{fmt(entry['iqr_narrower'])}.",
            "",
            f"![{entry['plot']}](evaluation/{entry['plot']})",
            "",
        ]
    if state["notes"] or report.get("notes"):
        lines += ["## Notes", ""] + [f"- {n}" for n in state["notes"] + report.get("notes", [])] + [""]
    return "\n".join(lines)


def _row(
    name: str, probabilistic: str, record: dict | None, group: str, report: dict, fgd: dict, beats: dict, variant: str
) -> list:
    kin = report["kinematics"]["groups"].get(group)
    ratio = kin["ratio"][variant]["hands"] if kin else {}
    hist = report["histograms"].get(group, {}).get("hands", {}).get("speed", {})
    nll = (record or {}).get("test_nll", {}).get("flow", {}).get("nll_channel")
    steps = f"{record['steps_run'] or record['step']} ({record['step']})" if record else "-"
    return [
        name,
        probabilistic,
        f"{record['tau']}+{record['lookahead']}" if record else "-",
        record["parameters"] if record else "-",
        steps,
        record["seconds"] if record else "-",
        nll,
        ratio.get("speed"),
        ratio.get("acceleration"),
        ratio.get("jerk"),
        hist.get("hellinger"),
        (fgd.get(group) or {}).get("fgd"),
        (beats.get(group) or {}).get("score"),
        (beats.get(group) or {}).get("shifted_p"),
        report["diversity"].get(group, {}).get("between_samples"),
    ]
