"""From keypoints to 2-D drawing data, vectorised over frames: depth-sorted capsules with
outlines, their shadows on the floor, and the floor disc with its grid.

Capsules become round-capped line segments (a sphere is a segment of zero length), drawn far
to near (painter's algorithm) in one matplotlib LineCollection per panel. Widths are in
points at `dpi`; pixel coordinates as in `moglow.render.camera`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from moglow.render.body import BodyModel
from moglow.render.camera import Camera, fit_distance, focal_length, look_at, view_basis

BACKGROUND = (0.965, 0.961, 0.949)
FLOOR = (0.905, 0.897, 0.878)
GRID = (0.84, 0.83, 0.81)
SHADOW = ((0.86, 0.85, 0.83), (0.79, 0.78, 0.76))  # soft edge, core
OUTLINE_PX = 1.2  # outline thickness on each side of a capsule, pixels
OUTLINE_DARKEN = 0.55
DEPTH_FADE = 0.35  # the farthest parts are mixed this much towards the background
SPHERE_STUB = 1e-3  # spheres are drawn 1e-3 px long (snapping off) so Agg draws their round caps
HOVER = 0.5  # a legless figure's lowest point is this many shoulder widths above the floor


@dataclass(frozen=True)
class Layers:
    """Per-frame drawing data of one panel: segments (T, N, 2, 2) pixels, widths (T, N)
    points, colours (T, N, 4) RGBA, for the body (far to near, outlines before fills) and for
    its shadow; the static floor polygon (K, 2) and grid segments (G, 2, 2)."""

    body_segments: np.ndarray
    body_widths: np.ndarray
    body_colours: np.ndarray
    shadow_segments: np.ndarray
    shadow_widths: np.ndarray
    shadow_colours: np.ndarray
    floor_polygon: np.ndarray
    grid_segments: np.ndarray


@dataclass(frozen=True)
class Stage:
    """One motion ready to draw: its body model, keypoints (T, K, 3) at the output rate, the
    floor height, the floor disc's centre (3,) and radius, and the horizontal facing (3,)."""

    model: BodyModel
    keypoints: np.ndarray
    floor_y: float
    floor_centre: np.ndarray
    floor_radius: float
    facing: np.ndarray


def resample_points(points: np.ndarray, fps: float, out_fps: float, num_frames: int) -> np.ndarray:
    """(T, K, 3) points at `fps` -> (num_frames, K, 3) at `out_fps` by linear interpolation
    in time; frames past the end repeat the last frame."""
    t = np.arange(num_frames) * (fps / out_fps)
    t = np.minimum(t, points.shape[0] - 1)
    i0 = np.floor(t).astype(np.int64)
    i1 = np.minimum(i0 + 1, points.shape[0] - 1)
    w = (t - i0)[:, None, None]
    return (1.0 - w) * points[i0] + w * points[i1]


def make_stage(model: BodyModel, keypoints: np.ndarray, facing: np.ndarray) -> Stage:
    """The floor just below the lowest point the body reaches (a legless figure hovers HOVER
    shoulder widths above it, unsupported), a disc around the root's average floor position
    wide enough for the whole take."""
    ends = keypoints[:, model.capsules]  # (T, C, 2, 3)
    floor_y = float((ends[..., 1] - model.radii[:, None]).min()) - (0.0 if model.has_legs else HOVER * model.scale)
    root_xz = keypoints[:, 0, [0, 2]]
    centre_xz = root_xz.mean(0)
    reach = np.linalg.norm(keypoints[..., [0, 2]] - centre_xz, axis=-1).max()
    radius = float(max(1.5 * model.scale, reach + 0.25 * model.scale))
    centre = np.array([centre_xz[0], floor_y, centre_xz[1]])
    return Stage(model, keypoints, floor_y, centre, radius, facing)


def _keypoint_radii(model: BodyModel) -> np.ndarray:
    """(K,) radius of the thickest capsule at each keypoint (0 where none)."""
    radii = np.zeros(model.num_keypoints)
    np.maximum.at(radii, model.capsules[:, 0], model.radii)
    np.maximum.at(radii, model.capsules[:, 1], model.radii)
    return radii


