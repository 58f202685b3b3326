"""Retargeting (issue 26) on the skeletons at hand: zeggs-9j motion (mean-pose rest, 9 joints)
onto the full 75-joint ZEGGS skeleton (T-pose rest) and onto the BEAT fixture's (another rest,
XYZ order, other proportions): every mapped bone points where the source's does on every frame,
and A -> B -> A gives A back. Bad maps and targets: one message, exit 2, nothing written."""

import json

import numpy as np
import pytest
from conftest import FIXTURES, ZEGGS_067, ZEGGS_9J

from moglow.cli import main
from moglow.errors import RetargetError
from moglow.export.commands import retarget_file
from moglow.export.gltf import write_gltf
from moglow.motion.bvh import read_bvh
from moglow.motion.joint_maps import describe_scheme, detect_scheme, joint_map
from moglow.motion.kinematics import forward_kinematics
from moglow.motion.retarget import bones, hip_height, retarget
from moglow.motion.skeleton import Motion

TARGETS = {"zeggs-75": ZEGGS_067 / "067_Speech_2_x_1_0.bvh", "beat": FIXTURES / "beat_10_kieks_0_96_96_1.bvh"}
DEGREES = 1.0
ROUND_TRIP_CM = 1e-3


@pytest.fixture(scope="module")
def take(data_dir):
    return read_bvh(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh").slice(0, 3000)  # 50 s at 60 fps


def bone_errors(source, out, mapping) -> dict[str, float]:
    """Largest angle (degrees) over frames between each mapped bone of `out` and the source's."""
    ps, pt = forward_kinematics(source), forward_kinematics(out)
    errors = {}
    for t, ends in bones(source.skeleton, out.skeleton, mapping).items():
        for c, _ in ends:
            u, v = pt[:, c] - pt[:, t], ps[:, mapping[c]] - ps[:, mapping[t]]
            cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
            errors[f"{out.skeleton.names[t]}->{out.skeleton.names[c]}"] = float(
                np.degrees(np.arccos(np.clip(cos, -1, 1))).max()
            )
    return errors


@pytest.mark.parametrize("name", list(TARGETS))
def test_every_mapped_bone_points_as_the_source_and_the_round_trip_returns_it(take, name):
    target = read_bvh(TARGETS[name])
    mapping = joint_map(take.skeleton, target.skeleton)
    assert len(mapping) == 9
    out = retarget(take, target, mapping)
    assert out.skeleton.names == target.skeleton.names and out.num_frames == take.num_frames
    errors = bone_errors(take, out, mapping)
    assert len(errors) == 8  # hips-chest, chest-spine, chest to each arm, upper arms, forearms
    assert max(errors.values()) < DEGREES, errors
    np.testing.assert_allclose(out.skeleton.offsets[1:], target.skeleton.offsets[1:])  # the target's proportions
    fingers = [j for j, n in enumerate(target.skeleton.names) if "Hand" in n and j not in mapping]
    np.testing.assert_allclose(np.abs(out.rotations[:, fingers, 3]), 1.0, atol=1e-12)  # unmapped: at rest
    # hips: the source's height over the floor, scaled by the hip heights
    (h_s, floor_s), (h_t, floor_t) = hip_height(take), hip_height(target)
    expected = floor_t + (take.positions[:, 0, 1] - floor_s) * h_t / h_s
    np.testing.assert_allclose(forward_kinematics(out)[:, 0, 1], expected, atol=1e-9)
    assert 0.8 < h_t / h_s < 1.0  # both a little shorter than the 9-joint speaker's hips with feet
    back = retarget(out, take, joint_map(out.skeleton, take.skeleton))
    error = np.abs(forward_kinematics(back) - forward_kinematics(take)).max()
    assert error < ROUND_TRIP_CM, f"{name}: the round trip moves a joint by {error:.2e} cm"


def test_the_legs_of_the_full_skeleton_stand_near_its_floor(take):
    """The 9-joint take has no legs: the target's stay at rest (straight), under hips at the
    target's own median height, so the toes stand a little above its floor, never below."""
    target = read_bvh(TARGETS["zeggs-75"])
    out = forward_kinematics(retarget(take, target, joint_map(take.skeleton, target.skeleton)))
    toes = [target.skeleton.index(n) for n in ("LeftToeBase", "RightToeBase")]
    floor_toes = np.median(forward_kinematics(target)[:, toes, 1])  # 3.4 cm in the take itself
    assert floor_toes < out[:, toes, 1].min() and out[:, toes, 1].max() < floor_toes + 15


def test_a_glb_target_takes_the_motion_in_metres(take, tmp_path):
    write_gltf(read_bvh(FIXTURES / "beat_10_kieks_0_96_96_1.bvh"), tmp_path / "beat.glb")
    out = tmp_path / "on_beat.bvh"
    retarget_file(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh", tmp_path / "beat.glb", out)
    moved = read_bvh(out).slice(0, 3000)
    mapping = joint_map(take.skeleton, moved.skeleton)
    # BVH text keeps 6 decimals, in metres here: directions within 0.01 degrees
    assert max(bone_errors(take, moved, mapping).values()) < 0.01
    beat = read_bvh(FIXTURES / "beat_10_kieks_0_96_96_1.bvh")
    whole = read_bvh(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh")  # the median hip height is the whole take's
    beat_cm = retarget(whole, Motion.rest(beat.skeleton, 1, 30), mapping).slice(0, 3000)  # a glTF has its rest only
    np.testing.assert_allclose(forward_kinematics(moved), forward_kinematics(beat_cm) * 0.01, atol=2e-6)


def test_name_schemes_map_mixamo_and_genea_and_inspect_says_so(data_dir):
    zeggs = read_bvh(FIXTURES / "zeggs_pose_3.bvh").skeleton
    assert detect_scheme(zeggs)[0] == "ZEGGS" and describe_scheme(zeggs) == "ZEGGS names, 75 of 75 joints map"
    assert detect_scheme(read_bvh(TARGETS["beat"]).skeleton)[0] == "BEAT"
    renamed = {"Spine": "Spine", "Spine2": "Spine1", "Spine3": "Spine2", "Head": "Head", "HeadEnd": "HeadTop_End"}
    mixamo = read_bvh(FIXTURES / "zeggs_pose_3.bvh").skeleton
    mixamo.names = [f"mixamorig:{renamed.get(n, n if n != 'Spine1' else 'Extra')}" for n in mixamo.names]
    assert detect_scheme(mixamo)[0] == "Mixamo"
    mapping = joint_map(zeggs, mixamo)
    assert zeggs.names[mapping[mixamo.names.index("mixamorig:Spine2")]] == "Spine3"  # Mixamo's chest
    assert mixamo.index("mixamorig:Extra") not in mapping
    genea = read_bvh(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh").skeleton
    genea.names = [
        "b_root",
        "b_spine2",
        "b_spine3",
        "b_r_arm",
        "b_r_forearm",
        "b_r_wrist",
        "b_l_arm",
        "b_l_forearm",
        "b_l_wrist",
    ]
    assert detect_scheme(genea)[0] == "GENEA" and len(joint_map(genea, zeggs)) == 9
    assert "maps:     ZEGGS names, 75 of 75" in _inspect(FIXTURES / "zeggs_pose_3.bvh")


def _inspect(path) -> str:
    from moglow.describe import describe_path

    return describe_path(path)


def test_a_json_map_maps_other_names(take, tmp_path):
    zeggs = read_bvh(TARGETS["zeggs-75"])
    custom = {"Hips": "Hips", "Spine3": "Spine3", "RightArm": "LeftArm", "RightForeArm": "LeftForeArm"}
    (tmp_path / "map.json").write_text(json.dumps(custom))
    out = tmp_path / "mirrored.bvh"
    assert (
        main(
            [
                str(x)
                for x in (
                    "retarget",
                    ZEGGS_9J / "003_Neutral_2_x_1_0.bvh",
                    "--to",
                    TARGETS["zeggs-75"],
                    "--out",
                    out,
                    "--map",
                    tmp_path / "map.json",
                )
            ]
        )
        == 0
    )
    moved = read_bvh(out).slice(0, 3000)
    mapping = {zeggs.skeleton.index(t): take.skeleton.index(s) for s, t in custom.items()}
    assert max(bone_errors(take, moved, mapping).values()) < 1e-3  # 6 decimals of degrees in the file


@pytest.mark.parametrize(
    "map_text, message",
    [
        ('{"Hips": "Hips", "Hips": "Spine"}', "source joint 'Hips' is mapped twice"),
        ('{"Hips": "Hips", "Spine2": "Hips"}', "target joint 'Hips' is given twice"),
        ('{"Hips": "Hips", "Elbow": "Nose"}', r"source joints \['Elbow'\] do not exist.*target joints \['Nose'\]"),
        (
            '{"Hips": "Spine3", "Spine3": "Hips"}',
            "the map makes a cycle: Hips is above Spine3 in the take but Spine3 is below Hips",
        ),
        ('["Hips"]', "expected an object of joint names"),
        ("{", "not valid JSON"),
    ],
)
def test_bad_maps_exit_2_with_one_message_and_write_nothing(data_dir, tmp_path, capsys, map_text, message):
    (tmp_path / "map.json").write_text(map_text)
    out = tmp_path / "out.bvh"
    argv = [
        "retarget",
        str(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh"),
        "--to",
        str(TARGETS["beat"]),
        "--out",
        str(out),
        "--map",
        str(tmp_path / "map.json"),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("moglow retarget: error: ") and len(err.strip().splitlines()) == 1, err
    assert "map.json" in err and __import__("re").search(message, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.json"]


def test_a_target_where_nothing_maps_or_of_another_kind_is_refused(take, tmp_path, capsys):
    alien = read_bvh(FIXTURES / "zeggs_pose_3.bvh")
    alien.skeleton.names = [f"bone{j:02d}" for j in range(alien.skeleton.num_joints)]
    from moglow.motion.bvh import write_bvh

    write_bvh(alien, tmp_path / "alien.bvh")
    with pytest.raises(RetargetError, match=r"alien.bvh: no joint of the target \(bone00, .*`map=MAP.json`"):
        retarget_file(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh", tmp_path / "alien.bvh", tmp_path / "out.bvh")
    argv = [
        "retarget",
        str(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh"),
        "--to",
        str(tmp_path / "alien.bvh"),
        "--out",
        str(tmp_path / "o.glb"),
    ]
    assert main(argv) == 2
    assert "--map MAP.json" in capsys.readouterr().err
    (tmp_path / "target.obj").write_text("v 0 0 0\n")
    with pytest.raises(RetargetError, match=r"target.obj: a target skeleton is a .bvh, .glb or .gltf"):
        retarget_file(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh", tmp_path / "target.obj", tmp_path / "out.bvh")
    with pytest.raises(RetargetError, match=r"out.txt: retarget writes .bvh, .glb"):
        retarget_file(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh", TARGETS["beat"], tmp_path / "out.txt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["alien.bvh", "target.obj"]
