"""Evaluation metrics on synthetic motions and signals with known answers."""

import numpy as np
import pytest
from synthetic_motion import random_motion, symmetric_skeleton

from moglow.errors import ConfigError
from moglow.evaluation import (
    beat_consistency,
    channel_accuracy,
    derivative_magnitudes,
    diversity,
    frechet_distance,
    hellinger,
    histogram,
    joint_groups,
    kinematic_beats,
    kinematic_ratios,
    kinematic_stats,
    level_stats,
    realised_style,
    speech_onsets,
)
from moglow.evaluation.beats import chance_consistency, empirical_p, shift_offsets, shifted_consistency, shifted_null
from moglow.motion.skeleton import Motion

A, HZ = 10.0, 0.5  # amplitude (cm) and frequency of the test sinusoid


def swaying(fps: float = 60.0, seconds: float = 40.0) -> Motion:
    """The rest pose whose root sways sideways: x(t) = A sin(2 pi HZ t)."""
    skeleton = symmetric_skeleton()
    motion = Motion.rest(skeleton, int(seconds * fps), fps)
    t = np.arange(motion.num_frames) / fps
    motion.positions[:, 0, 0] += A * np.sin(2 * np.pi * HZ * t)
    return motion


def test_sinusoid_speed_acceleration_and_jerk_match_the_analytic_means():
    stats = kinematic_stats([swaying()], fps=20.0)
    w = 2 * np.pi * HZ
    for order, quantity in enumerate(("speed", "acceleration", "jerk"), start=1):
        analytic = A * w**order * 2 / np.pi  # mean |d^n/dt^n A sin(wt)| over whole periods
        for group in ("hands", "arms", "all"):
            assert stats["full-body"][group][quantity] == pytest.approx(analytic, rel=0.01)
            assert stats["hip-centric"][group][quantity] == pytest.approx(0.0, abs=1e-6)  # the root's motion removed


def test_finite_differences_are_exact_for_polynomials():
    t = np.arange(50)[:, None, None] / 20.0
    positions = np.concatenate([3 * t, t**2, t**3], axis=2)  # x = 3t, y = t^2, z = t^3
    jerk = derivative_magnitudes(positions, 20.0, 3)
    np.testing.assert_allclose(jerk, 6.0, rtol=1e-6)
    assert derivative_magnitudes(positions, 20.0, 1).shape == (49, 1)


def test_joint_groups_and_ratios():
    skeleton = symmetric_skeleton()
    groups = joint_groups(skeleton)
    names = {g: {skeleton.names[j] for j in js} for g, js in groups.items()}
    assert names["hands"] == {"RightHand", "LeftHand"}
    assert names["arms"] == {"RightShoulder", "RightArm", "RightForeArm", "LeftShoulder", "LeftArm", "LeftForeArm"}
    assert "LeftHandIndex1" not in names["all"] and "LeftFoot" in names["all"]
    motion = random_motion(skeleton, 120, 20.0, seed=1)
    stats = kinematic_stats([motion])
    ratios = kinematic_ratios(stats, stats)
    assert all(r == pytest.approx(1.0) for v in ratios.values() for g in v.values() for r in g.values())
    fast = Motion(skeleton, 10.0, motion.rotations, motion.positions)  # the same poses twice as slow
    with pytest.raises(ConfigError, match="below the evaluation rate"):
        kinematic_stats([fast], fps=20.0)


def test_hellinger():
    p = histogram(np.random.default_rng(0).uniform(0, 1, 1000), np.linspace(0, 1, 11))
    assert p.sum() == pytest.approx(1.0)
    assert hellinger(p, p) == pytest.approx(0.0, abs=1e-7)
    assert hellinger([0.5, 0.5, 0, 0], [0, 0, 0.5, 0.5]) == pytest.approx(1.0)
    assert hellinger([1.0, 0.0], [0.5, 0.5]) == pytest.approx(np.sqrt(1 - np.sqrt(0.5)))


def test_frechet_distance_of_gaussians():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4000, 3))
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-6)
    shifted = frechet_distance(a, a + [2.0, 0.0, 0.0])
    assert shifted == pytest.approx(4.0, rel=1e-6)  # |mu_a - mu_b|^2, same covariance
    scaled = frechet_distance(a, 2 * a)  # tr(S + 4S - 2 * 2S) = tr(S) ~ 3
    assert scaled == pytest.approx(3.0, rel=0.1)


