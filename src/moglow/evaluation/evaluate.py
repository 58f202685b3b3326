"""`moglow evaluate`: generated takes against held-out truth, every metric, one report folder.

    from moglow.evaluation import evaluate
    evaluate(["out/mg_h_15", "out/mg_h_85"], ["truth/"], "report/", corpus="corpus", checkpoint="run/best.pt")

All inputs are read and checked first (see `inputs.py`), then every metric is computed, then
the report folder (report.json, report.md, PNG plots) is written into a temporary folder and
renamed into place: a failure leaves no half-written report.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

import moglow
from moglow.audio import load_wav
from moglow.data.corpus import Corpus
from moglow.errors import ConfigError
from moglow.evaluation import beats as beat_metrics
from moglow.evaluation.diversity import diversity
from moglow.evaluation.fgd import fgd, gesture_encoder, real_floor
from moglow.evaluation.histograms import histogram_distance
from moglow.evaluation.inputs import Group, check_takes, load_group, unique_names
from moglow.evaluation.kinematics import (
    QUANTITIES,
    VARIANTS,
    evaluation_positions,
    joint_groups,
    kinematic_ratios,
    pooled_means,
)
from moglow.evaluation.nll import flow_nll
from moglow.evaluation.report import Plot, check_report_dir, write_report
from moglow.evaluation.style_accuracy import channel_accuracy, controlled_channels, level_stats, realised_style
from moglow.limits import frame_rate
from moglow.motion.kinematics import derivative_magnitudes
from moglow.render.figures import control_figure, kinematics_figure

FORMAT_VERSION = 1
HISTOGRAM_GROUPS = ("hands", "all")


def evaluate(
    generated: list[str | Path],
    reference: list[str | Path],
    out: str | Path,
    speech: str | Path | None = None,
    checkpoint: str | Path | None = None,
    corpus: str | Path | None = None,
    fps: float = 20.0,
    bins: int = 40,
    fgd_encoder: str | Path | None = None,
    command: str | None = None,
) -> Path:
    """Evaluate each generated folder (or BVH file) as one group against the reference takes
    and write the report folder `out` (new or empty). speech: a WAV or a folder of WAVs
    (see `inputs.py`); corpus: enables FGD (encoder trained on its training split, cached, or
    at `fgd_encoder`); checkpoint (with corpus): held-out NLL and bottom lines; command: the
    command line shown in the report. Returns `out`."""
    out = check_report_dir(Path(out))
    if not generated or not reference:
        raise ConfigError("give at least one generated folder and `reference` takes")
    if checkpoint is not None and corpus is None:
        raise ConfigError(f"`checkpoint={checkpoint}`: the NLL needs the corpus it was trained on; give `corpus`")
    if fgd_encoder is not None and corpus is None:
        raise ConfigError(f"`fgd_encoder={fgd_encoder}`: the FGD is computed with the takes' corpus; give `corpus`")
    fps = frame_rate(fps)
    speech = None if speech is None else Path(speech)
    if speech is not None and not speech.exists():
        raise ConfigError(f"`speech={speech}`: no such WAV file or folder; check the path")
    references = [load_group(p, "`reference`", speech) for p in reference]
    groups = [load_group(p, "generated", speech) for p in generated]
    unique_names(groups)
    check_takes(groups, references, fps)
    loaded = Corpus.load(Path(corpus)) if corpus is not None else None
    truth = [t for g in references for t in g.takes]
    if loaded is not None and loaded.pipeline.skeleton.names != truth[0].motion.skeleton.names:
        raise ConfigError(
            f"`corpus={corpus}`: its skeleton is not the reference's ({truth[0].path}); give the corpus "
            "the takes come from"
        )

    report, plots = _metrics(groups, truth, fps, bins, loaded, fgd_encoder, checkpoint)
    report["reference"]["paths"] = [str(g.path) for g in references]
    report["command"] = command
    return write_report(out, report, plots)


def _metrics(
    groups: list[Group], truth: list, fps: float, bins: int, corpus: Corpus | None, fgd_encoder, checkpoint
) -> tuple[dict, list[Plot]]:
    joint_sets = joint_groups(truth[0].motion.skeleton)
    positions = {}
    for take in tqdm([t for g in groups for t in g.takes] + truth, desc="positions", leave=False, disable=None):
        positions[id(take)] = evaluation_positions(take.motion, fps)
    reference_stats = {v: pooled_means([positions[id(t)][v] for t in truth], fps, joint_sets) for v in VARIANTS}
    report = {
        "format_version": FORMAT_VERSION,
        "moglow_version": moglow.__version__,
        "fps": fps,
        "bins": bins,
        "joint_groups": {g: [truth[0].motion.skeleton.names[j] for j in js] for g, js in joint_sets.items()},
        "reference": _counts(truth, fps),
        "groups": {},
        "kinematics": {"reference": reference_stats, "groups": {}},
        "histograms": {},
        "diversity": {},
        "beats": None,
        "fgd": None,
        "nll": None,
        "style": [],
        "notes": [],
    }
    plots: list[Plot] = []
    for group in groups:
        report["groups"][group.name] = {"path": str(group.path), **_counts(group.takes, fps)}
        stats = {v: pooled_means([positions[id(t)][v] for t in group.takes], fps, joint_sets) for v in VARIANTS}
        report["kinematics"]["groups"][group.name] = {"stats": stats, "ratio": kinematic_ratios(stats, reference_stats)}
        report["histograms"][group.name] = _histograms(group.takes, truth, positions, joint_sets, fps, bins)
        gen_hands = [positions[id(t)]["hip-centric"][:, joint_sets["hands"]] for t in group.takes]
        ref_hands = [positions[id(t)]["hip-centric"][:, joint_sets["hands"]] for t in truth]
        plots.append(
            Plot(
                f"kinematics_{_safe(group.name)}.png",
                lambda path, g=gen_hands, r=ref_hands, n=group.name: kinematics_figure(
                    g, r, fps, path, labels=(n, "reference")
                ),
            )
        )
        match = _truth_for(group, truth)
        report["diversity"][group.name] = {
            **diversity(
                [positions[id(t)]["hip-centric"] for t in group.takes],
                None if match is None else positions[id(match)]["hip-centric"],
            ),
            "truth": None if match is None else str(match.path),
        }
    report["beats"] = _beats(groups, truth, positions, joint_sets, fps, report["notes"])
    if corpus is not None:
        encoder = gesture_encoder(corpus, fgd_encoder)
        reference_motions = [t.motion for t in truth]
        report["fgd"] = {
            "corpus": str(corpus.directory),
            "floor": real_floor(encoder, corpus),
            "groups": {g.name: fgd(encoder, [t.motion for t in g.takes], reference_motions) for g in groups},
        }
        if report["fgd"]["floor"] is None:
            report["notes"].append(
                "FGD floor: not computed (the corpus needs a val and a test split of 2 windows each)."
            )
    else:
        report["notes"].append("FGD: not computed (it needs --corpus, whose training split trains its encoder).")
    if checkpoint is not None:
        splits = [s for s in ("val", "test") if corpus.segments(s)]
        report["nll"] = {"checkpoint": str(checkpoint), "splits": {s: flow_nll(checkpoint, corpus, s) for s in splits}}
    style, style_plots = _style(groups)
    report["style"], plots = style, plots + style_plots
    return report, plots


def _counts(takes: list, fps: float) -> dict:
    return {
        "takes": len(takes),
        "frames": int(sum(round(t.motion.duration * fps) for t in takes)),
        "seconds": float(sum(t.motion.duration for t in takes)),
        "source_fps": sorted({float(t.motion.fps) for t in takes}),
    }


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _histograms(takes, truth, positions, joint_sets, fps, bins) -> dict:
    """{group: {quantity: histogram_distance}} of hip-centric speed and acceleration."""
    out = {}
    for g in HISTOGRAM_GROUPS:
        out[g] = {}
        for order, quantity in enumerate(QUANTITIES[:2], start=1):

            def values(series):
                return np.concatenate(
                    [
                        derivative_magnitudes(positions[id(t)]["hip-centric"][:, joint_sets[g]], fps, order).ravel()
                        for t in series
                    ]
                )

            out[g][quantity] = histogram_distance(values(takes), values(truth), bins)
    return out


def _truth_for(group: Group, truth: list):
    """The reference take for the group's speech: the one with the same speech file, else the
    one named like the speech, else the only reference take; None otherwise."""
    speech = {t.speech.resolve() for t in group.takes if t.speech is not None}
    for take in truth:
        if take.speech is not None and take.speech.resolve() in speech:
            return take
    stems = {p.stem for p in speech}
    named = [t for t in truth if t.path.stem in stems]
    if len(named) == 1:
        return named[0]
    return truth[0] if len(truth) == 1 else None


def _beats(groups, truth, positions, joint_sets, fps, notes) -> dict | None:
    """Beat consistency per group and for the reference, pooled over the takes with speech,
    with the shifted null (`beats.shifted_null`)."""
    onsets: dict[Path, np.ndarray] = {}

    def score(takes) -> dict | None:
        spoken = [t for t in takes if t.speech is not None]
        if not spoken:
            return None
        scored = []
        for take in spoken:
            if take.speech not in onsets:
                onsets[take.speech] = beat_metrics.speech_onsets(*load_wav(take.speech))
            beats = beat_metrics.kinematic_beats(positions[id(take)]["hip-centric"][:, joint_sets["hands"]], fps)
            scored.append((beats, onsets[take.speech], take.motion.duration))
        null = beat_metrics.shifted_null(scored) or {}
        seconds = sum(t.motion.duration for t in spoken)
        return {
            "score": null.get("score"),
            "beats": int(sum(len(b) for b, _, _ in scored)),
            "takes": len(spoken),
            "onsets": int(sum(len(o) for _, o, _ in scored)),
            "chance": sum(beat_metrics.chance_consistency(o, d) * d for _, o, d in scored) / seconds,
            "shifted_mean": null.get("shifted_mean"),
            "shifted_sd": null.get("shifted_sd"),
            "shifted_p": null.get("p"),
            "shifts": null.get("shifts", 0),
            "take_p": null.get("take_p"),
        }

    result = {
        "sigma_seconds": beat_metrics.SIGMA_SECONDS,
        "shift_step_seconds": beat_metrics.SHIFT_STEP_SECONDS,
        "shift_margin_seconds": beat_metrics.SHIFT_MARGIN_SECONDS,
        "reference": score(truth),
        "groups": {g.name: score(g.takes) for g in groups},
    }
    if result["reference"] is None and not any(result["groups"].values()):
        notes.append("Beat consistency: not computed (no take has speech: give --speech).")
        return None
    return result


def _style(groups: list[Group]) -> tuple[list[dict], list[Plot]]:
    """Style accuracy per (checkpoint, controlled channel), levels from the groups' settings."""
    table: dict[tuple[str, str, float], dict[str, tuple[float, list[np.ndarray], str]]] = {}
    for group in groups:
        settings = group.settings
        model_fps = float(settings.get("model_fps", 20.0))
        for channel, label in controlled_channels(settings).items():
            values = settings["style_values"][channel]
            if not np.isclose(values["min"], values["max"], rtol=1e-5, atol=1e-6):
                continue  # a curve, not a level
            realised = [realised_style(t.motion, [channel], model_fps)[:, 0] for t in group.takes]
            key = (str(settings.get("checkpoint", "")), channel, model_fps)
            table.setdefault(key, {})[label] = (float(values["mean"]), realised, group.name)
    entries, plots = [], []
    for k, ((source, channel, model_fps), levels) in enumerate(sorted(table.items())):
        stats = {
            label: {**level_stats(np.concatenate(r), req), "group": name} for label, (req, r, name) in levels.items()
        }
        entries.append({"checkpoint": source, "channel": channel, "fps": model_fps, **channel_accuracy(stats)})
        curves = {}
        for label, (req, realised, _) in sorted(levels.items(), key=lambda kv: kv[1][0]):
            n = min(len(r) for r in realised)
            curves[label] = (np.full(n, req), np.stack([r[:n] for r in realised]))
        plots.append(
            Plot(
                f"style_{k}_{_safe(channel)}.png",
                lambda path, c=curves, ch=channel, f=model_fps: control_figure(c, f, path, signal=ch),
            )
        )
        entries[-1]["plot"] = plots[-1].name
    return entries, plots