def share_floor(stages: list[Stage]) -> list[Stage]:
    """The stages with one floor radius (the largest), so that every panel draws the same
    disc; the cameras (`frame_cameras`) then frame it alike."""
    radius = max(s.floor_radius for s in stages)
    return [replace(s, floor_radius=radius) for s in stages]


def _framing_points(stage: Stage, basis: np.ndarray) -> np.ndarray:
    """Points (N, 3) that must stay in view: every keypoint of the take and its shadow on the
    floor, grown by its capsules' radius across the view, and the floor disc's rim."""
    pad = _keypoint_radii(stage.model)
    floor = stage.keypoints.copy()
    floor[..., 1] = stage.floor_y
    points = np.concatenate([stage.keypoints, floor], axis=1)  # (T, 2K, 3)
    pad = np.concatenate([pad, pad])[:, None, None] * np.concatenate([basis[:2], -basis[:2]])  # (2K, 4, 3)
    angle = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    rim = stage.floor_centre + stage.floor_radius * np.stack([np.cos(angle), 0 * angle, np.sin(angle)], axis=-1)
    return np.concatenate([(points[:, :, None] + pad).reshape(-1, 3), rim])


def _fits(stages: list[Stage], view: str, size: tuple[int, int], top_band: float, margin: float):
    """(focal, [(basis, target, distance that frames the stage)]) of each stage for `view`.
    Every camera looks at its floor disc's centre raised by the same height (half the
    tallest stage's extent above its floor), so equal discs are framed alike."""
    width, height = size
    usable = height - top_band
    focal = focal_length(usable)
    half = (0.5 * width * (1 - margin), 0.5 * usable * (1 - margin))
    bases = [view_basis(view, stage.facing) for stage in stages]
    points = [_framing_points(stage, basis) for stage, basis in zip(stages, bases)]
    lift = max(0.5 * (p[:, 1].max() - s.floor_y) for p, s in zip(points, stages))
    framed = []
    for stage, basis, p in zip(stages, bases, points):
        target = stage.floor_centre + np.array([0.0, lift, 0.0])
        framed.append((basis, target, fit_distance(basis, p - target, focal, half)))
    return focal, framed


def framing_distance(
    stages: list[Stage], view: str, size: tuple[int, int], top_band: float = 0.0, margin: float = 0.04
) -> float:
    """The camera distance (world units) at which every stage fits its panel: give it to
    `frame_cameras(min_distance=)` to draw separate videos at one scale."""
    return max(d for _, _, d in _fits(stages, view, size, top_band, margin)[1])


def frame_cameras(
    stages: list[Stage],
    view: str,
    size: tuple[int, int],
    top_band: float,
    margin: float = 0.04,
    min_distance: float = 0.0,
) -> list[Camera]:
    """One camera per stage for `view`, all at the same distance from their take's centre so
    the characters are drawn at the same scale (at least `min_distance` away); the top
    `top_band` pixels stay free (labels)."""
    focal, framed = _fits(stages, view, size, top_band, margin)
    distance = max([min_distance] + [d for _, _, d in framed])
    principal = (0.5 * size[0], 0.5 * (size[1] - top_band))
    return [look_at(c, b, distance, focal, principal) for b, c, _ in framed]


def _points_to_width(radius_world: np.ndarray, depth: np.ndarray, focal: float, dpi: float) -> np.ndarray:
    """Diameter in points of a sphere of `radius_world` at `depth`."""
    return 2.0 * radius_world * focal / depth * 72.0 / dpi


def _segments(uv: np.ndarray) -> np.ndarray:
    """(T, C, 2, 2) pixel end points with a tiny length for spheres."""
    seg = uv.copy()
    same = np.all(np.abs(seg[..., 1, :] - seg[..., 0, :]) < SPHERE_STUB, axis=-1)
    seg[..., 1, 0] += np.where(same, SPHERE_STUB, 0.0)
    return seg


