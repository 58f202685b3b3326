"""MotionPipeline: exact inversion on real takes, mean pose, standardisation, mirroring, JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ZEGGS_067, ZEGGS_9J
from synthetic_motion import random_motion, symmetric_skeleton

from moglow.errors import ConfigError
from moglow.motion.bvh import read_bvh
from moglow.motion.kinematics import forward_kinematics, forward_kinematics_arrays
from moglow.motion.pipeline import MotionPipeline, PipelineConfig
from moglow.motion.root import integrate_root, yaw_quat
from moglow.motion.rotations import quat_conjugate, quat_multiply, quat_rotate, quat_to_matrix
from moglow.motion.skeleton import Motion

CORPUS_PRESETS = {  # moglow.data.prepare.CORPUS_PRESETS: joint selection and root handling
    "upper-body": dict(joints="upper-body", root="hip-centric"),
    "full-body": dict(joints="full-body", root="deltas"),
}


def in_hip_frame(motion: Motion) -> np.ndarray:
    """(T, J, 3) joint positions in the root joint's own frame."""
    rot, pos = forward_kinematics_arrays(motion.skeleton, motion.rotations, motion.positions)
    return quat_rotate(quat_conjugate(rot[:, :1]), pos - pos[:, :1])


def turned(motion: Motion, angle: float, shift) -> Motion:
    """The take rotated about +Y by `angle` radians and moved by `shift` (BVH units)."""
    rotations, positions = motion.rotations.copy(), motion.positions.copy()
    turn = yaw_quat(np.full(motion.num_frames, angle))
    rotations[:, 0] = quat_multiply(turn, rotations[:, 0])
    positions[:, 0] = quat_rotate(turn, positions[:, 0]) + shift
    return Motion(motion.skeleton, motion.fps, rotations, positions)


@pytest.fixture(scope="module")
def takes(data_dir):
    return {
        "zeggs-9j": read_bvh(ZEGGS_9J / "001_Neutral_0_x_1_0.bvh"),
        "zeggs-067": read_bvh(ZEGGS_067 / "067_Speech_2_x_1_0.bvh"),
    }


@pytest.fixture(scope="module")
def synthetic():
    skeleton = symmetric_skeleton()
    take = random_motion(skeleton, frames=240, fps=60.0, seed=7)
    return skeleton, take


def fitted(skeleton, motions, **config):
    return MotionPipeline(PipelineConfig(**config), skeleton).fit(motions)


@pytest.mark.parametrize("preset", CORPUS_PRESETS)
@pytest.mark.parametrize("take", ["zeggs-9j", "zeggs-067"])
def test_transform_then_inverse_gives_the_selected_joints_back(takes, take, preset):
    motion = takes[take]
    pipe = MotionPipeline(PipelineConfig(**CORPUS_PRESETS[preset]), motion.skeleton)
    phases = pipe.to_target_rate(motion)
    assert len(phases) == (3 if take == "zeggs-9j" else 1)  # 60 fps -> 3 phases; 30 fps -> 1
    pipe.fit(phases[:2])
    source = phases[-1]  # a phase the statistics were not fitted on
    features = pipe.transform(source)
    assert features.dtype == np.float32 and features.shape == (source.num_frames, pipe.num_features)
    sel = pipe.selected
    if preset == "upper-body":
        back = pipe.inverse(features)
        assert np.abs(in_hip_frame(back)[:, sel] - in_hip_frame(source)[:, sel]).max() < 1e-4
    else:
        trajectory = pipe.root_trajectory(source)
        back = pipe.inverse(features, root_trajectory=trajectory)
        assert np.abs(forward_kinematics(back)[:, sel] - forward_kinematics(source)[:, sel]).max() < 1e-4
        # Without a trajectory the root integrates from the origin facing heading 0: the same
        # take, moved so that its smoothed trajectory starts there.
        (x0, z0), h0 = trajectory[0][0], trajectory[1][0]
        expected = quat_rotate(yaw_quat(-h0), forward_kinematics(source) - [x0, 0.0, z0])
        assert np.abs(forward_kinematics(pipe.inverse(features))[:, sel] - expected[:, sel]).max() < 1e-4
    assert back.skeleton is pipe.skeleton and back.fps == pipe.config.fps


