"""`moglow inspect CORPUS`: what a prepared corpus holds, once it is loaded as training loads it."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from moglow.data.manifest import malformed
from moglow.data.splits import SPLITS


def describe_corpus(directory: str | Path) -> str:
    """Takes and their splits, frames per split, feature layout, speech config and style
    percentiles of the corpus at `directory` (CorpusError if it is not a complete corpus)."""
    from moglow.data.corpus import Corpus

    directory = Path(directory)
    corpus = Corpus.load(directory)  # checks what training loads: arrays, segments, numbers
    pipeline, m = corpus.pipeline, corpus.manifest  # pipeline.json read and checked too
    joints = (
        f"  pipeline:  {len(pipeline.selected)} of {pipeline.skeleton.num_joints} joints, root {pipeline.config.root}"
    )
    try:
        return _describe(directory, m) + "\n" + joints
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise malformed(directory, e) from None


def _describe(directory: Path, m: dict) -> str:
    fps = m["fps"]
    dims = {k: len(v) for k, v in m["features"].items()}
    source = m.get("source", {})
    lines = [
        f"{directory}: moglow corpus (format {m['format_version']}), preset {source.get('preset', '?')}, {fps:g} fps",
        f"  features:  motion {dims['motion']}, speech {dims['speech']}, style {dims['style']}"
        f" ({', '.join(m['features']['style']) or 'none'})",
        f"  takes ({len(m['takes'])}, {sum(t['duration_seconds'] for t in m['takes'].values()):.1f} s):",
    ]
    for name, take in sorted(m["takes"].items()):
        pieces = " | ".join(f"{split} {a:.1f}-{b:.1f} s" for split, a, b in take["splits"])
        lines.append(f"    {name}  {take['duration_seconds']:.2f} s at {take['source_fps']:g} fps: {pieces}")
    frames, original = defaultdict(int), defaultdict(int)
    for s in m["segments"]:
        frames[s["split"]] += s["stop"] - s["start"]
        if s["variant"] == "phase0":
            original[s["split"]] += s["stop"] - s["start"]
    lines.append("  splits (frames of the original take; with phase offsets, mirrored and augmented copies):")
    for split in SPLITS:
        lines.append(
            f"    {split:<5}  {original[split]:>7} frames ({original[split] / fps:.1f} s); {frames[split]:>7} in all"
        )
    augment = m.get("augment") or {}
    if augment.get("copies"):
        noise = augment["noise_db"]
        lines.append(
            f"  augmented copies: {augment['copies']} per take (training speech; seed {augment['seed']}): "
            f"gain +-{augment['gain_db']:g} dB, tilt +-{augment['tilt_db']:g} dB/octave, "
            f"noise {'none' if noise is None else f'{noise[0]:g}-{noise[1]:g} dB below speech'}, "
            f"speed 1 +- {augment['speed']:g}"
        )
    speech = m["speech"]
    lines.append(
        f"  speech:    {speech['num_mels']} log-mel bands {speech['fmin']:g}-{speech['fmax']:g} Hz at "
        f"{speech['sample_rate']} Hz{'' if speech.get('log_mel', True) else ' (not features)'}, mfcc {speech['mfcc']}, "
        f"prosody {speech['prosody']}, onset {speech.get('onset', False)}"
    )
    table = m["style"]["percentiles"]
    if table:
        qs = list(next(iter(table.values())))
        qs.sort(key=float)
        header = "  ".join(f"{q + '%':>8}" for q in qs)
        lines.append("  style percentiles (training split):")
        lines.append(f"    {'channel':<12} {'source':<22}{header}")
        channels = {c["name"]: c["source"] for c in m["style"]["channels"]}
        for name in m["features"]["style"]:
            row = "  ".join(f"{table[name][q]:>8.3g}" for q in qs)
            lines.append(f"    {name:<12} {channels.get(name, ''):<22}{row}")
    return "\n".join(lines)
