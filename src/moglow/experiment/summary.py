"""The experiment's figures over runs (folds x seeds): per-run metric rows, their means with
95 % t-intervals, and Figure 4 from the samples of every run pooled.

A run's row is a flat {metric: number or None} of one system (or condition) read from its
evaluation report and training record. `interval` is the mean with Student's t interval
mean +- t(0.975, n - 1) * sd / sqrt(n) (sd with n - 1) over the runs whose value is finite.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import stats

from moglow.evaluation.inputs import load_group
from moglow.evaluation.report import fmt, table
from moglow.evaluation.style_accuracy import channel_accuracy, level_stats, realised_style
from moglow.experiment.systems import CONDITIONS
from moglow.render.figures import control_figure

CONFIDENCE = 0.95
METRICS = (
    "parameters",
    "steps",
    "best step",
    "train s",
    "test NLL/ch",
    "hand speed x",
    "hand accel x",
    "hand jerk x",
    "speed Hellinger",
    "FGD",
    "FGD floor",
    "beat consistency",
    "beat shifted mean",
    "beat p (shifted)",
    "diversity",
)


def interval(values: list) -> dict:
    """{'mean', 'low', 'high', 'n', 'values'} of the finite `values` (low, high: the 95 %
    t-interval of the mean, None below two values; mean None without any)."""
    x = np.array([float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=np.float64)
    out = {"mean": None, "low": None, "high": None, "n": int(x.size), "values": list(values)}
    if x.size:
        out["mean"] = float(x.mean())
    if x.size > 1:
        half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
        out["low"], out["high"] = out["mean"] - half, out["mean"] + half
    return out


def cell(summary: dict) -> str:
    """'mean [low, high]' (the value itself for one run or runs that agree, '-' for none)."""
    if summary["mean"] is None:
        return "-"
    if summary["n"] == 1 or summary["low"] == summary["high"]:
        return fmt(next(v for v in summary["values"] if v is not None))
    return f"{fmt(summary['mean'])} [{fmt(summary['low'])}, {fmt(summary['high'])}]"


def run_row(record: dict | None, group: str, report: dict, variant: str) -> dict:
    """{metric: value} of `group` in one run's evaluation `report` (record: its training record)."""
    kin = report["kinematics"]["groups"].get(group)
    ratio = kin["ratio"][variant]["hands"] if kin else {}
    hist = report["histograms"].get(group, {}).get("hands", {}).get("speed", {})
    beats = ((report.get("beats") or {}).get("groups") or {}).get(group) or {}
    fgd = ((report.get("fgd") or {}).get("groups") or {}).get(group) or {}
    record = record or {}
    return {
        "parameters": record.get("parameters"),
        "steps": record.get("steps_run") or record.get("step"),
        "best step": record.get("step"),
        "train s": record.get("seconds"),
        "test NLL/ch": record.get("test_nll", {}).get("flow", {}).get("nll_channel"),
        "hand speed x": ratio.get("speed"),
        "hand accel x": ratio.get("acceleration"),
        "hand jerk x": ratio.get("jerk"),
        "speed Hellinger": hist.get("hellinger"),
        "FGD": fgd.get("fgd"),
        "FGD floor": ((report.get("fgd") or {}).get("floor") or {}).get("fgd"),
        "beat consistency": beats.get("score"),
        "beat shifted mean": beats.get("shifted_mean"),
        "beat p (shifted)": beats.get("shifted_p"),
        "diversity": report["diversity"].get(group, {}).get("between_samples"),
    }


def summarise(rows: list[dict]) -> dict:
    """{metric: interval} over the per-run `rows` of one system."""
    return {m: interval([r.get(m) for r in rows]) for m in METRICS}