def test_integrated_root_features_give_the_smoothed_trajectory(takes):
    motion = takes["zeggs-067"]
    pipe = MotionPipeline(PipelineConfig(**CORPUS_PRESETS["full-body"]), motion.skeleton)
    source = pipe.to_target_rate(motion)[0]
    pipe.fit([source])
    xz, heading = pipe.root_trajectory(source)
    assert np.ptp(heading) > 0.5 and np.ptp(xz, axis=0).max() > 20.0  # the speaker turns and steps
    deltas = pipe.transform(source)[:, :3].astype(np.float64) * pipe.feature_std[:3] + pipe.feature_mean[:3]
    back_xz, back_heading = integrate_root(deltas, start_xz=xz[0], start_heading=heading[0])
    assert np.abs(back_xz - xz).max() < 1e-4 and np.abs(back_heading - heading).max() < 1e-6


def test_feature_names_and_layout(synthetic):
    skeleton, take = synthetic
    upper = MotionPipeline(PipelineConfig(), skeleton)
    assert upper.num_features == len(upper.feature_names) == 3 * 12  # 13 upper-body joints, root excluded
    assert "RightHand.expmap.x" in upper.feature_names and not any(n.startswith("Hips.") for n in upper.feature_names)
    full = MotionPipeline(PipelineConfig(joints="full-body", root="deltas"), skeleton)
    assert full.feature_names[:9] == ["root.dx", "root.dz", "root.dyaw", "Hips.position.x", "Hips.position.y",
                                      "Hips.position.z", "Hips.expmap.x", "Hips.expmap.y", "Hips.expmap.z"]  # fmt: skip
    assert full.num_features == 9 + 3 * 18 and len(set(full.feature_names)) == full.num_features
    right, left = upper.hand_joints
    assert (skeleton.names[right], skeleton.names[left]) == ("RightHand", "LeftHand")


def test_standardised_on_the_fitted_data_and_constant_channels_stay_finite(synthetic):
    skeleton, take = synthetic
    rotations = take.rotations.copy()
    rotations[:, skeleton.index("LeftForeArm")] = [0.0, 0.0, 0.0, 1.0]  # never moves
    phases = MotionPipeline(PipelineConfig(), skeleton).to_target_rate(
        Motion(skeleton, take.fps, rotations, take.positions)
    )
    pipe = fitted(skeleton, phases, mirror=False)
    features = np.concatenate([pipe.transform(m) for m in phases])
    moving = np.ones(pipe.num_features, dtype=bool)
    moving[[pipe.feature_names.index(f"LeftForeArm.expmap.{a}") for a in "xyz"]] = False
    assert np.allclose(features.mean(axis=0), 0.0, atol=1e-5)
    assert np.allclose(features[:, moving].std(axis=0), 1.0, atol=1e-4)
    assert np.all(features[:, ~moving] == 0.0)
    assert np.all(np.isfinite(features))


def test_mirrored_copies_are_in_the_statistics(synthetic):
    skeleton, take = synthetic
    phases = MotionPipeline(PipelineConfig(), skeleton).to_target_rate(take)
    pipe = fitted(skeleton, phases, joints="full-body", root="deltas", mirror=True)
    mean = dict(zip(pipe.feature_names, pipe.feature_mean))
    # Reflecting across x keeps a rotation's x component and negates y and z; dx and dyaw flip.
    assert np.isclose(mean["RightHand.expmap.x"], mean["LeftHand.expmap.x"])
    assert np.isclose(mean["RightHand.expmap.y"], -mean["LeftHand.expmap.y"])
    assert abs(mean["root.dx"]) < 1e-9 and abs(mean["root.dyaw"]) < 1e-9


