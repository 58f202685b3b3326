"""render/: MP4 videos (checked with the bundled ffmpeg), the drawn figure, and the PNG figures."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
import soundfile
from conftest import ZEGGS_067, ZEGGS_9J
from media import probe

from moglow.errors import AudioError, ConfigError, WriteError
from moglow.motion.bvh import read_bvh, write_bvh
from moglow.motion.kinematics import forward_kinematics
from moglow.motion.rotations import euler_to_quat, quat_multiply, quat_rotate
from moglow.motion.skeleton import Motion
from moglow.render import render_files, render_video
from moglow.render.body import COLOURS, body_keypoints, body_model, facing
from moglow.render.camera import view_basis
from moglow.render.encode import VideoEncoder
from moglow.render.figures import control_figure, kinematics_figure, snapshot_figure
from moglow.render.scene import make_stage, resample_points

SIZE = (96, 128)  # small panels keep the tests fast


@pytest.fixture(scope="module")
def take_9j(data_dir) -> Motion:
    """2 s of zeggs-9j at 60 fps."""
    return read_bvh(ZEGGS_9J / "001_Neutral_0_x_1_0.bvh").slice(0, 120)


@pytest.fixture(scope="module")
def take_067(data_dir) -> Motion:
    """1 s of zeggs-067 at 30 fps."""
    return read_bvh(ZEGGS_067 / "067_Speech_2_x_1_0.bvh").slice(300, 330)


def write_wav(path: Path, seconds: float, rate: int = 16000) -> Path:
    t = np.arange(round(seconds * rate)) / rate
    soundfile.write(path, (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), rate, subtype="PCM_16")
    return path


@pytest.mark.parametrize("wav_seconds", [2.3, 1.2])  # audio longer (trimmed) and shorter (padded)
def test_video_has_h264_and_aac_of_the_motion_duration(take_9j, tmp_path, wav_seconds):
    wav = write_wav(tmp_path / "speech.wav", wav_seconds)
    out = render_video([take_9j], tmp_path / "clip.mp4", wav=wav, size=SIZE, fps=20, progress=False)
    facts = probe(out)
    assert facts["video"] == "h264" and facts["pix_fmt"] == "yuv420p" and facts["audio"] == "aac"
    assert facts["size"] == SIZE
    assert facts["frames"] == 40  # 2 s at 20 fps
    assert abs(facts["audio_seconds"] - 2.0) <= 1 / 20
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4", "speech.wav"]  # no temp files left


def test_video_at_the_motion_rate_by_default(take_067, tmp_path):
    facts = probe(render_video([take_067], tmp_path / "clip.mp4", size=SIZE, progress=False))
    assert facts["frames"] == 30 and facts["audio"] is None


def test_compare_mode_lays_motions_and_views_out_in_a_grid(take_9j, take_067, tmp_path):
    out = render_video(
        [take_9j, take_067],
        tmp_path / "compare.mp4",
        labels=["sample", "ground truth"],
        views=("front", "three-quarter"),
        size=SIZE,
        fps=20,
        progress=False,
    )
    facts = probe(out)
    assert facts["size"] == (2 * SIZE[0], 2 * SIZE[1])
    assert facts["frames"] == 40  # the longer motion; the 1 s one holds its last frame


def test_render_files_reads_bvh_and_labels_by_file_name(take_9j, take_067, tmp_path):
    write_bvh(take_9j, tmp_path / "a.bvh")
    write_bvh(take_067, tmp_path / "b.bvh")
    wav = write_wav(tmp_path / "speech.wav", 2.0)
    out = render_files(
        [tmp_path / "a.bvh", tmp_path / "b.bvh"], tmp_path / "out" / "clip.mp4", wav=wav, size=SIZE, fps=20
    )
    facts = probe(out)
    assert facts["size"] == (2 * SIZE[0], SIZE[1]) and facts["audio"] == "aac"


def test_resample_points_interpolates_and_holds_the_last_frame():
    points = np.arange(4.0)[:, None, None] * np.ones((4, 2, 3))  # value = frame index
    out = resample_points(points, fps=30.0, out_fps=20.0, num_frames=5)
    np.testing.assert_allclose(out[:, 0, 0], [0.0, 1.5, 3.0, 3.0, 3.0])


def yawed(motion: Motion, degrees: float) -> Motion:
    """The motion turned about the vertical axis through the origin."""
    q = euler_to_quat(np.array([0.0, degrees, 0.0]), "XYZ")
    rotations, positions = motion.rotations.copy(), motion.positions.copy()
    rotations[:, 0] = quat_multiply(q, rotations[:, 0])
    positions[:, 0] = quat_rotate(q, positions[:, 0])
    return Motion(motion.skeleton, motion.fps, rotations, positions)


@pytest.mark.parametrize("which", ["take_9j", "take_067"])
@pytest.mark.parametrize("yaw", [0.0, 100.0])
def test_the_front_view_sees_the_character_from_the_front(request, which, yaw):
    motion = yawed(request.getfixturevalue(which), yaw)
    model = body_model(motion.skeleton)
    keypoints = body_keypoints(model, motion)
    basis = view_basis("front", facing(model, motion))
    screen = keypoints @ basis.T  # (T, K, 3): right, up, depth
    names = motion.skeleton.names
    left, right = names.index("LeftHand"), names.index("RightHand")
    # Facing us: the character's left hand is on our right, its hands are nearer than its back.
    assert np.all(screen[:, left, 0] > screen[:, right, 0])
    head = motion.skeleton.num_joints  # the head centre keypoint
    arms = [names.index("LeftArm"), names.index("RightArm")]
    assert np.all(screen[:, head, 1] > screen[:, arms, 1].max(axis=1))  # head above the shoulders


def test_body_model_of_the_full_skeleton(take_067):
    model = body_model(take_067.skeleton)
    names = take_067.skeleton.names
    drawn = {int(j) for j in model.capsules.ravel()}
    assert names.index("RightForeArmEnd") not in drawn  # zero-length helper joints are skipped
    assert names.index("HeadEnd") not in drawn  # inside the head
    finger = model.capsules[:, 1] == names.index("RightHandIndex3")
    assert finger.sum() == 1 and model.radii[finger][0] < 0.05 * model.scale  # fingers are thin
    assert 20 < model.scale < 40  # shoulder width in cm


def test_the_head_of_a_skeleton_without_one_sits_above_the_spine(take_9j):
    model = body_model(take_9j.skeleton)
    assert "Head" not in take_9j.skeleton.names and model.head is not None
    keypoints = body_keypoints(model, take_9j)
    spine3 = take_9j.skeleton.names.index("Spine3")
    rise = keypoints[:, 9] - forward_kinematics(take_9j)[:, spine3]
    assert np.all(rise[:, 1] > 0.8 * model.scale)


def colour_columns(image: np.ndarray, rgb: tuple[float, float, float]) -> np.ndarray:
    """Column indices of the pixels within 0.03 of `rgb`."""
    near = np.all(np.abs(image[..., :3] - np.asarray(rgb)) < 0.03, axis=-1)
    return np.nonzero(near)[1]


def test_a_drawn_frame_shows_the_left_side_on_the_right(take_067, tmp_path):
    """The character faces the camera: its left limbs (teal) are drawn right of its right limbs
    (coral), and the snapshot figure has the requested pixel size."""
    out = snapshot_figure([take_067.slice(0, 1)], tmp_path / "frame.png", snapshots=1, alpha=1.0, panel_size=(200, 300))
    image = mpimg.imread(out)
    assert image.shape[:2] == (300, 200)
    left, right = colour_columns(image, COLOURS[1]), colour_columns(image, COLOURS[-1])
    assert left.size > 100 and right.size > 100
    assert np.median(left) > np.median(right)


def test_snapshot_figure_low_against_high(take_9j, tmp_path):
    out = snapshot_figure(
        [take_9j, yawed(take_9j, 30.0)], tmp_path / "snapshots.png", labels=["low", "high"], panel_size=(160, 200)
    )
    image = mpimg.imread(out)
    assert image.shape[:2] == (200, 320) and image[..., :3].std() > 0.05


def test_control_figure(tmp_path):
    rng = np.random.default_rng(0)
    levels = {f"{q}%": (np.full(50, v), v + 0.05 * rng.standard_normal((3, 50))) for q, v in [(15, 0.8), (85, 1.2)]}
    out = control_figure(levels, fps=20, out_path=tmp_path / "control.png", signal="height", unit="m", size=(600, 300))
    assert mpimg.imread(out).shape[:2] == (300, 600)
    with pytest.raises(ConfigError, match="'bad'"):
        control_figure({"bad": (np.zeros(50), np.zeros((3, 40)))}, 20, tmp_path / "x.png")


def test_kinematics_figure(take_9j, take_067, tmp_path):
    out = kinematics_figure(
        [forward_kinematics(take_9j)],
        [forward_kinematics(take_067)],
        fps=20,
        out_path=tmp_path / "kinematics.png",
        size=(500, 250),
    )
    assert mpimg.imread(out).shape[:2] == (250, 500)
    with pytest.raises(ConfigError, match="generated"):
        kinematics_figure([np.zeros((10, 3))], [np.zeros((10, 2, 3))], 20, tmp_path / "x.png")


def test_missing_or_unreadable_wav_is_an_audio_error_naming_the_file(take_9j, tmp_path):
    with pytest.raises(AudioError, match="nowhere.wav"):
        render_video([take_9j], tmp_path / "clip.mp4", wav=tmp_path / "nowhere.wav", progress=False)
    fake = tmp_path / "fake.wav"
    fake.write_text("not audio")
    with pytest.raises(AudioError, match="fake.wav"):
        render_video([take_9j], tmp_path / "clip.mp4", wav=fake, progress=False)


def test_bad_outputs_and_options_are_config_errors(take_9j, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ConfigError, match="clip.mp4"):
        render_video([take_9j], blocker / "clip.mp4", progress=False)  # its folder is a file
    with pytest.raises(ConfigError, match=r"clip\.avi"):
        render_video([take_9j], tmp_path / "clip.avi", progress=False)
    with pytest.raises(ConfigError, match=r"^`labels=a,b`: 2 labels for 1 motions") as info:
        render_video([take_9j], tmp_path / "clip.mp4", labels=["a", "b"], progress=False)
    from moglow.cli import error_message

    assert error_message(info.value).startswith("--labels a,b: 2 labels")
    with pytest.raises(ConfigError, match="top"):
        render_video([take_9j], tmp_path / "clip.mp4", views=("top",), progress=False)
    assert not (tmp_path / "clip.mp4").exists()


def test_an_interrupted_encode_leaves_no_file(tmp_path):
    out = tmp_path / "clip.mp4"
    with pytest.raises(KeyboardInterrupt), VideoEncoder(out, (32, 32), 20.0, 10) as encoder:
        encoder.write(bytes(32 * 32 * 4))
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_a_failed_encode_is_a_write_error_and_leaves_no_file(tmp_path):
    """ffmpeg stops with an error (its audio input is not a WAV): WriteError, nothing left behind."""
    out, audio = tmp_path / "clip.mp4", tmp_path / "speech.wav"
    audio.write_text("not a wav")
    with (
        pytest.raises(WriteError, match="clip.mp4: cannot be written"),
        VideoEncoder(out, (32, 32), 20.0, 2, audio) as encoder,
    ):
        for _ in range(2):
            encoder.write(bytes(32 * 32 * 4))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["speech.wav"]


def test_the_floor_is_under_the_feet(take_067):
    model = body_model(take_067.skeleton)
    stage = make_stage(model, body_keypoints(model, take_067), facing(model, take_067))
    toes = forward_kinematics(take_067)[:, take_067.skeleton.names.index("RightToeBase"), 1]
    assert 0 < toes.min() - stage.floor_y < 0.2 * model.scale


def test_outputs_get_ordinary_file_permissions(take_9j, tmp_path):
    """Atomic writes go through a private temp file; the result must not stay private (0600)."""
    umask = os.umask(0o022)
    try:
        clip = render_video([take_9j], tmp_path / "clip.mp4", size=SIZE, fps=20, progress=False)
        figure = snapshot_figure([take_9j], tmp_path / "fig.png", labels=["a"])
    finally:
        os.umask(umask)
    assert (clip.stat().st_mode & 0o777) == 0o644 and (figure.stat().st_mode & 0o777) == 0o644


def test_mismatched_lengths_warn_and_same_named_takes_get_their_folders(take_9j, tmp_path, monkeypatch):
    import warnings

    import moglow.render.video as video

    with pytest.warns(UserWarning, match=r"speech.wav: the speech lasts 4.0 s but the video 2.0 s"):
        render_video(
            [take_9j],
            tmp_path / "a.mp4",
            wav=write_wav(tmp_path / "speech.wav", 4.0),
            size=SIZE,
            fps=20,
            progress=False,
        )
    with pytest.warns(UserWarning, match=r"the motions last 0.5 to 2.0 s"):
        render_video([take_9j, take_9j.slice(0, 30)], tmp_path / "b.mp4", size=SIZE, fps=20, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render_video(
            [take_9j], tmp_path / "c.mp4", wav=write_wav(tmp_path / "near.wav", 2.3), size=SIZE, fps=20, progress=False
        )
    for folder in ("low", "high"):
        (tmp_path / folder).mkdir()
        write_bvh(take_9j, tmp_path / folder / "sample_000.bvh")
    seen = {}
    monkeypatch.setattr(video, "render_video", lambda motions, out, **kw: seen.update(kw))
    render_files([tmp_path / "low" / "sample_000.bvh", tmp_path / "high" / "sample_000.bvh"], tmp_path / "d.mp4")
    assert seen["labels"] == ["low/sample_000", "high/sample_000"]


def upper_body(motion: Motion) -> Motion:
    from moglow.motion.convert import subset_motion
    from moglow.motion.joints import select_joints

    return subset_motion(motion, select_joints(motion.skeleton, "upper-body"))


def test_every_panel_frames_the_same_whole_floor(take_9j, take_067):
    from moglow.render.scene import frame_cameras, panel_layers, share_floor

    takes = [upper_body(take_067), take_067, take_9j]
    stages = []
    for take in takes:
        model = body_model(take.skeleton)
        stages.append(make_stage(model, body_keypoints(model, take), facing(model, take)))
    assert len({s.floor_radius for s in stages}) > 1  # each take's own disc differs
    stages = share_floor(stages)
    size = (320, 400)
    cameras = frame_cameras(stages, "front", size, top_band=40)
    floors = [panel_layers(stage, camera, 100.0).floor_polygon for stage, camera in zip(stages, cameras)]
    for floor in floors:
        box = np.r_[floor.min(0), floor.max(0)]  # the same disc, framed alike (vertices turn with the facing)
        np.testing.assert_allclose(box, np.r_[floors[0].min(0), floors[0].max(0)], atol=0.5)
        assert (floor > 0).all() and (floor[:, 0] < size[0]).all() and (floor[:, 1] < size[1] - 40).all()
    for stage, camera in zip(stages, cameras):  # the body and its shadow stay in the panel too
        uv, _ = camera.project(stage.keypoints)
        assert (uv > 0).all() and (uv[..., 0] < size[0]).all() and (uv[..., 1] < size[1] - 40).all()


def test_a_legless_figure_hovers_with_only_its_trunk_shadow(take_067):
    from moglow.render.scene import HOVER

    take = upper_body(take_067)
    model = body_model(take.skeleton)
    assert not model.has_legs and body_model(take_067.skeleton).has_legs
    stage = make_stage(model, body_keypoints(model, take), facing(model, take))
    lowest = (stage.keypoints[:, model.capsules][..., 1] - model.radii[:, None]).min()
    assert lowest - stage.floor_y == pytest.approx(HOVER * model.scale)  # nothing stands on the floor
    shadowed = {model.skeleton.names[j] for j in model.capsules[model.shadowed].ravel() if j < take.skeleton.num_joints}
    assert not any("Arm" in n or "Hand" in n for n in shadowed - {"LeftArm", "RightArm"})  # no arm shadows