def pooled_style(folders: dict[str, list[Path]], channel: str, plot: Path) -> dict:
    """Figure 4 of one style channel from the synthesis folders of every run, per requested
    level label ({label: [folder, ...]}): `channel_accuracy` of the pooled frames (the
    requested value: the mean over runs of each run's own), per-run medians, and the plot
    written to `plot`."""
    levels, curves, fps = {}, {}, 20.0
    for label, paths in folders.items():
        groups = [load_group(p, "samples") for p in paths]
        fps = float(groups[0].settings.get("model_fps", 20.0))
        requested = [float(g.settings["style_values"][channel]["mean"]) for g in groups]
        realised = [[realised_style(t.motion, [channel], fps)[:, 0] for t in g.takes] for g in groups]
        flat = [r for run in realised for r in run]
        levels[label] = {
            **level_stats(np.concatenate(flat), float(np.mean(requested))),
            "run_medians": [float(np.median(np.concatenate(run))) for run in realised],
            "run_requested": requested,
        }
        n = min(len(r) for r in flat)
        curves[label] = (np.full(n, float(np.mean(requested))), np.stack([r[:n] for r in flat]))
    control_figure(dict(sorted(curves.items(), key=lambda kv: kv[1][0][0])), fps, plot, signal=channel)
    return {"channel": channel, "plot": plot.name, **channel_accuracy(levels)}


SPEECH_METRICS = (
    "hand speed x",
    "hand accel x",
    "hand jerk x",
    "beat consistency",
    "beat shifted mean",
    "beat p (shifted)",
)


def _rows(chosen: list, records: dict, report: dict, variant: str) -> dict:
    """{system: run_row} of the systems at their table level (records: their training records)."""
    return {
        s.name: run_row(records.get(s.name), s.folder(s.table_level), report, variant)
        for s in chosen
        if s.folder(s.table_level) in report["groups"]
    }


def _condition_rows(report: dict, variant: str) -> dict:
    """{condition: run_row} of GT, MM and mean-pose where the report has them."""
    return {c: run_row(None, c, report, variant) for c in CONDITIONS if c in report["groups"]}


def _figure4(chosen: list, folders: list[Path], sub: str, figures: Path, suffix: str = "") -> list[dict]:
    """`pooled_style` of every style system over the runs' folders/<sub>/<system folder>."""
    return [
        {
            "system": s.name,
            **pooled_style(
                {lv: [f / sub / s.folder(lv) for f in folders] for lv in s.levels},
                s.style,
                figures / f"style_{s.name}{suffix}.png",
            ),
        }
        for s in chosen
        if s.style and all((f / sub / s.folder(lv)).is_dir() for f in folders for lv in s.levels)
    ]


def study(chosen: list, runs: list[dict], variant: str, figures: Path) -> dict:
    """experiment.json's figures from the runs (`run_experiment`'s units): per run its rows (and
    per held-out speech), their summaries over runs, and Figure 4 pooled (plots in `figures`)."""
    per_run = [
        {
            **{k: run[k] for k in ("fold", "seed", "folder", "corpus", "test")},
            "systems": run["records"],
            "rows": _rows(chosen, run["records"], run["report"], variant) | _condition_rows(run["report"], variant),
            "speech_rows": {wav: _rows(chosen, {}, r, variant) for wav, r in run["speech"].items()},
        }
        for run in runs
    ]
    names = per_run[0]["rows"]
    speech = per_run[0]["speech_rows"]
    figures.mkdir(parents=True, exist_ok=True)
    folders = [Path(r["folder"]) for r in runs]
    return {
        "systems": runs[0]["records"],
        "test": runs[0]["test"],
        "runs": per_run,
        "summary": {n: summarise([r["rows"][n] for r in per_run]) for n in names},
        "speech_summary": {
            wav: {n: summarise([r["speech_rows"][wav][n] for r in per_run]) for n in rows}
            for wav, rows in speech.items()
        },
        "style": _figure4(chosen, folders, "samples", figures),
        "speech_style": {
            wav: _figure4(chosen, folders, f"speech-samples/{Path(wav).stem}", figures, f"_{Path(wav).stem}")
            for wav in speech
        },
    }


def _runs_ordered(entry: dict) -> str:
    """'a of n' runs whose own medians are ordered like the requests."""
    medians = np.array([level["run_medians"] for level in entry["levels"].values()])
    return f"{int(np.all(np.diff(medians, axis=0) > 0, axis=0).sum())} of {medians.shape[1]}"


