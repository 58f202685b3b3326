"""The paper's figures as PNG (matplotlib Agg), from Motions or plain arrays.

- `snapshot_figure`: onion-skin snapshots of motions side by side, e.g. low against high
  requested hand height (Figure 4, left).
- `control_figure`: realised against requested control over time, and as box plots per
  requested level (Figure 4, right).
- `kinematics_figure`: speed and acceleration histograms of generated motion against ground
  truth, with the same bins.

Sizes are in pixels; each figure is written under a temporary name and renamed.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from moglow.errors import ConfigError
from moglow.formats.atomic import atomic_path, writing
from moglow.motion.kinematics import derivative_magnitudes
from moglow.motion.skeleton import Motion
from moglow.render.body import COLOURS, body_keypoints, body_model, facing
from moglow.render.output import KEPT, check_output
from moglow.render.panel import DPI, LABEL_BAND, Panel
from moglow.render.scene import BACKGROUND, frame_cameras, make_stage, panel_layers, share_floor

LEVEL_COLOURS = ((0.17, 0.54, 0.62), (0.49, 0.45, 0.70), (0.88, 0.40, 0.31), (0.35, 0.60, 0.30), (0.85, 0.60, 0.15))
REFERENCE_COLOUR = COLOURS[0]


def snapshot_figure(
    motions: Sequence[Motion],
    out_path: str | os.PathLike,
    labels: Sequence[str] | None = None,
    snapshots: int = 8,
    alpha: float = 0.3,
    view: str = "front",
    panel_size: tuple[int, int] = (320, 400),
) -> Path:
    """One panel per motion, each showing `snapshots` evenly spaced frames (first to last)
    superimposed with opacity `alpha`: the still parts look solid, the moving parts ghostly.
    All panels share one scale. panel_size is (width, height) pixels."""
    if not motions:
        raise ConfigError("snapshot_figure: no motions given; pass e.g. [low, high]")
    if labels is not None and len(labels) != len(motions):
        raise ConfigError(f"snapshot_figure: {len(labels)} labels for {len(motions)} motions; give one per motion")
    if snapshots < 1 or not 0 < alpha <= 1:
        raise ConfigError(
            f"snapshot_figure: snapshots={snapshots}, alpha={alpha}; use snapshots >= 1 and 0 < alpha <= 1"
        )
    out_path = check_output(Path(out_path), ".png")
    stages = []
    for m in motions:
        model = body_model(m.skeleton)
        frames = np.unique(np.round(np.linspace(0, m.num_frames - 1, snapshots)).astype(np.int64))
        stages.append(make_stage(model, body_keypoints(model, m)[frames], facing(model, m)))
    width, height = panel_size
    band = LABEL_BAND * height if labels is not None else 0.0
    fig = Figure(figsize=(len(stages) * width / DPI, height / DPI), dpi=DPI, facecolor=BACKGROUND)
    stages = share_floor(stages)
    cameras = frame_cameras(stages, view, (width, height), band)
    for col, (stage, camera) in enumerate(zip(stages, cameras)):
        panel = Panel(
            fig,
            (col, 0, len(stages), 1),
            (width, height),
            panel_layers(stage, camera, DPI),
            title=labels[col] if labels is not None else None,
        )
        for t in range(stage.keypoints.shape[0]):
            panel.add_snapshot(t, alpha)
    return _save(fig, out_path)


def control_figure(
    levels: Mapping[str, tuple[np.ndarray, np.ndarray]],
    fps: float,
    out_path: str | os.PathLike,
    signal: str = "control",
    unit: str = "",
    size: tuple[int, int] = (1000, 400),
) -> Path:
    """levels maps a requested level's label (e.g. '15%') to (requested (T,), realised (N, T)):
    the requested control curve and what N samples realised, per frame at `fps`. Left: the
    curves over time (requested dashed, samples thin, one colour per level). Right: box plots
    of the realised values (all samples and frames) per level, the requested mean marked."""
    if not levels:
        raise ConfigError("control_figure: no levels given; pass {label: (requested (T,), realised (N, T))}")
    out_path = check_output(Path(out_path), ".png")
    curves = {label: _control_arrays(label, *pair) for label, pair in levels.items()}
    fig = Figure(figsize=(size[0] / DPI, size[1] / DPI), dpi=DPI, layout="constrained")
    over_time, boxes = fig.subplots(1, 2, width_ratios=(2.2, 1))
    axis_label = f"{signal} ({unit})" if unit else signal
    for i, (label, (requested, realised)) in enumerate(curves.items()):
        colour = LEVEL_COLOURS[i % len(LEVEL_COLOURS)]
        seconds = np.arange(requested.shape[0]) / fps
        over_time.plot(seconds, realised.T, color=colour, linewidth=0.8, alpha=0.45)
        over_time.plot(seconds, requested, color=colour, linewidth=2.0, linestyle="--", label=f"requested {label}")
    over_time.set_xlabel("time (s)")
    over_time.set_ylabel(axis_label)
    over_time.set_title("realised (thin) against requested (dashed)")
    over_time.legend(loc="best", fontsize="small", frameon=False)
    labels = list(curves)
    plot = boxes.boxplot(
        [realised.ravel() for _, realised in curves.values()], patch_artist=True, showfliers=False, widths=0.6
    )
    boxes.set_xticks(np.arange(1, len(labels) + 1), labels)
    for i, box in enumerate(plot["boxes"]):
        box.set_facecolor((*LEVEL_COLOURS[i % len(LEVEL_COLOURS)], 0.45))
    boxes.scatter(
        np.arange(1, len(labels) + 1),
        [requested.mean() for requested, _ in curves.values()],
        marker="D",
        color="black",
        zorder=3,
        label="requested (mean)",
    )
    boxes.set_xlabel("requested level")
    boxes.set_ylabel(axis_label)
    boxes.set_title("realised per requested level")
    boxes.legend(loc="best", fontsize="small", frameon=False)
    return _save(fig, out_path)


def _control_arrays(label: str, requested, realised) -> tuple[np.ndarray, np.ndarray]:
    """(T,) and (N, T) float arrays; ConfigError naming the level if they do not fit."""
    requested = np.asarray(requested, dtype=np.float64)
    realised = np.atleast_2d(np.asarray(realised, dtype=np.float64))
    if requested.ndim != 1 or realised.ndim != 2 or realised.shape[1] != requested.shape[0] or requested.size == 0:
        raise ConfigError(
            f"control_figure: level {label!r}: requested {requested.shape} and realised "
            f"{realised.shape} do not fit; give requested (T,) and realised (N, T)"
        )
    return requested, realised


def speeds_and_accelerations(positions: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint speeds (T-1, J) in units/s and acceleration magnitudes (T-2, J) in units/s^2
    from world positions (T, J, 3) sampled at `fps`, by finite differences."""
    return derivative_magnitudes(positions, fps, 1), derivative_magnitudes(positions, fps, 2)


