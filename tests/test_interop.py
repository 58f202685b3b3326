"""What other readers make of the BVH moglow writes (issue 16, interoperability): root OFFSETs,
continuous Euler channels, joint names with whitespace, units and up axis for Blender users,
hierarchies of any depth. three.js itself reads our files in test_threejs.py."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
from bvh_checks import assert_channels_follow_rotations, channel_steps
from conftest import FIXTURES, ROOT, ZEGGS_067, ZEGGS_9J
from synthetic_motion import near_gimbal_lock_motion, random_motion, symmetric_skeleton, turned_z_up

from moglow.errors import BVHError
from moglow.motion import bvh
from moglow.motion.bvh import format_bvh, parse_bvh, read_bvh, write_bvh, written_joint_names
from moglow.motion.convert import convert_bvh
from moglow.motion.describe import describe_motion, guess_units
from moglow.motion.kinematics import forward_kinematics
from moglow.motion.rotations import euler_to_quat, middle_angle_extent, quat_to_euler
from moglow.motion.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton

ZEGGS_TAKE = ZEGGS_067 / "067_Speech_2_x_1_0.bvh"


def frame_rows(text: str) -> np.ndarray:
    """(T, C) channel values of BVH text, read without our parser."""
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Frame Time"))
    return np.loadtxt(lines[at + 1 :], ndmin=2)


def rotation_columns(motion: Motion) -> np.ndarray:
    """(C,) bool: which frame-row columns are rotation channels."""
    return np.array([c in ROTATION_CHANNELS for channels in motion.skeleton.channels for c in channels])


def big_steps(text: str) -> int:
    """Rotation channel values that change by more than 90 degrees from one frame to the next."""
    values = frame_rows(text)[:, rotation_columns(parse_bvh(text))]
    return int((np.abs(np.diff(values, axis=0)) > 90.0).sum())


def additive_positions(motion: Motion) -> np.ndarray:
    """World joint positions (T, J, 3) read as three.js's BVHLoader reads position channels:
    OFFSET + channel values (moglow, like Blender, replaces the OFFSET with them)."""
    moved = np.array([[f"{a}position" in c for a in "XYZ"] for c in motion.skeleton.channels])
    local = motion.positions + np.where(moved, motion.skeleton.offsets, 0.0)
    return forward_kinematics(Motion(motion.skeleton, motion.fps, motion.rotations, local))


def test_position_channel_joints_are_written_with_offset_zero_so_adding_readers_agree(data_dir, tmp_path):
    source = read_bvh(ZEGGS_TAKE)
    assert source.skeleton.offsets[0, 1] == pytest.approx(87.035881)  # ZEGGS: rest hip height
    assert np.abs(additive_positions(source) - forward_kinematics(source))[..., 1].max() > 80  # floats
    out = tmp_path / "converted.bvh"
    convert_bvh(ZEGGS_TAKE, out, fps=20)
    text = out.read_text()
    assert text.splitlines()[3].split() == ["OFFSET", "0.0", "0.0", "0.0"]  # ROOT Hips, its OFFSET line
    written = read_bvh(out)
    np.testing.assert_allclose(additive_positions(written), forward_kinematics(written), atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(written)[0], forward_kinematics(source.slice(0, 1))[0], atol=1e-4)
    # Joints without position channels keep their OFFSET; a joint with only some position
    # channels gets 0 on those axes only.
    np.testing.assert_array_equal(written.skeleton.offsets[1:], source.skeleton.offsets[1:])
    skeleton = Skeleton(
        ["Base", "Slider"],
        [-1, 0],
        [[0, 90, 0], [15, 4, -3]],
        [POSITION_CHANNELS + ("Zrotation", "Yrotation", "Xrotation"), ("Yposition", "Xrotation")],
    )
    motion = random_motion(skeleton, 10, 30.0, seed=1)
    back = parse_bvh(format_bvh(motion), "x")
    np.testing.assert_array_equal(back.skeleton.offsets, [[0, 0, 0], [15, 0, -3]])
    np.testing.assert_allclose(back.positions, motion.positions, atol=1e-6)
    np.testing.assert_allclose(additive_positions(back), forward_kinematics(motion), atol=1e-5)


def test_converted_zeggs_take_has_no_euler_flips(data_dir, tmp_path):
    source_text = ZEGGS_TAKE.read_text()
    assert big_steps(source_text) == 6  # the file as published
    out = tmp_path / "converted.bvh"
    convert_bvh(ZEGGS_TAKE, out)  # 334 steps over 90 degrees before the channels were made continuous
    text = out.read_text()
    assert big_steps(text) <= 6
    values = frame_rows(text)[:, rotation_columns(parse_bvh(text))]
    assert np.abs(values).max() < 360.0  # reached 2711 degrees
    np.testing.assert_allclose(forward_kinematics(read_bvh(out)), forward_kinematics(read_bvh(ZEGGS_TAKE)), atol=1e-3)


def test_generated_takes_with_middle_angles_past_90_have_no_flips():
    motion = random_motion(symmetric_skeleton(), 600, 60.0, seed=2, degrees=140.0)
    text = format_bvh(motion, safe_degrees=90.0)  # in its own orders (ZYX), not the safest
    values = frame_rows(text)[:, rotation_columns(motion)]
    triples = values.reshape(len(values), -1, 3)  # every joint has ZYX rotation channels
    canonical = quat_to_euler(euler_to_quat(triples, "ZYX"), "ZYX")  # each frame on its own
    assert (np.abs(np.diff(canonical, axis=0)) > 90).sum() > 20
    assert (np.abs(triples[..., 1]) > 90).any()  # middle angles do pass 90 degrees
    assert big_steps(text) == 0
    np.testing.assert_allclose(forward_kinematics(parse_bvh(text, "x")), forward_kinematics(motion), atol=1e-4)


def orders(motion: Motion) -> list[str]:
    return [motion.skeleton.rotation_order(j) for j in range(motion.skeleton.num_joints)]


def test_joints_near_gimbal_lock_are_written_in_the_order_farthest_from_it():
    motion = near_gimbal_lock_motion()
    forearms = [motion.skeleton.index(n) for n in ("LeftForeArm", "RightForeArm")]
    assert (middle_angle_extent(motion.rotations[:, forearms], ("ZYX",)) > 84).all()  # near the lock
    # In its own orders (ZYX everywhere) the take's channels step far where little turns, and wind up.
    as_read = bvh.format_bvh(motion, safe_degrees=90.0)
    assert orders(parse_bvh(as_read)) == orders(motion)
    with pytest.raises(AssertionError, match="channel steps over 90 degrees"):
        assert_channels_follow_rotations(as_read)
    steps, turns = channel_steps(as_read)
    assert (steps[:, forearms] > 4 * turns[:, forearms] + 20).sum() >= 5  # spinning about the lock
    text = bvh.format_bvh(motion)
    assert_channels_follow_rotations(text)
    steps, turns = channel_steps(text)
    assert (steps[:, forearms] <= 2 * turns[:, forearms] + 1e-3).all()  # 1 / cos(60 degrees) at most
    back = parse_bvh(text, "x")
    written = orders(back)
    assert written[forearms[0]] not in ("ZYX", "XYZ") and written[forearms[1]] not in ("ZYX", "XYZ")  # not Y middle
    assert written[motion.skeleton.index("Hips")][1] != "Y"  # its yaw is not the middle angle
    assert written[motion.skeleton.index("Spine")] == "ZYX"  # within 35 degrees: kept
    assert (middle_angle_extent(back.rotations[:, forearms], tuple(written[j] for j in forearms)).diagonal() < 40).all()
    np.testing.assert_allclose(forward_kinematics(back), forward_kinematics(motion), atol=1e-4)
    # Bounded: every channel's range is centred within [-180, 180] (continuous, so the hips'
    # yaw, turning past 360 degrees, goes beyond 180 on one side only).
    values = frame_rows(text)[:, rotation_columns(back)]
    assert (np.abs(values.max(axis=0) + values.min(axis=0)) / 2 <= 180).all()
    assert np.abs(values[:, 3:]).max() < 270  # below the hips
    # Written again, the file keeps its orders and values.
    again = bvh.format_bvh(back)
    assert orders(parse_bvh(again)) == written
    np.testing.assert_allclose(frame_rows(again), frame_rows(text), atol=2e-6)


def blender_positions(path, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Blender 3.4's BVH import of `path` (tools/blender/blender_positions.py, every frame and
    the half after it): (frames (N,), world positions (N, J, 3)) in the file's units."""
    import json
    import shutil

    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("Blender is not installed (apt-get install blender)")
    out = path.with_suffix(f".{mode}.json")
    script = ROOT / "tools" / "blender" / "blender_positions.py"
    command = [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(script)]
    r = subprocess.run([*command, "--", str(path), str(out), "1", mode], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    seen = json.loads(out.read_text())
    assert seen["names"] == read_bvh(path).skeleton.names
    return np.array(seen["frames"]), np.array(seen["positions"])


def test_blender_reads_mixed_per_joint_orders_where_our_fk_puts_them(tmp_path):
    motion = near_gimbal_lock_motion(frames=120)
    path = tmp_path / "mixed.bvh"
    write_bvh(motion, path)
    written = orders(read_bvh(path))
    assert written[0] != "ZYX" and written[motion.skeleton.index("LeftForeArm")] != "ZYX" and "ZYX" in written
    ours = forward_kinematics(motion)
    for mode in ("armature", "object"):  # object: Blender keys the file's Euler channels as they are
        frames, seen = blender_positions(path, mode)
        on = frames == np.floor(frames)
        error = np.linalg.norm(seen[on] - ours[frames[on].astype(int)], axis=-1).max()
        assert error < 3e-4, f"{mode}: Blender differs from our FK by {error:.1e}"


def test_takes_away_from_gimbal_lock_keep_their_orders(data_dir):
    for path in (ZEGGS_9J / "003_Neutral_2_x_1_0.bvh", FIXTURES / "zeggs_pose_0.bvh"):
        take = read_bvh(path)
        assert orders(parse_bvh(bvh.format_bvh(take))) == orders(take)
    converted = parse_bvh(bvh.format_bvh(read_bvh(ZEGGS_TAKE)))
    switched = {
        n for n, a, b in zip(converted.skeleton.names, orders(converted), orders(read_bvh(ZEGGS_TAKE))) if a != b
    }
    assert {"LeftForeArm", "RightForeArm"} <= switched and "Spine" not in switched


def named(names: list[str]) -> Motion:
    skeleton = Skeleton(
        names,
        [-1, 0, 0, 0],
        [[0, 90, 0], [10, 0, 0], [-10, 0, 0], [0, 20, 0]],
        [POSITION_CHANNELS + ("Zrotation", "Yrotation", "Xrotation")] + [("Zrotation", "Yrotation", "Xrotation")] * 3,
    )
    return random_motion(skeleton, 5, 30.0, seed=3)


def test_joint_names_with_whitespace_are_written_with_underscores_and_warn_once():
    motion = named(["My Hips", "Left Arm", "Left  Leg", "Left_Arm"])
    assert written_joint_names(motion.skeleton.names) == ["My_Hips", "Left_Arm_2", "Left_Leg", "Left_Arm"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        text = format_bvh(motion)
        format_bvh(motion)  # the same renaming again: no second warning
    assert len(caught) == 1
    assert "'Left Arm' -> 'Left_Arm_2'" in str(caught[0].message) and "three.js" in str(caught[0].message)
    assert "ROOT My_Hips\n" in text and "JOINT Left_Leg\n" in text
    back = parse_bvh(text, "x")
    assert back.skeleton.names == ["My_Hips", "Left_Arm_2", "Left_Leg", "Left_Arm"]
    # What three.js keeps of a name: the first word. Every written name survives whole.
    assert [line.split()[1] for line in text.splitlines() if line.split()[:1] in (["ROOT"], ["JOINT"])] == (
        back.skeleton.names
    )
    np.testing.assert_allclose(forward_kinematics(back), forward_kinematics(motion), atol=1e-5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        format_bvh(named(["Hips", "LeftArm", "RightArm", "Head"]))  # nothing to rename, no warning


def test_a_reference_root_with_a_space_matches_the_written_name(data_dir, tmp_path):
    from moglow.errors import ConfigError
    from moglow.motion.pipeline import MotionPipeline, PipelineConfig
    from moglow.synthesis.root_path import read_root_bvh

    take = read_bvh(ZEGGS_9J / "001_Neutral_0_x_1_0.bvh").slice(0, 200)
    take.skeleton.names[0] = "My Hips"
    pipeline = MotionPipeline(PipelineConfig(fps=20.0, root="deltas"), take.skeleton)
    with pytest.warns(UserWarning, match="'My Hips' -> 'My_Hips'"):
        write_bvh(take, tmp_path / "written.bvh")
    assert read_root_bvh(tmp_path / "written.bvh", pipeline).num_frames > 60
    other = Skeleton.from_dict({**take.skeleton.to_dict(), "names": ["Root"] + take.skeleton.names[1:]})
    write_bvh(Motion(other, take.fps, take.rotations, take.positions), tmp_path / "other.bvh")
    with pytest.raises(ConfigError, match="its root joint is 'Root', the model's 'My Hips'"):
        read_root_bvh(tmp_path / "other.bvh", pipeline)


def test_inspect_measures_units_along_the_up_axis_and_says_how_to_import_in_blender(data_dir):
    take = read_bvh(ZEGGS_9J / "001_Neutral_0_x_1_0.bvh").slice(0, 600)
    y_up = describe_motion(take, "y.bvh")
    assert "units along +Y)" in y_up and "units:    cm" in y_up
    assert "blender:  import with Scale 0.01 (cm to metres), Forward -Z, Up Y" in y_up
    z_up = turned_z_up(take)  # as Blender's own BVH export writes: Z up
    world = forward_kinematics(z_up)
    assert guess_units(z_up.skeleton, world).startswith("inches")  # measured along Y: wrong
    text = describe_motion(z_up, "z.bvh")
    assert "units:    cm (measured height" in text and "units along +Z)" in text
    assert "Forward Y, Up Z" in text
    assert "rotate it -90 degrees about X, Object > Apply > Rotation" in text
    in_metres = Motion(take.skeleton, take.fps, take.rotations, take.positions / 100.0)
    assert "Scale 1 (m to metres)" in describe_motion(in_metres, "m.bvh")


def chain(depth: int) -> str:
    """BVH text of a chain of `depth` joints, each 1 unit above its parent: frame 0 straight,
    frame 1 bent by 1 degree about X at every joint."""
    opening = "".join(
        f"JOINT J{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Yrotation Xrotation\n" for i in range(1, depth)
    )
    frames = [" ".join(["0 0 0 0 0 0"] + [f"0 0 {bend}"] * (depth - 1)) for bend in (0, 1)]
    return (
        "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
        + opening
        + "End Site\n{\nOFFSET 0 1 0\n}\n"
        + "}\n" * depth
        + "MOTION\nFrames: 2\nFrame Time: 0.05\n"
        + "\n".join(frames)
        + "\n"
    )


def test_a_hierarchy_thousands_of_levels_deep_parses_writes_and_inspects(tmp_path):
    motion = parse_bvh(chain(3000), "deep.bvh")
    assert motion.skeleton.num_joints == 3000
    np.testing.assert_array_equal(motion.skeleton.parents, np.arange(3000) - 1)
    world = forward_kinematics(motion)
    np.testing.assert_allclose(world[0, -1], [0, 2999, 0], atol=1e-9)
    assert world[1, -1, 2] != 0  # bent
    path = tmp_path / "deep.bvh"
    path.write_text(chain(1000))
    r = subprocess.run([sys.executable, "-m", "moglow.cli", "inspect", path], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "1000, 3003 channels, 1 End Sites" in r.stdout and "Traceback" not in r.stderr
    out = tmp_path / "again.bvh"
    r = subprocess.run([sys.executable, "-m", "moglow.cli", "convert", path, out], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(forward_kinematics(read_bvh(out)), forward_kinematics(read_bvh(path)), atol=1e-3)
    broken = chain(2000).replace("}\n" * 2000, "}\n" * 1999)
    with pytest.raises(BVHError, match=r"deep.bvh: line \d+: missing '}' closing joint 'J0'"):
        parse_bvh(broken, "deep.bvh")


def test_bvh_fixtures_keep_their_values_when_written(data_dir, tmp_path):
    # The BEAT fixture: XYZ order at 120 fps, root OFFSET not zero.
    path = FIXTURES / "beat_10_kieks_0_96_96_1.bvh"
    source = read_bvh(path)
    out = tmp_path / "beat.bvh"
    write_bvh(source, out)
    back = read_bvh(out)
    assert back.fps == 120.0 and back.skeleton.rotation_order(1) == "XYZ"
    np.testing.assert_allclose(forward_kinematics(back), forward_kinematics(source), atol=1e-4)
    np.testing.assert_allclose(additive_positions(back), forward_kinematics(source), atol=1e-4)
