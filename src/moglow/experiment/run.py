"""`moglow experiment`: the paper's objective study on a corpus in one command.

A run is one fold's corpus and one seed. One fold is the corpus's own split; K folds
(`moglow.data.folds`) are corpora prepared like it into fold<k>/corpus, each with its fold's
split. A run's folder is `out` itself, out/fold<k> or out/fold<k>/seed<i> (a level only where
there are several). Stages, each skipped when its output exists (so a stopped experiment
resumes where it was):
1. <fold>/conditions/: the held-out truth of the fold corpus's (longest) test interval, cut
   from the takes folder the corpus was prepared from: `GT` (truth with its speech), `MM` (the
   truth with another take's first seconds of speech), `mean-pose` (the corpus mean pose held
   still, a bottom line);
2. <run>/runs/<system>/: each system trained by `moglow.training.train.train` with the preset,
   the system's own settings, the given overrides and then the run's seed (a started run is
   resumed); runs/<system>.done.json records its best checkpoint, steps and training time;
3. <run>/samples/<system>[_<level>]/: `synthesize_to_dir` of the test speech, `samples`
   samples, each style system at its 15, 50 and 85 % levels; with `speech`, the same for each
   held-out speaker's WAV in <run>/speech-samples/<wav stem>/;
4. <run>/evaluation/ (and speech-evaluation/<wav stem>/): `moglow evaluate` of every sample
   folder and condition against GT (FGD encoder in <fold>/fgd_encoder.pt), remade when the set
   of folders changed;
5. report.md and experiment.json: the table of systems by metrics (the paper's Table 1), as
   means and 95 % intervals over the runs (`moglow.experiment.summary`), the Figure 4 plots
   of the style systems from every run's samples pooled (in figures/), the held-out speakers'
   rows.
On a full-body corpus the systems are FB-U and FB-C.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import soundfile as sf
import torch
from tqdm import tqdm

from moglow.audio import SpeechFeatureConfig, load_wav
from moglow.audio.augment import SpeechAugmentConfig
from moglow.data.corpus import Corpus
from moglow.data.fingerprint import corpus_fingerprint
from moglow.data.folds import fold_ranges, split_spec
from moglow.data.prepare import prepare_corpus
from moglow.data.takes import find_takes
from moglow.errors import ConfigError, CorpusError
from moglow.evaluation.evaluate import evaluate
from moglow.evaluation.fgd import gesture_encoder
from moglow.evaluation.nll import flow_nll
from moglow.evaluation.report import REPORT_JSON
from moglow.experiment import summary
from moglow.experiment.systems import System, select_systems
from moglow.formats.atomic import atomic_folder, write_json, write_text
from moglow.formats.jsonfile import read_json_object
from moglow.motion.bvh import read_bvh, write_bvh
from moglow.motion.skeleton import Motion
from moglow.style.channels import StyleChannel
from moglow.synthesis import synthesize_to_dir
from moglow.synthesis.checkpoint import load_checkpoint
from moglow.training.overrides import apply_overrides
from moglow.training.presets import preset_config
from moglow.training.train import train

STATE = "experiment.json"
STATE_FIX = "give a new `out` folder, or remove the file and run the experiment again to remake it"


def _write_json(path: Path, data: dict) -> None:
    write_json(path, data, indent=2, sort_keys=False)


def _fold_split(manifest: Path):
    """The split a fold's corpus was prepared with (its manifest.json's source.split), None if
    it holds none (then the fold is prepared again)."""
    source = read_json_object(manifest, STATE_FIX, CorpusError).get("source")
    return source.get("split") if isinstance(source, dict) else None


def _report_paths(report: dict) -> list[str] | None:
    """The sorted folder paths an evaluation report.json was made of; None if it names none."""
    groups = report.get("groups")
    if not isinstance(groups, dict) or not all(
        isinstance(g, dict) and isinstance(g.get("path"), str) for g in groups.values()
    ):
        return None
    return sorted(g["path"] for g in groups.values())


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


def _train(system: System, corpus_dir: Path, runs: Path, preset: str, overrides: list[str]) -> dict:
    """Train (or resume) one system (the preset, then its settings, then `overrides`); its done record."""
    done = runs / f"{system.name}.done.json"
    if done.is_file():
        record = read_json_object(done, STATE_FIX, ConfigError)
        if record.get("settings", dict(system.settings)) != dict(system.settings):  # older records: none
            raise ConfigError(
                f"{done}: {system.name} was trained with {record['settings']}, not {dict(system.settings)}; "
                "give the variant another name or a new `out` folder"
            )
        return record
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
            overrides=system.overrides() + overrides,
            resume=(run / "resume.pt").is_file(),
            root_control=system.root_control,
            model=system.model,
        )
    finally:
        progress.write_text(f"{before + time.perf_counter() - started:.1f}")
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
        "settings": dict(system.settings),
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


def _speech_files(speech: Path | None) -> list[Path]:
    """The WAVs of the `--speech` folder, sorted (ConfigError if it is missing or holds none)."""
    if speech is None:
        return []
    if not speech.is_dir():
        raise ConfigError(f"`speech={speech}`: no such folder; give a folder of held-out speakers' WAV files")
    wavs = sorted(p for p in speech.iterdir() if p.is_file() and p.suffix.lower() == ".wav")
    if not wavs:
        raise ConfigError(f"`speech={speech}`: the folder holds no WAV file; give a folder of speech WAVs")
    return wavs


def _prepare_options(manifest: dict) -> dict:
    """The `prepare_corpus` keywords that remake a corpus like this manifest's, but for its split."""
    channels = [StyleChannel.from_dict(c) for c in manifest["style"]["channels"]]
    percentiles = next(iter(manifest["style"]["percentiles"].values()), None)
    return {
        "preset": manifest["source"]["preset"],
        "max_mismatch_seconds": manifest["source"]["max_mismatch_seconds"],
        "style": channels,
        "fps": manifest["fps"],
        "speech": SpeechFeatureConfig.from_dict(manifest["speech"]),
        "augment": SpeechAugmentConfig.from_dict(manifest.get("augment", {})),
        "style_window_seconds": manifest["style"]["window_seconds"],
        **({"percentiles": sorted(float(q) for q in percentiles)} if percentiles else {}),
    }


