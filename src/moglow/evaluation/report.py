"""The report folder: report.json, report.md and PNG plots, written all or nothing.

Everything is written into a hidden temporary folder beside `out`, which is then renamed into
place; `out` must be new or empty, so an earlier report is never overwritten.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from moglow.errors import ConfigError
from moglow.evaluation.fgd import STRIDE, WINDOW
from moglow.formats.atomic import atomic_folder

REPORT_JSON, REPORT_MD = "report.json", "report.md"


@dataclass
class Plot:
    """A PNG of the report: its file `name` and `draw(path)`, which writes it."""

    name: str
    draw: Callable[[Path], object]


def check_report_dir(out: Path) -> Path:
    """`out` after checking it is a new or empty folder (ConfigError otherwise)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"`out={out}`: is a file; give a new folder for the report")
    if out.is_dir() and any(out.iterdir()):
        raise ConfigError(
            f"`out={out}`: the folder is not empty; give a new or empty folder (reports are never overwritten)"
        )
    return out


def write_report(out: Path, report: dict, plots: list[Plot]) -> Path:
    """Write report.json, report.md and the plots into the new or empty folder `out`."""
    out = check_report_dir(Path(out))
    with atomic_folder(out) as staging:
        for plot in plots:
            plot.draw(staging / plot.name)
        report = {**report, "plots": [p.name for p in plots]}
        (staging / REPORT_JSON).write_text(json.dumps(_finite(report), indent=2) + "\n")
        (staging / REPORT_MD).write_text(markdown(report))
    return out


def _finite(x):
    """NaN and infinities as null (JSON has neither)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def fmt(x, digits: int = 3) -> str:
    """A number for a table: 3 decimals (or 3 significant digits when very large or small), '-' for none."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}g}" if abs(x) >= 1000 or abs(x) < 0.01 else f"{x:.{digits}f}".rstrip("0").rstrip(".") or "0"


def table(header: list[str], rows: list[list]) -> list[str]:
    """Markdown lines of a table (numbers through `fmt`), then a blank line."""
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(v if isinstance(v, str) else fmt(v) for v in row) + " |" for row in rows]
    return lines + [""]


def markdown(report: dict) -> str:
    """report.md: one table per metric, each column explained below its table."""
    fps, ref = report["fps"], report["reference"]
    lines = ["# moglow evaluation report", ""]
    if report.get("command"):
        lines += ["Made by:", "", "```", report["command"], "```", ""]
    lines += [
        f"Reference (held-out truth): {ref['takes']} takes, {ref['frames']} frames ({ref['seconds']:.1f} s) at "
        f"{fmt(fps)} fps, from {', '.join(ref.get('paths', []))}. Positions are in the BVH's units (cm for ZEGGS). "
        f"Joint groups: " + "; ".join(f"{g} = {', '.join(j)}" for g, j in report["joint_groups"].items()) + ".",
        "",
    ]
    lines += ["## Systems", ""]
    lines += table(
        ["group", "takes", "frames", "seconds", "path"],
        [[n, g["takes"], g["frames"], g["seconds"], g["path"]] for n, g in report["groups"].items()],
    )
    lines += _kinematics(report)
    lines += _histograms(report)
    lines += _fgd(report)
    lines += _beats(report)
    lines += _diversity(report)
    lines += _nll(report)
    lines += _style(report)
    if report.get("notes"):
        lines += ["## Notes", ""] + [f"- {n}" for n in report["notes"]] + [""]
    return "\n".join(lines)