def test_beat_consistency_known_answers():
    onsets = np.array([1.0, 2.0, 3.0])
    assert beat_consistency(onsets, onsets) == pytest.approx(1.0)
    assert beat_consistency(onsets + 0.1, onsets) == pytest.approx(np.exp(-0.5))  # one sigma off
    assert beat_consistency(np.array([10.0]), onsets) < 1e-10
    assert np.isnan(beat_consistency(np.zeros(0), onsets))
    assert 0.0 < chance_consistency(onsets, 4.0) < 0.3


def _onsets(rng, seconds: float = 40.0, count: int = 150) -> np.ndarray:
    """Irregular onsets, as speech has: `count` uniform times in [0, seconds), sorted."""
    return np.sort(rng.uniform(0.0, seconds, count))


def test_shifted_null_known_answers():
    assert empirical_p(0.5, np.array([0.1, 0.6, 0.5])) == pytest.approx(3 / 4)  # 0.6, 0.5 and itself
    assert empirical_p(0.9, np.array([0.1, 0.2])) == pytest.approx(1 / 3)
    np.testing.assert_allclose(shift_offsets(40.0), np.arange(2.0, 38.01, 0.5))
    assert shift_offsets(3.9).size == 0
    onsets = np.array([1.0, 2.5, 4.0])
    # a shift by the whole length is no shift; by 0.5 s each onset moves 0.5 s, wrapping at 5 s
    np.testing.assert_allclose(shifted_consistency(onsets, onsets, 5.0, np.array([0.0, 5.0])), [1.0, 1.0])
    assert shifted_consistency(np.array([0.5]), np.array([4.5]), 5.0, np.array([1.0]))[0] == pytest.approx(1.0)


def test_beats_on_the_onsets_score_above_their_shifted_null():
    rng = np.random.default_rng(0)
    onsets = _onsets(rng)
    beats = rng.choice(onsets, 90, replace=False) + rng.normal(0.0, 0.03, 90)  # 90 beats near onsets
    null = shifted_null([(beats, onsets, 40.0)])
    assert null["shifts"] == 73 and null["score"] > 0.9
    assert null["p"] == pytest.approx(1 / 74) and null["take_p"] == [null["p"]]
    assert null["shifted_mean"] < null["score"] - 5 * null["shifted_sd"]


def test_beats_at_random_times_do_not():
    rng = np.random.default_rng(1)
    ps, lifts = [], []
    for _ in range(20):
        onsets = _onsets(rng)
        null = shifted_null([(rng.uniform(0.0, 40.0, 90), onsets, 40.0)])
        ps.append(null["p"])
        lifts.append(null["score"] - null["shifted_mean"])
    assert 0.3 < np.mean(ps) < 0.7 and sum(p < 0.05 for p in ps) <= 3
    assert abs(np.mean(lifts)) < 0.02


def test_shifted_null_pools_takes_by_their_beats():
    rng = np.random.default_rng(2)
    onsets = _onsets(rng)
    matched = (rng.choice(onsets, 60, replace=False), onsets, 40.0)
    unrelated = (rng.uniform(0.0, 40.0, 20), onsets, 40.0)
    pooled = shifted_null([matched, unrelated, (np.zeros(0), onsets, 40.0)])
    alone = [shifted_null([t]) for t in (matched, unrelated)]
    assert pooled["score"] == pytest.approx(0.75 * alone[0]["score"] + 0.25 * alone[1]["score"])
    assert pooled["shifted_mean"] == pytest.approx(0.75 * alone[0]["shifted_mean"] + 0.25 * alone[1]["shifted_mean"])
    assert pooled["take_p"] == [alone[0]["p"], alone[1]["p"], None]
    short = shifted_null([(np.array([1.0]), np.array([1.0]), 3.0)])  # too short to shift: the score alone
    assert short["score"] == pytest.approx(1.0) and short["p"] is None and short["shifts"] == 0
    assert shifted_null([(np.zeros(0), onsets, 40.0)]) is None


