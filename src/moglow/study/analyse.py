"""`moglow study analyse`: rater screening, ratings per stimulus and per condition, one-way
ANOVA and Tukey's HSD with Figure 3's significance letters; STUDY_DIR/analysis/ gets
report.md, analysis.json and figure3.png (written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from moglow.errors import ConfigError
from moglow.evaluation.report import fmt, table
from moglow.formats.atomic import atomic_path, write_json, write_text, writing
from moglow.study.answers import ANSWERS, Answers
from moglow.study.manifest import load_manifest
from moglow.study.stats import letters, mean_ci, one_way_anova, tukey_hsd

ANALYSIS = "analysis"


MIN_RATERS = 2  # kept raters the tests need: with one, the within-condition variance is that rater's alone


def screen(ratings: list[tuple[str, str, int]], bottom_line: set[str], threshold: int = 3) -> set[str]:
    """The raters to exclude: those who scored any bottom-line stimulus above `threshold`
    (the paper's rule with 3)."""
    return {rater for rater, stimulus, score in ratings if stimulus in bottom_line and score > threshold}


def summarise(manifest: dict, ratings: list[tuple[str, str, int]], threshold: int = 3, alpha: float = 0.05) -> dict:
    """The analysis (as written to analysis.json) of main-phase `ratings` (rater, stimulus, score)."""
    stimuli = {s["id"]: s for s in manifest["stimuli"]}
    bottom_line = {sid for sid, s in stimuli.items() if s["bottom_line"]}
    excluded = screen(ratings, bottom_line, threshold)
    kept = [(r, s, score) for r, s, score in ratings if r not in excluded]
    per_stimulus = {}
    for sid, s in stimuli.items():
        scores = np.array([score for _, x, score in kept if x == sid], dtype=np.float64)
        per_stimulus[sid] = {
            "condition": s["condition"],
            "segment": s["segment"],
            "ratings": int(scores.size),
            "mean": float(scores.mean()) if scores.size else None,
        }
    conditions = {}
    for name in manifest["conditions"]:
        scores = np.array([score for _, x, score in kept if stimuli[x]["condition"] == name], dtype=np.float64)
        mean, low, high = mean_ci(scores) if scores.size else (None, None, None)
        conditions[name] = {
            "ratings": int(scores.size),
            "mean": mean,
            "ci95": [_finite(low), _finite(high)],
            "bottom_line": name in manifest["bottom_line_conditions"],
            "scores": scores,
        }
    tested = [n for n, c in conditions.items() if not c["bottom_line"] and c["ratings"]]
    counts = sorted(v["ratings"] for v in per_stimulus.values())
    per_rater = {}
    for r, _, _ in ratings:
        per_rater[r] = per_rater.get(r, 0) + 1
    result = {
        "raters": len(per_rater),
        "raters_complete": sum(n == len(stimuli) for n in per_rater.values()),
        "ratings_per_stimulus": {"min": counts[0], "median": float(np.median(counts)), "max": counts[-1]},
        "excluded_raters": sorted(excluded),
        "threshold": threshold,
        "judgements": len(ratings),
        "judgements_kept": len(kept),
        "excluded_fraction": 1 - len(kept) / len(ratings) if ratings else None,
        "per_stimulus": per_stimulus,
        "anova": None,
        "tukey": [],
        "letters": {},
        "alpha": alpha,
        "tested_conditions": tested,
        "tests_skipped": None,
    }
    kept_raters = len({r for r, _, _ in kept})
    spread = any(np.ptp(conditions[n]["scores"]) > 0 for n in tested)
    if len(tested) >= 2 and (kept_raters < MIN_RATERS or not spread):
        result["tests_skipped"] = (
            f"the ANOVA and Tukey's HSD need ratings from at least {MIN_RATERS} kept raters that vary within a "
            f"condition ({kept_raters} rater{'s' * (kept_raters != 1)} kept); collect more raters"
        )
    elif len(tested) >= 2 and len(kept) > len(tested):
        groups = [conditions[n]["scores"] for n in tested]
        result["anova"] = one_way_anova(groups)
        pairs = tukey_hsd(groups)
        result["tukey"] = [
            {
                "a": tested[p["i"]],
                "b": tested[p["j"]],
                **{k: p[k] for k in ("difference", "low", "high", "p")},
                "significant": p["p"] < alpha,
            }
            for p in pairs
        ]
        marks = letters([conditions[n]["mean"] for n in tested], {(p["i"], p["j"]) for p in pairs if p["p"] < alpha})
        result["letters"] = dict(zip(tested, marks))
    for c in conditions.values():
        del c["scores"]
    result["conditions"] = conditions
    return result


def _count(n: int, noun: str) -> str:
    """'1 rater', '2 raters'."""
    return f"{n} {noun}{'s' * (n != 1)}"


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else x


def analyse_study(study_dir: str | Path, threshold: int = 3) -> Path:
    """Analyse the ratings of `study_dir`; returns analysis/report.md."""
    study_dir = Path(study_dir)
    manifest = load_manifest(study_dir)
    if not (study_dir / ANSWERS).is_file():
        raise ConfigError(f"{study_dir}: no {ANSWERS} yet; collect ratings with `moglow study serve {study_dir}`")
    answers = Answers(study_dir / ANSWERS)
    try:
        ratings = answers.ratings("main")
    finally:
        answers.close()
    if not ratings:
        raise ConfigError(
            f"{study_dir / ANSWERS}: holds no ratings yet; collect some with `moglow study serve {study_dir}`"
        )
    result = summarise(manifest, ratings, threshold)
    out = study_dir / ANALYSIS
    out.mkdir(exist_ok=True)
    write_json(out / "analysis.json", result)
    _plot(result, manifest["question"]["text"], out / "figure3.png")
    return write_text(out / "report.md", _markdown(result, manifest))


def _plot(result: dict, title: str, path: Path) -> None:
    """Figure 3: mean rating per condition with 95 % CI bars and the significance letters."""
    from matplotlib.figure import Figure

    names = [n for n, c in result["conditions"].items() if c["ratings"]]
    means = np.array([result["conditions"][n]["mean"] for n in names])
    bounds = np.array([[np.nan if b is None else b for b in result["conditions"][n]["ci95"]] for n in names]).reshape(
        -1, 2
    )
    errors = np.nan_to_num(np.abs(bounds - means[:, None]).T)
    fig = Figure(figsize=(1.1 * len(names) + 2, 3.5), dpi=120)
    ax = fig.subplots()
    colours = ["0.6" if result["conditions"][n]["bottom_line"] else "C0" for n in names]
    ax.bar(names, means, yerr=errors, capsize=4, color=colours)
    for x, n in enumerate(names):
        ax.text(x, 5.1, result["letters"].get(n, ""), ha="center", va="bottom")
    ax.set_ylim(1, 5.6)
    ax.set_ylabel("mean rating (95 % CI)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    with writing(path), atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def _markdown(result: dict, manifest: dict) -> str:
    q, per = manifest["question"], result["ratings_per_stimulus"]
    lines = [
        "# moglow study analysis",
        "",
        f'Question: "{q["text"]}" (1 = {q["low"]}, 5 = {q["high"]}).',
        "",
        f"{_count(result['raters'], 'rater')}, {_count(result['judgements'], 'judgement')}; "
        f"{_count(len(result['excluded_raters']), 'rater')} excluded (scored a bottom-line stimulus above {result['threshold']}), removing "
        f"{fmt(100 * (result['excluded_fraction'] or 0))} % of the judgements. "
        f"{_count(result['raters_complete'], 'rater')} rated every stimulus; kept ratings per stimulus: {fmt(per['min'])} to {fmt(per['max'])}, median "
        f"{fmt(per['median'])} (the paper had 20).",
        "",
        "## Conditions",
        "",
    ]
    rows = [
        [
            n,
            c["ratings"],
            c["mean"],
            f"[{fmt(c['ci95'][0])}, {fmt(c['ci95'][1])}]",
            result["letters"].get(n, "-"),
            "yes" if c["bottom_line"] else "no",
        ]
        for n, c in result["conditions"].items()
    ]
    lines += table(["condition", "ratings", "mean", "95 % CI", "letters", "bottom line"], rows)
    lines += [
        "- letters: conditions sharing a letter do not differ significantly (Tukey's HSD, "
        f"alpha {result['alpha']}); bottom lines are screening stimuli, left out of the tests.",
        "",
    ]
    if result.get("tests_skipped"):
        lines += [f"No significance tests and no letters: {result['tests_skipped']}.", ""]
    if result["anova"]:
        a = result["anova"]
        lines += [
            f"One-way ANOVA over {', '.join(result['tested_conditions'])}: F({a['df_between']}, {a['df_within']}) = "
            f"{fmt(a['F'])}, p = {a['p']:.3g}.",
            "",
            "## Tukey's HSD",
            "",
        ]
        lines += table(
            ["pair", "difference", "95 % CI", "p", "significant"],
            [
                [
                    f"{t['a']} - {t['b']}",
                    t["difference"],
                    f"[{fmt(t['low'])}, {fmt(t['high'])}]",
                    f"{t['p']:.3g}",
                    "yes" if t["significant"] else "no",
                ]
                for t in result["tukey"]
            ],
        )
        lines.append("")
    else:
        lines += ["No tests: they need two rated conditions besides the bottom lines.", ""]
    lines += ["![Figure 3](figure3.png)", "", "## Ratings per stimulus", ""]
    lines += table(
        ["stimulus", "condition", "segment", "ratings", "mean"],
        [[sid, s["condition"], s["segment"], s["ratings"], s["mean"]] for sid, s in result["per_stimulus"].items()],
    )
    return "\n".join(lines) + "\n"