def test_unselected_joints_are_held_at_the_corpus_mean_pose(takes):
    motion = takes["zeggs-067"]
    pipe = MotionPipeline(PipelineConfig(), motion.skeleton)
    source = pipe.to_target_rate(motion)[0]
    pipe.fit([source])
    back = pipe.inverse(pipe.transform(source))
    mean = pipe.mean_pose()
    assert mean.num_frames == 1 and back.skeleton.num_joints == 75
    others = sorted(set(range(75)) - set(pipe.selected))
    assert np.array_equal(back.rotations[:, others], np.repeat(mean.rotations[:, others], back.num_frames, 0))
    finger = motion.skeleton.index("RightHandIndex2")
    # The mean rotation: close to the rotation nearest the average matrix, and sign-free.
    data = np.concatenate([source.rotations, pipe.mirror(source).rotations])[:, finger]
    u, _, vt = np.linalg.svd(quat_to_matrix(data).mean(axis=0))
    assert np.allclose(quat_to_matrix(mean.rotations[0, finger]), u @ vt, atol=0.01)
    signs = np.where(np.arange(source.num_frames) % 2, -1.0, 1.0)[:, None, None]
    flipped = Motion(source.skeleton, source.fps, source.rotations * signs, source.positions)
    again = MotionPipeline(PipelineConfig(), motion.skeleton).fit([flipped]).mean_pose()
    assert np.allclose(again.rotations, mean.rotations, atol=1e-12)
    # The mean pose's root: at the origin, at the mean hip height, facing forward.
    assert np.allclose(mean.positions[0, 0, [0, 2]], 0.0) and 80.0 < mean.positions[0, 0, 1] < 100.0


def test_inverse_resamples_to_a_given_rate(synthetic):
    skeleton, take = synthetic
    pipe = MotionPipeline(PipelineConfig(joints="full-body", root="deltas"), skeleton)
    phases = pipe.to_target_rate(take)
    pipe.fit(phases)
    features = pipe.transform(phases[0])
    at_60 = pipe.inverse(features, fps=60.0)
    at_20 = pipe.inverse(features)
    assert at_60.fps == 60.0 and at_60.num_frames == 3 * (at_20.num_frames - 1) + 1
    assert np.allclose(forward_kinematics(at_60)[::3], forward_kinematics(at_20), atol=1e-9)


def test_pipeline_mirror_twice_is_identity_and_mirrors_the_right_hand(synthetic, takes):
    skeleton, take = synthetic
    pipe = MotionPipeline(PipelineConfig(), skeleton)
    mirrored = pipe.mirror(take)
    right, left = pipe.hand_joints
    flip = np.array([-1.0, 1.0, 1.0])
    assert np.allclose(forward_kinematics(mirrored)[:, right], forward_kinematics(take)[:, left] * flip, atol=1e-9)
    for motion in (take, takes["zeggs-067"]):
        pipe = MotionPipeline(PipelineConfig(), motion.skeleton)
        twice = pipe.mirror(pipe.mirror(motion))
        assert np.allclose(quat_to_matrix(twice.rotations), quat_to_matrix(motion.rotations), atol=1e-9)
        assert np.allclose(twice.positions, motion.positions, atol=1e-9)


def test_hip_centric_positions(synthetic):
    skeleton, take = synthetic
    pipe = MotionPipeline(PipelineConfig(), skeleton)
    positions = pipe.hip_centric_positions(take)
    assert positions.shape == (take.num_frames, skeleton.num_joints, 3)
    assert np.allclose(positions[:, 0], 0.0)
    # Independent of where the take stands and which way it faces.
    assert np.allclose(pipe.hip_centric_positions(turned(take, 2.5, [30.0, 5.0, -80.0])), positions, atol=1e-9)
    # The body faces +Z: its left shoulder lies at +x.
    left, right = skeleton.index("LeftShoulder"), skeleton.index("RightShoulder")
    assert np.all(positions[:, left, 0] > positions[:, right, 0])
    # Heights are relative to the hips: the hand's height above the hips, unchanged by the hips' own y.
    world = forward_kinematics(take)
    hand = pipe.hand_joints[0]
    rise = world[:, hand, 1] - world[:, 0, 1]
    assert np.allclose(positions[:, hand, 1], rise, atol=1e-9)  # removing the heading keeps heights