def body_layers(stage: Stage, camera: Camera, dpi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segments (T, N, 2, 2), widths (T, N) and colours (T, N, 4) of the body, far to near;
    outlined capsules get a slightly wider, darker copy drawn before the fills of their group."""
    model = stage.model
    ends = stage.keypoints[:, model.capsules]  # (T, C, 2, 3)
    uv, depth = camera.project(ends)
    mid_depth = depth.mean(-1)  # (T, C)
    fill_w = _points_to_width(model.radii, mid_depth, camera.focal, dpi)
    target_depth = camera.project(stage.keypoints[:, 0])[1][:, None]  # the root's depth
    fade = np.clip((mid_depth - target_depth) / (4.0 * model.scale), 0.0, 1.0)[..., None] * DEPTH_FADE
    fill_rgb = (1 - fade) * model.colours + fade * np.asarray(BACKGROUND)
    outline_rgb = OUTLINE_DARKEN * fill_rgb

    key = mid_depth - model.radii - model.depth_bias  # nearest point of each capsule, roughly
    members = model.groups[:, None] == np.unique(model.groups)[None, :]  # (C, G)
    group_key = (key @ members / members.sum(0))[:, np.argmax(members, axis=1)]  # (T, C)
    seg = _segments(uv)
    outlined = np.flatnonzero(model.outlined)
    outline_w = fill_w[:, outlined] + 2.0 * OUTLINE_PX * 72.0 / dpi
    # Far groups first; in a group, all outlines before all fills, far capsules first.
    own = np.concatenate([key[:, outlined], key], axis=1)
    group = np.concatenate([group_key[:, outlined], group_key], axis=1)
    phase = np.broadcast_to(np.r_[np.zeros(len(outlined)), np.ones(len(model.radii))], own.shape)
    order = np.lexsort((-own, phase, -group), axis=1)
    all_seg = np.concatenate([seg[:, outlined], seg], axis=1)
    all_w = np.concatenate([outline_w, fill_w], axis=1)
    all_rgb = np.concatenate([outline_rgb[:, outlined], fill_rgb], axis=1)
    segments = np.take_along_axis(all_seg, order[..., None, None], axis=1)
    widths = np.take_along_axis(all_w, order, axis=1)
    rgb = np.take_along_axis(all_rgb, order[..., None], axis=1)
    colours = np.concatenate([rgb, np.ones(rgb.shape[:-1] + (1,))], axis=-1)
    return segments, widths, colours


def shadow_layers(stage: Stage, camera: Camera, dpi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shadowed capsules dropped straight onto the floor, as a soft edge under a core:
    segments (T, 2S, 2, 2), widths (T, 2S), colours (2S, 4)."""
    model = stage.model
    idx = np.flatnonzero(model.shadowed)
    ends = stage.keypoints[:, model.capsules[idx]].copy()
    height = ends[..., 1].mean(-1) - stage.floor_y  # (T, S): higher parts cast smaller shadows
    ends[..., 1] = stage.floor_y
    uv, depth = camera.project(ends)
    shrink = np.clip(1.0 - 0.35 * height / (4.0 * model.scale), 0.5, 1.0)
    core = _points_to_width(model.radii[idx] * shrink, depth.mean(-1), camera.focal, dpi)
    seg = _segments(uv)
    segments = np.concatenate([seg, seg], axis=1)
    widths = np.concatenate([1.5 * core, core], axis=1)
    colours = np.array([SHADOW[0]] * len(idx) + [SHADOW[1]] * len(idx)).reshape(-1, 3)
    return segments, widths, np.concatenate([colours, np.ones((len(colours), 1))], axis=1)


def floor_layers(stage: Stage, camera: Camera, lines_per_side: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Floor disc polygon (96, 2) and grid chords (G, 2, 2) in pixels."""
    angle = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    r, c = stage.floor_radius, stage.floor_centre
    circle = c + r * np.stack([np.cos(angle), np.zeros_like(angle), np.sin(angle)], axis=-1)
    polygon, _ = camera.project(circle)
    offsets = r * np.arange(-lines_per_side + 1, lines_per_side) / lines_per_side
    half = np.sqrt(r**2 - offsets**2)
    zeros = np.zeros_like(offsets)
    along_x = np.stack([np.stack([-half, zeros, offsets], -1), np.stack([half, zeros, offsets], -1)], axis=1)
    along_z = along_x[..., [2, 1, 0]]
    chords, _ = camera.project(c + np.concatenate([along_x, along_z]))
    return polygon, chords


def panel_layers(stage: Stage, camera: Camera, dpi: float) -> Layers:
    """Everything one panel draws."""
    body = body_layers(stage, camera, dpi)
    shadow = shadow_layers(stage, camera, dpi)
    floor = floor_layers(stage, camera)
    return Layers(*body, *shadow, *floor)
