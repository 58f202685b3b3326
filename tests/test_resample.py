"""Resampling: slerp against scipy, frame counts and times, phase-offset sequences."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIXTURES
from scipy.spatial.transform import Rotation, Slerp
from synthetic_motion import random_motion, symmetric_skeleton

from moglow.errors import ConfigError
from moglow.motion.bvh import read_bvh
from moglow.motion.resample import phase_sequences, resample, slerp
from moglow.motion.rotations import quat_to_matrix
from moglow.motion.skeleton import Motion


def same_rotations(a: np.ndarray, b: np.ndarray, atol: float = 1e-9) -> bool:
    return np.allclose(quat_to_matrix(a), quat_to_matrix(b), atol=atol)


@pytest.fixture(scope="module")
def take() -> Motion:
    return random_motion(symmetric_skeleton(), frames=181, fps=60.0, seed=3)


def test_slerp_matches_scipy_and_takes_the_short_arc():
    rng = np.random.default_rng(0)
    q0, q1 = Rotation.random(50, random_state=1).as_quat(), Rotation.random(50, random_state=2).as_quat()
    t = rng.uniform(0, 1, 50)
    expected = np.array([Slerp([0, 1], Rotation.from_quat([a, b]))(s).as_quat() for a, b, s in zip(q0, q1, t)])
    assert same_rotations(slerp(q0, q1, t), expected)
    assert same_rotations(slerp(q0, -q1, t), expected)  # q1 and -q1 are one rotation
    assert np.allclose(slerp(q0, q0 + 1e-12, 0.3), q0)  # nearly equal inputs: no division by ~0


def test_integer_ratio_gives_phase_offset_sequences(take):
    for fps, k in ((20.0, 3), (30.0, 2), (60.0, 1)):
        seqs = phase_sequences(take, fps)
        assert len(seqs) == k
        for p, seq in enumerate(seqs):
            assert seq.fps == fps and seq.num_frames == len(range(p, take.num_frames, k))
            assert np.array_equal(seq.rotations, take.rotations[p::k])
            assert np.array_equal(seq.positions, take.positions[p::k])


def test_120_fps_beat_fixture_gives_six_phases(data_dir):
    beat = read_bvh(FIXTURES / "beat_10_kieks_0_96_96_1.bvh")
    seqs = phase_sequences(beat, 20.0)
    assert [s.num_frames for s in seqs] == [7, 7, 7, 6, 6, 6]
    assert np.array_equal(seqs[4].rotations, beat.rotations[4::6])


@pytest.mark.parametrize("source_fps", [30.0, 50.0, 59.94, 120.0])
def test_resample_matches_scipy_slerp_and_linear_positions(source_fps):
    motion = random_motion(symmetric_skeleton(), frames=97, fps=source_fps, seed=5)
    out = resample(motion, 20.0)
    span = (motion.num_frames - 1) / source_fps
    assert out.num_frames == int(np.floor(span * 20.0 + 1e-9)) + 1  # every frame within the span
    assert (out.num_frames - 1) / 20.0 <= span < out.num_frames / 20.0
    t_src, t_out = np.arange(motion.num_frames) / source_fps, np.arange(out.num_frames) / 20.0
    for j in (0, 7, 12):
        expected = Slerp(t_src, Rotation.from_quat(motion.rotations[:, j]))(t_out).as_quat()
        assert same_rotations(out.rotations[:, j], expected), j
        for axis in range(3):
            assert np.allclose(out.positions[:, j, axis], np.interp(t_out, t_src, motion.positions[:, j, axis]))
    if (source_fps / 20.0).is_integer():  # the first phase sequence is the plain resampling
        first = phase_sequences(motion, 20.0)[0]
        assert same_rotations(first.rotations, out.rotations) and np.allclose(first.positions, out.positions)


def test_constant_angular_velocity_is_resampled_exactly():
    fps, omega = 30.0, 2.0  # rad/s about a fixed axis
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    skeleton = symmetric_skeleton()
    motion = Motion.rest(skeleton, 61, fps)
    motion.rotations[:, 3] = Rotation.from_rotvec(np.outer(omega * np.arange(61) / fps, axis)).as_quat()
    out = resample(motion, 20.0)
    expected = Rotation.from_rotvec(np.outer(omega * np.arange(out.num_frames) / 20.0, axis)).as_quat()
    assert same_rotations(out.rotations[:, 3], expected, atol=1e-12)


def test_upsampling_keeps_the_source_frames(take):
    low = phase_sequences(take, 20.0)[0]
    high = resample(low, 60.0)
    assert high.num_frames == 3 * (low.num_frames - 1) + 1
    assert same_rotations(high.rotations[::3], low.rotations, atol=1e-12)
    assert np.allclose(high.positions[::3], low.positions)


def test_single_frame_and_bad_rates(take):
    one = resample(take.slice(0, 1), 20.0)
    assert one.num_frames == 1 and one.fps == 20.0
    for bad in (0.0, -20.0, float("nan")):
        with pytest.raises(ConfigError, match="not a positive frame rate"):
            resample(take, bad)