def fold_corpora(corpus: Corpus, data_dir: Path, out: Path, folds: int) -> list[Path]:
    """The corpus of each fold: the corpus itself for one fold, else out/fold<k>/corpus prepared
    from `data_dir` like it, with the fold's split (`moglow.data.folds`; kept when done)."""
    if folds == 1:
        return [corpus.directory]
    durations = {take: info["duration_seconds"] for take, info in corpus.manifest["takes"].items()}
    paths = []
    for k, ranges in enumerate(fold_ranges(durations, folds)):
        path, spec = out / f"fold{k}" / "corpus", split_spec(ranges)
        done = path / "manifest.json"
        if not (done.is_file() and _fold_split(done) == spec):
            prepare_corpus(data_dir, path, split=spec, progress=False, **_prepare_options(corpus.manifest))
        try:
            remade = {
                t: i["duration_seconds"] for t, i in read_json_object(done, STATE_FIX, CorpusError)["takes"].items()
            }
        except (KeyError, TypeError, AttributeError):
            raise CorpusError(f"{done}: no `takes` with their durations; {STATE_FIX}") from None
        if remade != durations:
            raise CorpusError(
                f"`data_dir={data_dir}`: its takes are not those {corpus.directory} was prepared from; give that folder"
            )
        paths.append(path)
    return paths


def _unit_dirs(out: Path, folds: int, seeds: int, k: int, s: int) -> tuple[Path, Path]:
    """(fold folder, run folder) of fold k, seed s: a level is added only where there are several."""
    fold = out if folds == 1 else out / f"fold{k}"
    return fold, fold if seeds == 1 else fold / f"seed{s}"


def _sample_all(
    records: dict, work: list, speech: Path, target: Path, truth: Path | None, samples: int, seed: int
) -> None:
    """Samples of `speech` by every (system, level) of `work` into target/<folder> (kept when
    done); truth: the BVH whose root path root-controlled systems follow."""
    for system, level in work:
        folder = target / system.folder(level)
        if not folder.is_dir():
            synthesize_to_dir(
                records[system.name]["checkpoint"],
                speech,
                folder,
                samples=samples,
                seed=seed,
                style={system.style: level} if system.style else None,
                root=truth if system.root_control else None,
            )