def _kinematics(report: dict) -> list[str]:
    lines = []
    kin, fps = report["kinematics"], report["fps"]
    for variant in kin["reference"]:
        lines += [f"## Speed, acceleration and jerk ({variant}, {fmt(fps)} fps)", ""]
        rows = []
        for joints, ref in kin["reference"][variant].items():
            rows.append(
                [
                    "reference",
                    joints,
                    report["reference"]["frames"],
                    ref["speed"],
                    1.0,
                    ref["acceleration"],
                    1.0,
                    ref["jerk"],
                    1.0,
                ]
            )
        for name, g in kin["groups"].items():
            for joints, s in g["stats"][variant].items():
                r = g["ratio"][variant][joints]
                rows.append(
                    [
                        name,
                        joints,
                        report["groups"][name]["frames"],
                        s["speed"],
                        r["speed"],
                        s["acceleration"],
                        r["acceleration"],
                        s["jerk"],
                        r["jerk"],
                    ]
                )
        lines += table(["group", "joints", "frames", "speed", "x ref", "acceleration", "x ref", "jerk", "x ref"], rows)
        lines += [
            "- speed: mean over frames and the group's joints of |dx/dt| (units/s), finite differences at the "
            "evaluation rate, pooled over the group's takes (frames: how many).",
            "- acceleration: the same of |d2x/dt2| (units/s^2); jerk: of |d3x/dt3| (units/s^3).",
            "- x ref: the value divided by the reference's (1: moves like the truth; 4: four times as fast).",
            f"- {variant}: "
            + (
                "root translation and heading removed (the body's own motion)."
                if variant == "hip-centric"
                else "world positions as recorded (root motion included)."
            ),
            "",
        ]
    return lines


def _histograms(report: dict) -> list[str]:
    rows = [
        [name, joints, h["speed"]["hellinger"], h["acceleration"]["hellinger"], report["groups"][name]["frames"]]
        for name, by_joints in report["histograms"].items()
        for joints, h in by_joints.items()
    ]
    lines = ["## Speed and acceleration histograms (hip-centric)", ""]
    lines += table(["group", "joints", "speed Hellinger", "acceleration Hellinger", "frames"], rows)
    lines += [
        "- Hellinger distance between the group's and the reference's histograms (40 bins from 0 to the reference's "
        "99.5th percentile, larger values in the last bin): 0 same distribution, 1 no overlap.",
        "",
    ]
    lines += [f"![{p}]({p})" for p in report.get("plots", []) if p.startswith("kinematics_")] + [""]
    return lines


def _fgd(report: dict) -> list[str]:
    if not report.get("fgd"):
        return []
    floor = report["fgd"].get("floor")
    rows = [[n, f["fgd"], f["generated_windows"], f["reference_windows"]] for n, f in report["fgd"]["groups"].items()]
    if floor:
        rows.append(["floor: real vs real", floor["fgd"], floor["generated_windows"], floor["reference_windows"]])
    lines = ["## Frechet Gesture Distance", ""]
    lines += table(["group", "FGD", "windows", "reference windows"], rows)
    lines += [
        f"- FGD: Frechet distance between Gaussians fitted to the codes of {WINDOW}-frame windows (stride {STRIDE}, "
        "at the corpus rate) of hip-centric joint positions and velocities, of the group and of the reference; the "
        f"linear encoder (principal components) was fitted to the training split of {report['fgd']['corpus']}, each "
        "code scaled to unit "
        "variance there. 0: indistinguishable; lower is better.",
    ]
    if floor:
        lines.append(
            f"- floor: the same distance between two disjoint held-out stretches of real motion, "
            f"{floor['generated']} against {floor['reference']}: a system near it moves like other real stretches."
        )
    return lines + [""]


def _beats(report: dict) -> list[str]:
    beats = report.get("beats")
    if not beats:
        return []
    rows = [["reference", *(_beat_row(beats["reference"]))]] + [[n, *_beat_row(b)] for n, b in beats["groups"].items()]
    lines = ["## Beat consistency", ""]
    lines += table(
        ["group", "takes", "kinematic beats", "speech onsets", "score", "chance", "shifted mean (sd)", "p shifted"],
        rows,
    )
    lines += [
        f"- score: mean over kinematic beats (prominent minima of hand speed) of exp(-d^2 / (2 sigma^2)), d the "
        f"distance to the nearest speech onset (log-mel spectral flux peaks), sigma = {beats['sigma_seconds']} s: "
        "1 every beat on an onset; compare with the reference's.",
        "- chance: the score of beats at uniformly random times against the same onsets (timing unrelated to "
        "the speech scores this).",
        f"- shifted: the same beats against the speech onsets shifted circularly by every "
        f"{beats.get('shift_step_seconds')} s from {beats.get('shift_margin_seconds')} s to the take's length less "
        "that; p: the fraction of the shifts (and the matched score) scoring at least the score, takes pooled per "
        "shift over all their beats. A small p says the hands follow this speech, not just any speech.",
        "",
    ]
    return lines


