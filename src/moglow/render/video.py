"""Motions to an MP4 with sound: one panel per motion (columns) and view (rows), labelled.

Drawing uses matplotlib's Agg canvas with reused artists and blitting: the floor and labels
are drawn once, and each frame only the shadow and body collections are redrawn with the
frame's precomputed segments (see `moglow.render.scene`).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from tqdm import tqdm

from moglow.audio.wav import audio_info
from moglow.errors import AudioError, BVHError, ConfigError
from moglow.motion.bvh import read_bvh
from moglow.motion.skeleton import Motion
from moglow.render.body import body_keypoints, body_model, facing
from moglow.render.encode import VideoEncoder
from moglow.render.output import check_output
from moglow.render.panel import DPI, LABEL_BAND, Panel
from moglow.render.scene import BACKGROUND, Stage, frame_cameras, make_stage, panel_layers, resample_points, share_floor
from moglow.render.scene import framing_distance as scene_framing_distance


def render_video(
    motions: Sequence[Motion],
    out_path: str | os.PathLike,
    wav: str | os.PathLike | None = None,
    labels: Sequence[str] | None = None,
    views: Sequence[str] = ("front",),
    size: tuple[int, int] = (320, 400),
    fps: float | None = None,
    progress: bool = True,
    min_distance: float = 0.0,
) -> Path:
    """Render `motions` side by side (one column each, one row per view: 'front',
    'three-quarter', 'side') to an H.264 MP4 at `out_path`, with AAC audio from `wav` if given.

    size is (width, height) pixels per panel (rounded up to even numbers); fps defaults to the
    first motion's rate (other motions are resampled; shorter ones hold their last frame).
    The video lasts as long as the longest motion; the audio is trimmed or padded with
    silence to match. min_distance: the camera stays at least this far (world units) from the
    take's centre (`framing_distance` of several takes: separate videos at one scale).
    Returns the output path.
    """
    if not motions:
        raise ConfigError("render_video: no motions given; pass at least one Motion")
    if labels is not None and len(labels) != len(motions):
        raise ConfigError(
            f"`labels={','.join(map(str, labels))}`: {len(labels)} labels for {len(motions)} motions; give one label "
            "per motion, in order",
            field="labels",
        )
    if not views:
        raise ConfigError("render_video: no views given; use e.g. views=('front',)")
    for i, m in enumerate(motions):
        if m.num_frames == 0:
            raise ConfigError(f"render_video: motion {labels[i] if labels else i} has no frames")
    width, height = (int(s) + int(s) % 2 for s in size)
    if width < 16 or height < 16:
        raise ConfigError(f"render_video: panel size {size} is too small; use at least (16, 16) pixels")
    out_path = check_output(Path(out_path), ".mp4")
    seconds = [m.num_frames / m.fps for m in motions]
    if max(seconds) - min(seconds) > 1.0:
        warnings.warn(
            f"the motions last {min(seconds):.1f} to {max(seconds):.1f} s: the shorter ones hold "
            "their last pose to the end of the video"
        )
    if wav is not None:
        speech_seconds = check_wav(Path(wav))
        if abs(speech_seconds - max(seconds)) > 1.0:
            warnings.warn(
                f"{wav}: the speech lasts {speech_seconds:.1f} s but the video {max(seconds):.1f} s: the "
                "audio is trimmed or padded with silence to match; is it the motion's speech?"
            )

    out_fps = float(fps if fps is not None else motions[0].fps)
    num_frames = max(round(m.num_frames * out_fps / m.fps) for m in motions)
    stages = share_floor([_stage(m, out_fps, num_frames) for m in motions])
    band = LABEL_BAND * height if labels is not None or len(views) > 1 else 0.0
    fig = Figure(figsize=(len(stages) * width / DPI, len(views) * height / DPI), dpi=DPI, facecolor=BACKGROUND)
    canvas = FigureCanvasAgg(fig)
    panels = []
    for row, view in enumerate(views):
        cameras = frame_cameras(stages, view, (width, height), band, min_distance=min_distance)
        for col, (stage, camera) in enumerate(zip(stages, cameras)):
            title = labels[col] if labels is not None and row == 0 else None
            tag = view if len(views) > 1 else None
            panels.append(
                Panel(
                    fig,
                    (col, row, len(stages), len(views)),
                    (width, height),
                    panel_layers(stage, camera, DPI),
                    title,
                    tag,
                )
            )
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    with VideoEncoder(out_path, (len(stages) * width, len(views) * height), out_fps, num_frames, wav) as encoder:
        for t in tqdm(range(num_frames), desc=f"render {out_path.name}", unit="frame", disable=not progress):
            canvas.restore_region(background)
            for panel in panels:
                panel.draw(t)
            encoder.write(canvas.buffer_rgba())
    return out_path


def framing_distance(motions: Sequence[Motion], view: str = "front", size: tuple[int, int] = (320, 400)) -> float:
    """The camera distance at which `render_video` (one motion, no labels, one view) frames
    every one of `motions` at `size`: pass it as min_distance to draw them all alike."""
    width, height = (int(s) + int(s) % 2 for s in size)
    return scene_framing_distance([_stage(m, m.fps, m.num_frames) for m in motions], view, (width, height))


def render_files(
    bvh_paths: Sequence[str | os.PathLike],
    out_path: str | os.PathLike,
    wav: str | os.PathLike | None = None,
    labels: Sequence[str] | None = None,
    views: Sequence[str] = ("front",),
    size: tuple[int, int] = (320, 400),
    fps: float | None = None,
) -> Path:
    """`moglow render MOTION.bvh [--compare OTHER.bvh ...] [--wav SPEECH.wav] --out CLIP.mp4`:
    read the BVH files and render them side by side, labelled with their file names when
    there are several (or with `labels`)."""
    paths = [Path(p) for p in bvh_paths]
    if labels is None and len(paths) > 1:
        stems = [p.stem for p in paths]
        labels = stems if len(set(stems)) == len(stems) else [f"{p.parent.name}/{p.stem}" for p in paths]
    return render_video(
        [_drawable(p) for p in paths], out_path, wav=wav, labels=labels, views=views, size=size, fps=fps
    )


def _drawable(path: Path) -> Motion:
    """The motion of the BVH `path`; BVHError if its skeleton gives no bone to draw."""
    motion = read_bvh(path)
    if not len(body_model(motion.skeleton).capsules):
        raise BVHError(
            f"{path}: none of its {motion.skeleton.num_joints} joints has a bone long enough to draw beside the "
            "size of the whole skeleton; render a take of a body"
        )
    return motion


def check_wav(wav: Path) -> float:
    """The duration in seconds of `wav`; AudioError unless it is a readable audio file with at
    least one sample."""
    if not wav.exists():
        raise AudioError(f"`wav={wav}`: no such audio file; check the path")
    rate, frames = audio_info(wav)
    return frames / rate


def _stage(motion: Motion, out_fps: float, num_frames: int) -> Stage:
    model = body_model(motion.skeleton)
    keypoints = resample_points(body_keypoints(model, motion), motion.fps, out_fps, num_frames)
    return make_stage(model, keypoints, facing(model, motion))