def _unit(
    chosen: list[System],
    corpus_dir: Path,
    data_dir: Path,
    fold: Path,
    unit: Path,
    preset: str,
    overrides: list[str],
    samples: int,
    seed: int,
    wavs: list[Path],
    bar: tqdm | None = None,
) -> dict:
    """Train, sample and evaluate every system in one run (one fold's corpus, one seed); its
    test interval, training records, evaluation report, per held-out speech its report, and
    notes for the report. `bar` (None in a worker process: none) advances by len(chosen) + 2."""
    notes: list[str] = []
    bar = tqdm(disable=True) if bar is None else bar
    corpus = Corpus.load(corpus_dir)
    full_body = corpus.pipeline.config.root == "deltas"
    take, start, end = _conditions(corpus, data_dir, fold / "conditions")
    gt = fold / "conditions" / "GT"
    speech, truth = (gt / f"{take}_{start:g}-{end:g}{ext}" for ext in (".wav", ".bvh"))
    for sub in ("runs", "samples"):
        (unit / sub).mkdir(parents=True, exist_ok=True)
    records: dict[str, dict] = {}
    for system in chosen:
        bar.set_postfix_str(f"{unit.name} train {system.name}")
        records[system.name] = _train(system, corpus_dir, unit / "runs", preset, overrides + [f"seed={seed}"])
        bar.update()
    work = [(s, level) for s in chosen for level in s.levels]
    _sample_all(records, work, speech, unit / "samples", truth, samples, seed)
    heard = [(s, level) for s, level in work if not s.root_control]  # a root path belongs to the test speech
    for wav in wavs:
        _sample_all(records, heard, wav, unit / "speech-samples" / wav.stem, None, samples, seed)
    bar.update()
    for system in chosen:
        if system.model == "moglow" and "test_nll" not in records[system.name]:
            records[system.name]["test_nll"] = flow_nll(records[system.name]["checkpoint"], corpus, "test")
            _write_json(unit / "runs" / f"{system.name}.done.json", records[system.name])
    folders = [unit / "samples" / s.folder(lv) for s, lv in work]
    names = ("GT",) if full_body else ("GT", "MM", "mean-pose")
    conditions = [fold / "conditions" / c for c in names if (fold / "conditions" / c).is_dir()]
    if not full_body and not (fold / "conditions" / "MM").is_dir():
        notes.append("MM: not evaluated: no other take is as long as the test interval to lend it speech.")
    encoder = fold / "fgd_encoder.pt"
    report = _evaluation(folders + conditions, gt, unit / "evaluation", corpus_dir, encoder)
    speech_reports = {
        wav.name: _evaluation(
            [unit / "speech-samples" / wav.stem / s.folder(lv) for s, lv in heard],
            gt,
            unit / "speech-evaluation" / wav.stem,
            corpus_dir,
            encoder,
        )
        for wav in wavs
    }
    bar.update()
    test = {"take": take, "start_seconds": start, "end_seconds": end}
    return {"test": test, "records": records, "report": report, "speech": speech_reports, "notes": notes}


def _worker_threads(threads: int) -> None:
    """A worker process's start: `threads` torch threads (its share of the cores)."""
    torch.set_num_threads(threads)