def kinematics_figure(
    generated: Sequence[np.ndarray],
    reference: Sequence[np.ndarray],
    fps: float,
    out_path: str | os.PathLike,
    labels: tuple[str, str] = ("generated", "ground truth"),
    unit: str = "cm",
    bins: int = 40,
    size: tuple[int, int] = (900, 360),
) -> Path:
    """Histograms (densities) of joint speed and acceleration, pooled over joints and frames of
    the world position arrays (T, J, 3) in `generated` and `reference`, at `fps` (pass e.g.
    positions[:, hands] for the hands only). Both use the same bins, from 0 to the 99.5th
    percentile of all values; the rarer, larger values are left out."""
    if not generated or not reference:
        raise ConfigError("kinematics_figure: give at least one generated and one reference positions array")
    for name, arrays in (("generated", generated), ("reference", reference)):
        for i, p in enumerate(arrays):
            if np.ndim(p) != 3 or np.shape(p)[-1] != 3 or np.shape(p)[0] < 3:
                raise ConfigError(
                    f"kinematics_figure: {name}[{i}] has shape {np.shape(p)}; "
                    "give world positions (T, J, 3) with T >= 3"
                )
    out_path = check_output(Path(out_path), ".png")
    pooled = [_pooled(generated, fps), _pooled(reference, fps)]
    fig = Figure(figsize=(size[0] / DPI, size[1] / DPI), dpi=DPI, layout="constrained")
    axes = fig.subplots(1, 2)
    titles = (f"speed ({unit}/s)", f"acceleration ({unit}/s²)")
    for k, (ax, title) in enumerate(zip(axes, titles)):
        values = [series[k] for series in pooled]
        edges = np.linspace(0.0, np.percentile(np.concatenate(values), 99.5), bins + 1)
        gen, ref = values
        ax.hist(ref, bins=edges, density=True, color=REFERENCE_COLOUR, alpha=0.35, label=labels[1])
        ax.hist(gen, bins=edges, density=True, histtype="step", linewidth=1.8, color=LEVEL_COLOURS[2], label=labels[0])
        ax.set_xlabel(title)
        ax.set_ylabel("density")
        ax.legend(frameon=False, fontsize="small")
    return _save(fig, out_path)


def _pooled(series: Sequence[np.ndarray], fps: float) -> tuple[np.ndarray, np.ndarray]:
    """All speeds and all accelerations of a list of (T, J, 3) position arrays, flattened."""
    parts = [speeds_and_accelerations(np.asarray(p, dtype=np.float64), fps) for p in series]
    return np.concatenate([s.ravel() for s, _ in parts]), np.concatenate([a.ravel() for _, a in parts])


def _save(fig: Figure, out_path: Path) -> Path:
    """Write `fig` as PNG at its own pixel size, atomically."""
    FigureCanvasAgg(fig)
    with writing(out_path, KEPT.format(name=out_path.name)), atomic_path(out_path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, facecolor=fig.get_facecolor())
    return out_path