def _style_lines(entry: dict, link: str) -> list[str]:
    levels = ", ".join(
        f"{label}: {fmt(v['median'])} (IQR {fmt(v['iqr'])}) at {fmt(v['requested'])}"
        for label, v in entry["levels"].items()
    )
    return [
        f"## {entry['channel']} control ({entry['system']}{link})",
        "",
        f"Pooled over runs: medians ordered: {fmt(entry['ordered'])}; each IQR narrower than the level gaps: "
        f"{fmt(entry['iqr_narrower'])}; ordered in {_runs_ordered(entry)} runs. Realised median (IQR) at the "
        f"requested value: {levels}.",
        "",
        f"![{entry['plot']}](figures/{entry['plot']})",
        "",
    ]


def markdown(chosen: list, state: dict, variant: str) -> str:
    """report.md: Table 1 over runs, Figure 4 pooled, and the held-out speakers' rows."""
    runs, summary = state["runs"], state["summary"]
    tests = "; ".join(
        sorted({f"{r['test']['take']} {r['test']['start_seconds']:g}-{r['test']['end_seconds']:g} s" for r in runs})
    )
    lines = [
        "# moglow experiment",
        "",
        f"Corpus {state['corpus']}, preset {state['preset']}; {state['folds']} fold(s) x {state['seeds']} seed(s) = "
        f"{len(runs)} run(s); test speech: {tests}. Each cell: the mean and its 95 % t-interval over the runs (the "
        "value itself for one run; every run's in experiment.json). Style systems at their 50 % level; kinematics "
        f"{variant} (the other variant and every level in each run's evaluation/report.md).",
        "",
    ]
    kinds = {s.name: s for s in chosen}
    record = runs[0]["systems"]
    rows = []
    for name, m in summary.items():
        r = record.get(name)
        steps = f"{cell(m['steps'])} ({cell(m['best step'])})" if r else "-"
        rows.append(
            [name, "yes" if name in kinds and kinds[name].probabilistic else ("no" if name in kinds else "-")]
            + [f"{r['tau']}+{r['lookahead']}" if r else "-", cell(m["parameters"]), steps]
            + [cell(m[k]) for k in METRICS[3:] if k != "beat shifted mean"]
        )
    lines += table(
        ["system", "probabilistic", "context (past+future)", "parameters", "steps", "train s"]
        + [k for k in METRICS[4:] if k != "beat shifted mean"],
        rows,
    )
    lines += [
        "- context: tau past poses + r future speech frames the model sees; steps: training steps run "
        "(the best checkpoint's step in brackets); train s: wall seconds of training.",
        "- test NLL/ch: held-out negative log-likelihood per channel on the test split (nats; flows only); bottom "
        "lines on the same frames in experiment.json.",
        "- x: ratio to the held-out truth (GT) of the hands' mean speed, acceleration and jerk; speed Hellinger: "
        "distance of the hands' speed histogram to GT's (0 same); FGD: Frechet Gesture Distance to GT; FGD floor: "
        "real against real (the corpus's validation stretch against its test stretch, each run's own).",
        "- beat consistency: speech onsets against hand-speed minima (sigma 0.1 s); beat p (shifted): the fraction "
        "of circular shifts of the speech onsets (every 0.5 s) under which the same beats score at least as well "
        "(small: the hands follow this speech); diversity: mean joint distance between two samples for the same "
        "speech (cm).",
        "- Each run's checkpoint (best.pt) was chosen on its fold's validation interval; the test intervals serve "
        "this report alone (choose recipes on validation too).",
        "",
    ]
    for entry in state["style"]:
        lines += _style_lines(entry, "")
    if state["speech_summary"]:
        lines += _speech_lines(state)
    if state["notes"]:
        lines += ["## Notes", ""] + [f"- {n}" for n in state["notes"]] + [""]
    return "\n".join(lines)


def _speech_lines(state: dict) -> list[str]:
    """The held-out speakers' table and their Figure 4s."""
    rows = [
        [name, wav] + [cell(m[k]) for k in SPEECH_METRICS]
        for wav, systems in state["speech_summary"].items()
        for name, m in systems.items()
    ]
    lines = [
        "## Held-out speakers' speech",
        "",
        "Each system sampled for every WAV of --speech (mean [95 % t-interval] over the runs). Kinematics against "
        "the run's held-out truth (GT); beat consistency against the WAV's own onsets, with its shifted null.",
        "",
    ]
    lines += table(["system", "speech"] + list(SPEECH_METRICS), rows)
    for wav, entries in state["speech_style"].items():
        for entry in entries:
            lines += _style_lines(entry, f", {wav}")
    return lines