def test_to_dict_round_trips_exactly_through_json(takes):
    motion = takes["zeggs-067"]
    for preset in CORPUS_PRESETS.values():
        pipe = MotionPipeline(PipelineConfig(**preset), motion.skeleton)
        source = pipe.to_target_rate(motion)[0]
        pipe.fit([source])
        d = pipe.to_dict()
        text = json.dumps(d)
        again = MotionPipeline.from_dict(json.loads(text))
        assert again.to_dict() == d and json.dumps(again.to_dict()) == text
        features = pipe.transform(source)
        assert np.array_equal(again.transform(source), features)
        a, b = pipe.inverse(features), again.inverse(features)
        assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.positions, b.positions)


def test_pipelines_saved_with_the_old_root_mode_name_load(takes):
    # pipeline.json of corpora (and checkpoints) prepared before the root mode "full-body" was named "deltas"
    motion = takes["zeggs-067"]
    pipe = MotionPipeline(PipelineConfig(joints="full-body", root="deltas"), motion.skeleton)
    source = pipe.to_target_rate(motion)[0]
    pipe.fit([source])
    old = json.loads(json.dumps(pipe.to_dict()).replace('"root": "deltas"', '"root": "full-body"'))
    assert old["config"]["root"] == "full-body"
    again = MotionPipeline.from_dict(old)
    assert again.config.root == "deltas" and again.to_dict() == pipe.to_dict()
    assert np.array_equal(again.transform(source), pipe.transform(source)) and again.num_root_features == 3


def test_user_errors(synthetic, takes):
    skeleton, take = synthetic
    pipe = MotionPipeline(PipelineConfig(), skeleton)
    with pytest.raises(ConfigError, match="not fitted"):
        pipe.transform(take)
    pipe.fit(pipe.to_target_rate(take))
    with pytest.raises(ConfigError, match="at 60 fps, the pipeline at 20; convert it with `to_target_rate`"):
        pipe.transform(take)
    with pytest.raises(ConfigError, match="not the pipeline's"):
        pipe.transform(takes["zeggs-067"])
    with pytest.raises(ConfigError, match=r"expected \(frames, 36\)"):
        pipe.inverse(np.zeros((5, 7)))
    with pytest.raises(ConfigError, match="root: 'legs'"):
        PipelineConfig(root="legs")
    with pytest.raises(ConfigError, match="unknown fields colour"):
        PipelineConfig.from_dict({"colour": "red"})
    with pytest.raises(ConfigError, match="format_version"):
        MotionPipeline.from_dict({**pipe.to_dict(), "format_version": 99})
    full = fitted(skeleton, pipe.to_target_rate(take), joints="full-body", root="deltas")
    with pytest.raises(ConfigError, match="root_trajectory has shapes"):
        full.inverse(np.zeros((4, full.num_features)), root_trajectory=(np.zeros((3, 2)), np.zeros(3)))


@pytest.mark.parametrize("preset", CORPUS_PRESETS)
def test_a_take_without_frames_transforms_and_inverts_to_no_frames(synthetic, preset):
    skeleton, take = synthetic
    pipe = fitted(skeleton, MotionPipeline(PipelineConfig(), skeleton).to_target_rate(take), **CORPUS_PRESETS[preset])
    empty = take.slice(0, 0)
    empty.fps = pipe.config.fps
    assert pipe.transform(empty).shape == (0, pipe.num_features)
    back = pipe.inverse(np.zeros((0, pipe.num_features)), fps=60.0)
    assert back.num_frames == 0 and back.skeleton is pipe.skeleton
