"""BVH reading and writing: every sample file round trips; layouts, conventions and errors."""

import re

import numpy as np
import pytest
from conftest import FIXTURES, ZEGGS_067, ZEGGS_9J, all_bvh_files
from scipy.spatial.transform import Rotation
from synthetic_motion import turned_z_up

from moglow.errors import BVHError
from moglow.motion.bvh import format_bvh, parse_bvh, read_bvh, safest_orders, with_rotation_orders, write_bvh
from moglow.motion.describe import describe_motion, guess_units
from moglow.motion.kinematics import forward_kinematics
from moglow.motion.rotations import euler_to_quat, quat_to_matrix
from moglow.motion.skeleton import Motion, Skeleton

VALID = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 90 0 0 0 0 1 2 3
0 91 0 0 0 0 4 5 6
0 92 0 0 0 0 7 8 9
"""
# Line numbers in VALID: 6 JOINT Chest, 7 {, 9 CHANNELS, 14-15 closing braces, 16 MOTION,
# 17 Frames, 18 Frame Time, 19-21 frame rows.

# Mixed channel orders, position channels on a non-root joint (Y only), 1 and 2 rotation
# channels, a joint without channels, tabs, CRLF, scientific notation.
MIXED = (
    "HIERARCHY\r\nROOT Base\r\n{\r\n\tOFFSET 0 90 0\r\n"
    "\tCHANNELS 6 Zrotation Xposition Yrotation Yposition Xrotation Zposition\r\n"
    "\tJOINT Arm\r\n\t{\r\n\t\tOFFSET 1.5e1 0 0\r\n\t\tCHANNELS 3 Yposition Xrotation Zrotation\r\n"
    "\t\tJOINT Hand\r\n\t\t{\r\n\t\t\tOFFSET 10 0 0\r\n\t\t\tCHANNELS 1 Yrotation\r\n"
    "\t\t\tEnd Site\r\n\t\t\t{\r\n\t\t\t\tOFFSET 5 0 0\r\n\t\t\t}\r\n\t\t}\r\n\t}\r\n"
    "\tJOINT Tail\r\n\t{\r\n\t\tOFFSET 0 -10 0\r\n\t\tCHANNELS 0\r\n"
    "\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 -3 0\r\n\t\t}\r\n\t}\r\n}\r\n"
    "MOTION\r\nFrames: 2\r\nFrame Time: 1.6667E-02\r\n"
    "10\t1 20 95 30 2\t4.5 45 -30\t60\r\n"
    "-10 2 -20 8.5e+1 -30 3 5e0 0 1.5E+1 -60\r\n"
)


def write(tmp_path, text: str, name: str = "take.bvh"):
    path = tmp_path / name
    path.write_text(text, newline="")
    return path


def matrices(quats: np.ndarray) -> np.ndarray:
    return quat_to_matrix(quats)


def position_axes(skeleton: Skeleton) -> np.ndarray:
    """(J, 3) bool: the axes that have a position channel."""
    return np.array([[f"{a}position" in c for a in "XYZ"] for c in skeleton.channels]).reshape(-1, 3)


def assert_same_motion(a: Motion, b: Motion, atol: float) -> None:
    """b is a as written and read back: the same motion; OFFSETs kept except on axes with a
    position channel, which are written as 0 (the channels carry the position); channels in
    place, rotations in the orders `safest_orders` gives."""
    sa, sb = a.skeleton, b.skeleton
    assert sa.names == sb.names
    np.testing.assert_array_equal(sa.parents, sb.parents)
    assert sb.channels == with_rotation_orders(sa, safest_orders(a)).channels
    moved = position_axes(sa)
    np.testing.assert_allclose(sb.offsets, np.where(moved, 0.0, sa.offsets), rtol=0, atol=1e-12)
    assert sa.end_sites.keys() == sb.end_sites.keys()
    for j in sa.end_sites:
        np.testing.assert_allclose(sa.end_sites[j], sb.end_sites[j], rtol=0, atol=1e-12)
    assert abs(a.fps - b.fps) < 1e-6
    assert a.num_frames == b.num_frames
    np.testing.assert_allclose(matrices(a.rotations), matrices(b.rotations), rtol=0, atol=atol)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=atol)


@pytest.mark.parametrize("path", all_bvh_files(), ids=lambda p: p.name)
def test_every_sample_file_round_trips(path, tmp_path):
    original = read_bvh(path)
    out = tmp_path / path.name
    write_bvh(original, out)
    assert_same_motion(original, read_bvh(out), atol=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left


def first_frame_values(path) -> np.ndarray:
    """The raw numbers of the first frame row, read without our parser."""
    lines = path.read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Frame Time"))
    return np.array(lines[at + 1].split(), dtype=np.float64)


def test_zeggs_values_match_the_file_text(data_dir):
    motion = read_bvh(ZEGGS_067 / "067_Speech_2_x_1_0.bvh")
    raw = first_frame_values(ZEGGS_067 / "067_Speech_2_x_1_0.bvh")
    assert motion.num_frames == 2065 and motion.fps == 30.0 and motion.skeleton.num_joints == 75
    # Root: 6 channels; the others 3 rotation channels each, all ZYX.
    np.testing.assert_array_equal(motion.positions[0, 0], raw[:3])
    expected = Rotation.from_euler("ZYX", np.concatenate([raw[3:6], raw[6:]]).reshape(-1, 3), degrees=True)
    np.testing.assert_allclose(matrices(motion.rotations[0]), expected.as_matrix(), atol=1e-12)
    # Position channels replace the OFFSET: the hips are at their channel height (87.3 cm),
    # not at OFFSET + channel (174 cm).
    assert motion.skeleton.offsets[0, 1] == pytest.approx(87.035881)
    assert motion.positions[0, 0, 1] == pytest.approx(87.304039)
    # Joints without position channels sit at their OFFSET in every frame.
    np.testing.assert_array_equal(motion.positions[:, 1:], np.broadcast_to(motion.skeleton.offsets[1:], (2065, 74, 3)))


def test_position_channels_on_every_joint(data_dir):
    path = FIXTURES / "zeggs_Geno_bind.bvh"  # CRLF, 6 channels on all 75 joints
    motion = read_bvh(path)
    raw = first_frame_values(path).reshape(75, 6)
    assert all(c[:3] == ("Xposition", "Yposition", "Zposition") for c in motion.skeleton.channels)
    np.testing.assert_array_equal(motion.positions[0], raw[:, :3])
    np.testing.assert_allclose(
        matrices(motion.rotations[0]),
        Rotation.from_euler("ZYX", raw[:, 3:], degrees=True).as_matrix(),
        atol=1e-12,
    )


def test_mixed_layout_tabs_crlf_and_scientific_notation(tmp_path):
    motion = read_bvh(write(tmp_path, MIXED))
    sk = motion.skeleton
    assert sk.names == ["Base", "Arm", "Hand", "Tail"]
    np.testing.assert_array_equal(sk.parents, [-1, 0, 1, 0])
    assert sk.channels[1] == ("Yposition", "Xrotation", "Zrotation") and sk.channels[3] == ()
    assert sk.rotation_order(0) == "ZYX" and sk.rotation_order(1) == "XZ"
    assert sk.end_sites.keys() == {2, 3}
    np.testing.assert_array_equal(sk.end_sites[3], [0, -3, 0])
    assert motion.fps == 60.0
    np.testing.assert_array_equal(motion.positions[:, 0], [[1, 95, 2], [2, 85, 3]])
    np.testing.assert_array_equal(motion.positions[:, 1], [[15, 4.5, 0], [15, 5, 0]])  # only Y replaced
    np.testing.assert_array_equal(motion.positions[:, 2], [[10, 0, 0], [10, 0, 0]])
    np.testing.assert_array_equal(motion.positions[:, 3], [[0, -10, 0], [0, -10, 0]])
    expected = [
        Rotation.from_euler("ZYX", [[10, 20, 30], [-10, -20, -30]], degrees=True),
        Rotation.from_euler("XZ", [[45, -30], [0, 15]], degrees=True),
        Rotation.from_euler("Y", [[60], [-60]], degrees=True),
        Rotation.identity(2),
    ]
    for j, rot in enumerate(expected):
        np.testing.assert_allclose(matrices(motion.rotations[:, j]), rot.as_matrix(), atol=1e-12)
    again = parse_bvh(format_bvh(motion), "again")
    assert_same_motion(motion, again, atol=1e-6)


def test_several_roots():
    prop = "ROOT Prop\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n}\n"
    head, rows = VALID.replace("}\nMOTION", "}\n" + prop + "MOTION").split("0.0333333\n")
    motion = parse_bvh(head + "0.0333333\n" + "".join(row + " 1 2 3\n" for row in rows.splitlines()), "x")
    np.testing.assert_array_equal(motion.skeleton.parents, [-1, 0, -1])
    np.testing.assert_array_equal(forward_kinematics(motion)[:, 2], [[1, 2, 3]] * 3)
    assert_same_motion(motion, parse_bvh(format_bvh(motion), "again"), atol=1e-6)


@pytest.mark.parametrize(
    "frame_time, fps",
    [
        ("0.016667", 60.0),
        ("0.0166666667", 60.0),
        ("0.008333", 120.0),
        ("0.0333333", 30.0),
        ("1.6667e-2", 60.0),
        ("0.04", 25.0),
        ("0.03", 1 / 0.03),
        ("0.0335", 1 / 0.0335),
    ],
)
def test_fps_from_frame_time(frame_time, fps):
    assert parse_bvh(VALID.replace("0.0333333", frame_time), "x").fps == pytest.approx(fps, rel=1e-12)


def test_written_euler_angles_are_continuous_and_keep_the_layout():
    motion = parse_bvh(VALID, "x")
    T = 50
    yaw = np.linspace(160.0, 200.0, T)  # crosses the +-180 wrap
    angles = np.stack([yaw, np.full(T, 10.0), np.full(T, -5.0)], axis=-1)
    rotations = np.repeat(motion.rotations[:1], T, axis=0)
    rotations[:, 0] = euler_to_quat(angles, "ZYX")
    moving = Motion(motion.skeleton, np.float64(30.0), rotations, np.repeat(motion.positions[:1], T, axis=0))
    text = format_bvh(moving)
    rows = np.array([line.split() for line in text.splitlines()[-T:]], dtype=np.float64)
    assert rows.shape == (T, 9)
    np.testing.assert_allclose(rows[:, 3:6], angles, atol=1e-6)  # Zrotation Yrotation Xrotation, unwrapped
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" in text
    assert "\nFrame Time: 0.03333333333333333\n" in text


def test_empty_motion_round_trips():
    motion = parse_bvh(VALID.replace("Frames: 3", "Frames: 0").split("0 90 0")[0], "x")
    assert motion.num_frames == 0
    assert parse_bvh(format_bvh(motion), "again").num_frames == 0


def test_write_replaces_atomically_and_keeps_old_file_on_failure(tmp_path):
    motion = parse_bvh(VALID, "x")
    out = tmp_path / "out.bvh"
    out.write_text("old")
    write_bvh(motion, out)
    assert out.read_text().startswith("HIERARCHY")
    broken = Motion(motion.skeleton, 30.0, motion.rotations * np.nan, motion.positions)
    with pytest.raises(BVHError, match="non-finite"):
        write_bvh(broken, out)
    assert_same_motion(read_bvh(out), motion, atol=1e-6)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bvh"]
    with pytest.raises(BVHError, match="missing-folder"):
        write_bvh(motion, tmp_path / "missing-folder" / "out.bvh")


def cut_lines(text: str, start: int, stop: int | None = None) -> str:
    """Drop 1-based lines start..stop (inclusive; stop None = to the end)."""
    lines = text.splitlines(keepends=True)
    return "".join(lines[: start - 1] + ([] if stop is None else lines[stop:]))


ERRORS = {
    "empty": ("", 0, "empty"),
    "whitespace only": ("  \n\n\t\n", 0, "empty"),
    "truncated in a row": (
        VALID[: VALID.index("0 92 0 0") + len("0 92 0 0")],
        21,
        r"has 4 values, expected 9 .*truncated",
    ),
    "truncated rows": (cut_lines(VALID, 21), 20, "ends after 2 of the 3 frames"),
    "truncated hierarchy": (cut_lines(VALID, 9), 8, "missing '}' closing joint 'Chest'"),
    "row too long": (
        VALID.replace("0 91 0 0 0 0 4 5 6", "0 91 0 0 0 0 4 5 6 7"),
        20,
        "10 values, expected 9",
    ),
    "every row short": (
        VALID.replace("1 2 3\n", "1 2\n").replace("4 5 6\n", "4 5\n").replace("7 8 9\n", "7 8\n"),
        19,
        "frame rows have 8 values but the CHANNELS of the hierarchy add up to 9",
    ),
    "non-numeric": (
        VALID.replace("0 90 0 0 0 0 1 2 3", "0 90 0 0 0 0 1 abc 3"),
        19,
        r"value 8 \(Chest Yrotation\) 'abc' is not a number",
    ),
    "nan": (
        VALID.replace("0 91 0 0 0 0 4 5 6", "0 91 0 0 nan 0 4 5 6"),
        20,
        r"value 5 \(Hips Yrotation\) is nan",
    ),
    "inf": (VALID.replace("0 92 0 0 0 0 7 8 9", "0 92 0 0 0 0 7 8 -inf"), 21, r"Chest Xrotation\) is -inf"),
    "unknown channel": (
        VALID.replace("Zrotation Yrotation Xrotation\n    End", "Zrotation Yrotation Xrotatio\n    End"),
        9,
        "unknown channel name 'Xrotatio'",
    ),
    "repeated channel": (
        VALID.replace("CHANNELS 3 Zrotation Yrotation", "CHANNELS 3 Zrotation Zrotation"),
        9,
        "repeat",
    ),
    "repeated rotation axis": (  # X, Y, X is an Euler order, but one X angle would be lost
        VALID.replace("3 Zrotation Yrotation Xrotation\n    End", "3 Xrotation Yrotation Xrotation\n    End"),
        9,
        "repeat a channel",
    ),
    "channel count": (VALID.replace("CHANNELS 3", "CHANNELS 4"), 9, "says 4 but lists 3"),
    "too few Frames": (
        VALID.replace("Frames: 3", "Frames: 2"),
        21,
        "'Frames: 2' but the file has 3 frame rows",
    ),
    "too many Frames": (VALID.replace("Frames: 3", "Frames: 5"), 21, "ends after 3 of the 5 frames"),
    "Frames not a number": (
        VALID.replace("Frames: 3", "Frames: 3.5"),
        17,
        "Frames '3.5' is not a whole number",
    ),
    "no Frames line": (cut_lines(VALID, 17, 17), 17, "expected 'Frames: N'"),
    "no MOTION section": (cut_lines(VALID, 16), 15, "no MOTION section"),
    "MOTION line missing": (cut_lines(VALID, 16, 16), 16, "unexpected 'Frames:' after the last joint"),
    "missing {": (cut_lines(VALID, 7, 7), 7, "expected '{', found 'OFFSET'"),
    "missing }": (cut_lines(VALID, 14, 14), 14, "missing '}' closing joint 'Hips'"),
    "extra }": (VALID.replace("}\nMOTION", "}\n}\nMOTION"), 16, "unexpected '}' after the last joint"),
    "Frame Time zero": (VALID.replace("0.0333333", "0"), 18, "Frame Time must be 0.0001 to 10 seconds"),
    "Frame Time negative": (VALID.replace("0.0333333", "-0.03"), 18, "Frame Time must be 0.0001 to 10 seconds"),
    "Frame Time text": (VALID.replace("0.0333333", "fast"), 18, "Frame Time 'fast' is not a number"),
    "bad OFFSET": (VALID.replace("OFFSET 0 10 0", "OFFSET 0 ten 0"), 8, "'ten' is not a number"),
    "short OFFSET": (VALID.replace("OFFSET 0 10 0", "OFFSET 0 10"), 8, "needs 3 numbers"),
    "no ROOT": (VALID.replace("ROOT Hips", "JOINT Hips"), 2, "expected 'ROOT'"),
    "duplicate name": (VALID.replace("JOINT Chest", "JOINT Hips"), 6, "'Hips' is used twice"),
    "not a BVH": ("hello world\n", 1, "expected 'HIERARCHY'"),
}


@pytest.mark.parametrize("case", ERRORS)
def test_malformed_file_names_file_line_and_problem(case, tmp_path):
    text, line, problem = ERRORS[case]
    path = write(tmp_path, text, "bad take.bvh")
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    message = str(info.value)
    assert message.startswith(str(path))
    if line:
        assert f": line {line}:" in message
    assert re.search(problem, message), message


def test_missing_file_is_a_bvh_error(tmp_path):
    with pytest.raises(BVHError, match="cannot read"):
        read_bvh(tmp_path / "nope.bvh")


def test_describe_motion_lists_tree_channels_and_timing(data_dir):
    motion = read_bvh(ZEGGS_067 / "067_Speech_2_x_1_0.bvh")
    text = describe_motion(motion, "067.bvh")
    assert "2065 at 30 fps (68.83 s)" in text
    assert "75, 228 channels, 21 End Sites, rotation order ZYX" in text
    assert "units:    cm (measured height" in text
    lines = text.splitlines()
    hips = next(i for i, line in enumerate(lines) if line.strip().startswith("Hips ["))
    assert lines[hips].endswith("[Xposition Yposition Zposition Zrotation Yrotation Xrotation]")
    assert lines[hips + 1] == "      Spine [Zrotation Yrotation Xrotation]"  # one level deeper
    assert sum(line.endswith("+ End Site") for line in lines) == 21


@pytest.mark.parametrize("scale, unit", [(1.0, "cm"), (0.01, "m"), (10.0, "mm"), (1 / 2.54, "inches")])
def test_guess_units_from_standing_height(scale, unit, data_dir):
    motion = read_bvh(ZEGGS_067 / "067_Speech_2_x_1_0.bvh")
    world = forward_kinematics(motion) * scale
    guess = guess_units(motion.skeleton, world)
    assert guess.startswith(unit + " ")
    height = float(re.search(r"measured height ([\d.]+)", guess).group(1))
    assert 150 < height / scale < 175  # head height of a standing adult, in cm


def test_guess_units_without_frames_uses_the_rest_pose():
    skeleton = Skeleton(
        ["Hips", "Head", "Foot"],
        np.array([-1, 0, 0]),
        np.array([[0, 0, 0], [0, 0.7, 0], [0, -0.9, 0]]),
        [("Yrotation",), (), ()],
    )
    assert guess_units(skeleton, np.zeros((0, 3, 3))) == "m (measured height 1.6 units along +Y)"


def test_up_direction_of_every_sample_take_is_y_and_z_up_is_refused(data_dir, tmp_path):
    from moglow.data.prepare import prepare_corpus
    from moglow.errors import CorpusError
    from moglow.motion.describe import up_direction

    for path in sorted(data_dir.rglob("*.bvh")):  # T-poses, 9-joint upper bodies, full bodies
        assert up_direction(read_bvh(path)) == "+Y", path
    take = read_bvh(ZEGGS_9J / "001_Neutral_0_x_1_0.bvh").slice(0, 600)
    assert "up:       +Y (root to head)" in describe_motion(take, "take.bvh")
    z_up = turned_z_up(take)
    assert up_direction(z_up) == "+Z"
    assert "+Z (root to head): moglow reads Y-up BVH" in describe_motion(z_up, "z.bvh")
    folder = tmp_path / "takes"
    folder.mkdir()
    write_bvh(z_up, folder / "zup.bvh")
    (folder / "zup.wav").symlink_to(ZEGGS_9J / "001_Neutral_0_x_1_0.wav")
    with pytest.raises(CorpusError, match=r"zup.bvh: the head is along \+Z.*export the take again with Y up"):
        prepare_corpus(folder, tmp_path / "corpus", progress=False)
    no_head = Skeleton(["Hips", "Chest"], np.array([-1, 0]), np.array([[0, 0, 0], [0, 10, 0]]), [("Yrotation",), ()])
    assert up_direction(Motion(no_head, 30.0, np.tile([1.0, 0, 0, 0], (3, 2, 1)), np.zeros((3, 2, 3)))) is None