def _run_units(calls: list[tuple], jobs: int, bar: tqdm) -> list[dict]:
    """`_unit(*call)` of every call, in order: here one after another, or with jobs > 1 that
    many at a time in worker processes, each with its share of the cores as torch threads
    (unless the overrides set `threads`)."""
    if jobs == 1:
        return [_unit(*call, bar) for call in calls]
    threads = max(1, (os.cpu_count() or 1) // jobs)
    context = multiprocessing.get_context("spawn")
    results = []
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_worker_threads, initargs=(threads,)) as pool:
        futures = [pool.submit(_unit, *call) for call in calls]
        for future in futures:
            results.append(future.result())
            bar.update(bar.total // len(calls))
    return results


def run_experiment(
    corpus_dir: str | Path,
    out: str | Path,
    data_dir: str | Path,
    preset: str = "cpu-small",
    systems: list[str] | None = None,
    variants: Sequence[str] = (),
    samples: int = 5,
    seed: int = 0,
    overrides: list[str] | None = None,
    folds: int = 1,
    seeds: int = 1,
    speech: str | Path | None = None,
    jobs: int = 1,
) -> Path:
    """Run (or resume) the study of `systems` (default: all of the corpus's study) and `variants`
    (`moglow.experiment.systems.variant`: "NAME=BASE:KEY=VALUE,...") on the corpus prepared
    from `data_dir`, into `out`, over `folds` folds (1: the corpus's own split) and
    `seeds` seeds (seed index i trains and samples with seed + i); speech: a folder of
    held-out speakers' WAVs every system is sampled for too; jobs: runs (fold, seed) made side
    by side in worker processes, each with cores / jobs torch threads unless the overrides set
    `threads` (the same thread count gives the same results as one job). Returns out/report.md."""
    corpus_dir, out, data_dir = Path(corpus_dir), Path(out), Path(data_dir)
    for name, value in (("folds", folds), ("seeds", seeds), ("jobs", jobs)):
        if value < 1:
            raise ConfigError(f"`{name}={value}`: give 1 or more")
    wavs = _speech_files(None if speech is None else Path(speech))
    corpus = Corpus.load(corpus_dir)
    fingerprint = corpus_fingerprint(corpus_dir)
    full_body = corpus.pipeline.config.root == "deltas"
    chosen = select_systems(full_body, systems, variants)
    for system in chosen:  # a bad setting fails now, not after the other systems' training
        apply_overrides(preset_config(preset), system.overrides() + list(overrides or []))
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / STATE
    state = read_json_object(state_path, STATE_FIX, ConfigError) if state_path.is_file() else {}
    before = (state.get("corpus_sha256"), state.get("preset"), state.get("folds", 1), state.get("seeds", 1))
    if state and before != (fingerprint, preset, folds, seeds):
        raise ConfigError(
            f"{out}: holds an experiment on another corpus, preset, number of folds or of seeds ({state.get('corpus')}, "
            f"{before[1]}, {before[2]} folds, {before[3]} seeds); give a new `out` folder"
        )
    state.update({"corpus": str(corpus_dir), "corpus_sha256": fingerprint, "preset": preset, "notes": []})
    state.update({"folds": folds, "seeds": seeds, "speech": [str(w) for w in wavs]})
    corpora = fold_corpora(corpus, data_dir, out, folds)
    for k, fold_corpus in enumerate(corpora):  # what a fold's runs share, made before they run
        fold = _unit_dirs(out, folds, seeds, k, 0)[0]
        _conditions(Corpus.load(fold_corpus), data_dir, fold / "conditions")
        gesture_encoder(fold_corpus, fold / "fgd_encoder.pt")
    units = [(k, s) for k in range(folds) for s in range(seeds)]
    bar = tqdm(total=len(units) * (len(chosen) + 2), desc="experiment", disable=None)
    calls = [
        (
            chosen,
            corpora[k],
            data_dir,
            *_unit_dirs(out, folds, seeds, k, s),
            preset,
            list(overrides or []),
            samples,
            seed + s,
            wavs,
        )
        for k, s in units
    ]
    runs = []
    for (k, s), call, result in zip(units, calls, _run_units(calls, jobs, bar)):
        state["notes"] += result.pop("notes")
        runs.append({"fold": k, "seed": seed + s, "corpus": str(corpora[k]), "folder": str(call[4]), **result})
    bar.close()
    state["notes"] = sorted(set(state["notes"]))
    variant = "full-body" if full_body else "hip-centric"
    state.update(summary.study(chosen, runs, variant, out / "figures"))
    _write_json(state_path, state)
    return write_text(out / "report.md", summary.markdown(chosen, state, variant))


def _evaluation(folders: list[Path], reference: Path, target: Path, corpus_dir: Path, encoder: Path) -> dict:
    """The evaluation report of `folders`, made again only when the folders changed."""
    names = sorted(str(f) for f in folders)
    if (target / REPORT_JSON).is_file():
        report = read_json_object(target / REPORT_JSON, STATE_FIX, ConfigError)
        if _report_paths(report) == names:
            return report
    fresh = target.with_name(f"{target.name}.new")
    shutil.rmtree(fresh, ignore_errors=True)
    evaluate(folders, [reference], fresh, corpus=corpus_dir, fgd_encoder=encoder)
    shutil.rmtree(target, ignore_errors=True)
    os.replace(fresh, target)
    return read_json_object(target / REPORT_JSON, STATE_FIX, ConfigError)