def _beat_row(b: dict | None) -> list:
    if b is None:
        return ["-"] * 7
    mean, sd = b.get("shifted_mean"), b.get("shifted_sd")
    shifted = "-" if mean is None else f"{fmt(mean)} ({fmt(sd)})"
    return [b["takes"], b["beats"], b["onsets"], b["score"], b["chance"], shifted, b.get("shifted_p")]


def _diversity(report: dict) -> list[str]:
    lines = ["## Diversity (hip-centric)", ""]
    lines += table(
        ["group", "samples", "pairs", "between samples", "to truth"],
        [[n, d["samples"], d["pairs"], d["between_samples"], d["to_truth"]] for n, d in report["diversity"].items()],
    )
    lines += [
        "- between samples: mean joint distance (units) between two samples of the group, over all pairs and frames "
        "(0: every sample the same motion).",
        "- to truth: mean joint distance between each sample and the held-out truth for its speech.",
        "",
    ]
    return lines


def _nll(report: dict) -> list[str]:
    nll = report.get("nll")
    if not nll:
        return []
    lines = ["## Held-out negative log-likelihood (nats)", "", f"Checkpoint {nll['checkpoint']}.", ""]
    rows = []
    for split, r in nll["splits"].items():
        b = r["bottom_lines"]
        rows.append(
            [
                split,
                r["windows"],
                r["frames"],
                r["flow"]["nll_frame"],
                r["flow"]["nll_channel"],
                b["standard_normal"]["nll_channel"],
                b["previous_pose"]["nll_channel"],
                b["linear_ar"]["nll_channel"],
            ]
        )
    lines += table(
        [
            "split",
            "windows",
            "frames",
            "flow per frame",
            "flow per channel",
            "standard normal",
            "previous pose",
            "linear AR",
        ],
        rows,
    )
    lines += [
        "- flow: mean -log p(x_t | past poses, speech, style) of the standardised features, scored as in validation "
        "(windows of the run's length, no data dropout); per channel = per frame / channels.",
        "- standard normal, previous pose (+ Gaussian step), linear AR (least squares on the tau past poses + Gaussian "
        "residual): bottom lines fitted on the training split, on the same frames, per channel. A model worse than "
        "them has not learnt the motion's continuity.",
        "",
    ]
    return lines


def _style(report: dict) -> list[str]:
    if not report.get("style"):
        return []
    lines = ["## Style control accuracy", ""]
    for entry in report["style"]:
        lines += [f"### {entry['channel']} ({entry['checkpoint'] or 'unknown checkpoint'})", ""]
        lines += table(
            ["level", "group", "requested", "median", "q25", "q75", "IQR", "median error", "frames"],
            [
                [label, s["group"], s["requested"], s["median"], s["q25"], s["q75"], s["iqr"], s["error"], s["frames"]]
                for label, s in entry["levels"].items()
            ],
        )
        lines += [
            f"Medians ordered as requested: {fmt(entry['ordered'])}. Every IQR narrower than the gaps between the "
            f"requested levels: {fmt(entry['iqr_narrower'])}.",
            "",
            "- realised: the 4 s smoothed style signal of the samples at the model's rate; median and quartiles over "
            "all frames of all samples of the level; median error = median - requested.",
            "",
            f"![{entry['plot']}]({entry['plot']})",
            "",
        ]
    return lines