def test_kinematic_beats_are_the_minima_of_hand_speed():
    fps = 20.0
    t = np.arange(200) / fps
    # both hands move x = sin(pi t): speed |pi cos(pi t)| stops at t = 0.5, 1.5, ...
    hands = np.zeros((200, 2, 3))
    hands[..., 0] = np.sin(np.pi * t)[:, None]
    beats = kinematic_beats(hands, fps)
    np.testing.assert_allclose(beats, np.arange(0.5, 9.6, 1.0), atol=0.5 / fps + 1e-9)
    assert len(kinematic_beats(np.zeros((200, 2, 3)), fps)) == 0  # still hands: no beats


def test_speech_onsets_find_clicks():
    rate = 16000
    samples = np.zeros(4 * rate, dtype=np.float32)
    noise = np.random.default_rng(0).normal(0, 0.3, int(0.2 * rate)).astype(np.float32)
    for start in (0.5, 1.5, 2.5):
        samples[int(start * rate) : int(start * rate) + len(noise)] = noise
    onsets = speech_onsets(samples, rate)
    assert len(onsets) == 3
    np.testing.assert_allclose(onsets, [0.5, 1.5, 2.5], atol=0.03)


def test_diversity_known_distances():
    a = np.zeros((10, 4, 3))
    b = a + [3.0, 4.0, 0.0]  # 5 units away everywhere
    d = diversity([a, b, a], truth=a)
    assert d["pairs"] == 3 and d["between_samples"] == pytest.approx(10.0 / 3)
    assert d["to_truth"] == pytest.approx(5.0 / 3)
    assert diversity([a])["between_samples"] is None and diversity([a])["to_truth"] is None


def test_style_accuracy_reads_like_figure_4():
    rng = np.random.default_rng(0)
    requested = {"15%": 0.0, "50%": 10.0, "85%": 20.0}
    good = {k: level_stats(v + rng.normal(0, 1, 500), v) for k, v in requested.items()}
    result = channel_accuracy(good)
    assert result["ordered"] and result["iqr_narrower"]
    assert list(result["levels"]) == ["15%", "50%", "85%"]
    assert good["50%"]["median"] == pytest.approx(10.0, abs=0.2) and good["50%"]["iqr"] == pytest.approx(1.35, rel=0.15)
    wide = {k: level_stats(v + rng.normal(0, 20, 500), v) for k, v in requested.items()}
    assert channel_accuracy(wide)["iqr_narrower"] is False
    flat = {k: level_stats(rng.normal(5, 1, 500) - 0.01 * v, v) for k, v in requested.items()}
    assert channel_accuracy(flat)["ordered"] is False
    assert channel_accuracy({"50%": good["50%"]})["ordered"] is None


def test_realised_height_of_a_raised_pose():
    skeleton = symmetric_skeleton()
    still = Motion.rest(skeleton, 100, 20.0)
    raised = Motion.rest(skeleton, 100, 20.0)
    raised.positions[:, 0, 1] += 30.0  # the whole body higher: hip-centric height unchanged
    np.testing.assert_allclose(realised_style(still, ["height"], 20.0), realised_style(raised, ["height"], 20.0))
    assert realised_style(still, ["speed"], 20.0) == pytest.approx(0.0)


def test_fgd_windows_are_consecutive_frames():
    from moglow.evaluation.fgd import STRIDE, WINDOW, windows

    positions = np.arange((WINDOW + STRIDE) * 2 * 3, dtype=np.float64).reshape(WINDOW + STRIDE, 2, 3)
    w = windows(positions)
    assert w.shape == (2, WINDOW * 6)
    np.testing.assert_array_equal(w[1], positions[STRIDE:].ravel())
    assert windows(positions[: WINDOW - 1]).shape == (0, WINDOW * 6)


def test_fgd_features_are_positions_then_velocities_of_the_kept_coordinates():
    from moglow.evaluation.fgd import WINDOW, window_features

    positions = np.random.default_rng(0).normal(size=(WINDOW + 1, 2, 3))
    [w] = window_features(positions, np.array([1, 4]), fps=20.0)
    x = positions.reshape(WINDOW + 1, 6)[:, [1, 4]]
    np.testing.assert_allclose(w.reshape(WINDOW, 4), np.concatenate([x[1:], np.diff(x, axis=0) * 20.0], axis=1))
