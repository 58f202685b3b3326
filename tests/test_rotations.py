"""Rotation conversions against scipy and hand-built matrices."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from moglow.motion.rotations import (
    EULER_ORDERS,
    TAIT_BRYAN_ORDERS,
    euler_continuous,
    euler_to_quat,
    expmap_continuous,
    expmap_to_quat,
    matrix_to_quat,
    middle_angle_extent,
    quat_conjugate,
    quat_continuous,
    quat_multiply,
    quat_rotate,
    quat_to_euler,
    quat_to_expmap,
    quat_to_expmap_continuous,
    quat_to_matrix,
)


def axis_matrix(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(N, 3, 3) right-handed rotation by `degrees` about X, Y or Z, written out by hand."""
    t = np.radians(degrees)
    c, s, o, i = np.cos(t), np.sin(t), np.zeros_like(t), np.ones_like(t)
    rows = {
        "X": [[i, o, o], [o, c, -s], [o, s, c]],
        "Y": [[c, o, s], [o, i, o], [-s, o, c]],
        "Z": [[c, -s, o], [s, c, o], [o, o, i]],
    }[axis]
    return np.moveaxis(np.array(rows), [0, 1], [-2, -1])


def random_angles(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-180.0, 180.0, (n, 3))


def random_quats(n: int, seed: int) -> np.ndarray:
    return Rotation.random(n, random_state=seed).as_quat()


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_to_quat_is_intrinsic_product_of_axis_matrices(order):
    angles = random_angles(500, seed=1)
    by_hand = (
        axis_matrix(order[0], angles[:, 0]) @ axis_matrix(order[1], angles[:, 1]) @ axis_matrix(order[2], angles[:, 2])
    )
    ours = quat_to_matrix(euler_to_quat(angles, order))
    np.testing.assert_allclose(ours, by_hand, atol=1e-12)
    np.testing.assert_allclose(ours, Rotation.from_euler(order, angles, degrees=True).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_quat_to_euler_matches_scipy_and_round_trips(order):
    quats = random_quats(2000, seed=2)
    # A leading axis of length 1 is one frame: no unwrapping, so angles are in scipy's ranges.
    angles = quat_to_euler(quats[None], order)[0]
    scipy_angles = Rotation.from_quat(quats).as_euler(order, degrees=True)
    np.testing.assert_allclose(np.cos(np.radians(angles - scipy_angles)), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(euler_to_quat(angles, order)), quat_to_matrix(quats), atol=1e-12)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_quat_to_euler_gives_back_canonical_angles(order):
    angles = random_angles(1000, seed=3)
    if order[0] == order[2]:  # proper Euler angles: middle angle in (0, 180)
        angles[:, 1] = np.abs(angles[:, 1]) * (179 / 180) + 0.5
    else:  # Tait-Bryan: middle angle in (-90, 90)
        angles[:, 1] *= 89 / 180
    np.testing.assert_allclose(quat_to_euler(euler_to_quat(angles, order)[None], order)[0], angles, atol=1e-9)


@pytest.mark.parametrize("order", ["ZYX", "XYZ", "ZXZ"])
def test_quat_to_euler_in_gimbal_lock_reproduces_the_rotation(order):
    middle = 0.0 if order[0] == order[2] else 90.0
    angles = np.array([[30.0, middle, 20.0], [-50.0, -middle, 10.0], [10.0, 180.0 - middle, 5.0]])
    quats = euler_to_quat(angles, order)
    back = quat_to_euler(quats[None], order)[0]
    np.testing.assert_allclose(back[:, 2], 0.0, atol=1e-9)  # the undetermined split: last angle 0
    np.testing.assert_allclose(quat_to_matrix(euler_to_quat(back, order)), quat_to_matrix(quats), atol=1e-9)


def test_euler_continuous_removes_whole_turns():
    # Yaw sweeping 150 -> 210 degrees crosses the +-180 wrap; the output must not jump by 360.
    yaw = np.linspace(150.0, 210.0, 61)
    angles = np.stack([yaw, np.full_like(yaw, 20.0), np.full_like(yaw, -10.0)], axis=-1)
    canonical = quat_to_euler(euler_to_quat(angles, "ZYX")[:, None], "ZYX")
    assert np.abs(np.diff(canonical, axis=0)).max() > 300  # the jump being fixed
    back = euler_continuous(canonical, "ZYX")[:, 0]
    np.testing.assert_allclose(back, angles, atol=1e-9)


def nearest_triples_by_loop(angles: np.ndarray, order: str) -> np.ndarray:
    """Reference for euler_continuous, one frame at a time (T, 3): Blender's compatible Euler."""
    flipped = angles + 180.0
    flipped[:, 1] = -angles[:, 1] if order[0] == order[2] else 180.0 - angles[:, 1]
    out = [angles[0]]
    for a, b in zip(angles[1:], flipped[1:]):
        candidates = [x - 360.0 * np.round((x - out[-1]) / 360.0) for x in (a, b)]
        out.append(min(candidates, key=lambda x: np.abs(x - out[-1]).sum()))
    return np.array(out)


@pytest.mark.parametrize("order", ["ZYX", "XYZ", "YZX", "ZXZ"])
def test_euler_continuous_picks_the_nearest_triple_like_a_frame_loop(order):
    rng = np.random.default_rng(13)
    # A random walk of rotations (about 6 degrees per frame) that passes gimbal lock many times.
    steps = Rotation.from_rotvec(rng.normal(0.0, 0.06, (3000, 3)))
    walk = np.empty((3000, 4))
    walk[0] = Rotation.random(random_state=14).as_quat()
    for t in range(1, 3000):
        walk[t] = (steps[t] * Rotation.from_quat(walk[t - 1])).as_quat()
    canonical = quat_to_euler(walk, order)
    ours = euler_continuous(canonical, order)
    np.testing.assert_allclose(ours, nearest_triples_by_loop(canonical, order), atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(euler_to_quat(ours, order)), quat_to_matrix(walk), atol=1e-9)
    canonical_jumps = (np.abs(np.diff(canonical, axis=0)) > 90).sum()
    assert (np.abs(np.diff(ours, axis=0)) > 90).sum() < canonical_jumps / 10


def test_euler_continuous_lets_the_middle_angle_pass_90_degrees():
    # Pitch 60 -> 120 degrees: the canonical triple keeps pitch in [-90, 90] and flips yaw and
    # roll by 180 at 90; the continuous one follows the pitch through.
    pitch = np.linspace(60.5, 120.5, 61)  # not exactly 90: gimbal lock has other triples
    angles = np.stack([np.full_like(pitch, 10.0), pitch, np.full_like(pitch, -20.0)], axis=-1)
    quats = euler_to_quat(angles, "ZYX")
    canonical = quat_to_euler(quats, "ZYX")
    assert np.abs(np.diff(canonical, axis=0)).max() > 170
    np.testing.assert_allclose(euler_continuous(canonical, "ZYX"), angles, atol=1e-6)
    # Where the second triple is not allowed (a joint missing a channel) it is never used.
    kept = euler_continuous(canonical[:, None], "ZYX", flip=np.array([False]))[:, 0]
    np.testing.assert_allclose(np.cos(np.radians(kept - canonical)), 1.0, atol=1e-12)
    np.testing.assert_allclose(euler_continuous(canonical[:1], "ZYX"), canonical[:1])


def test_degrees_false_uses_radians():
    angles = random_angles(50, seed=4)
    q = euler_to_quat(np.radians(angles), "YXZ", degrees=False)
    np.testing.assert_allclose(q, euler_to_quat(angles, "YXZ"), atol=1e-15)
    radians = quat_to_euler(q[None], "YXZ", degrees=False)[0]
    np.testing.assert_allclose(radians, np.radians(quat_to_euler(q[None], "YXZ")[0]), atol=1e-12)


def test_order_is_case_insensitive_and_validated():
    angles = random_angles(5, seed=5)
    np.testing.assert_allclose(euler_to_quat(angles, "zyx"), euler_to_quat(angles, "ZYX"))
    for bad in ("ZZX", "XY", "ABC"):
        with pytest.raises(ValueError, match="Euler order"):
            euler_to_quat(angles, bad)


def test_euler_keeps_leading_shape():
    angles = np.random.default_rng(6).uniform(-180, 180, (4, 7, 3))
    q = euler_to_quat(angles, "ZYX")
    assert q.shape == (4, 7, 4)
    assert quat_to_euler(q, "ZYX").shape == (4, 7, 3)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)


def test_matrix_conversions_match_scipy():
    q = random_quats(300, seed=7).reshape(3, 100, 4)
    m = quat_to_matrix(q)
    assert m.shape == (3, 100, 3, 3)
    np.testing.assert_allclose(m.reshape(-1, 3, 3), Rotation.from_quat(q.reshape(-1, 4)).as_matrix(), atol=1e-12)
    back = matrix_to_quat(m)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-12)  # q or -q


def test_expmap_conversions_match_scipy():
    q = random_quats(300, seed=8)
    e = quat_to_expmap(q)
    np.testing.assert_allclose(e, Rotation.from_quat(q).as_rotvec(), atol=1e-12)
    assert np.linalg.norm(e, axis=-1).max() <= np.pi + 1e-12
    np.testing.assert_allclose(quat_to_matrix(expmap_to_quat(e)), quat_to_matrix(q), atol=1e-12)
    # angles beyond pi are valid input
    big = np.array([[0.0, 0.0, 1.5 * np.pi]])
    np.testing.assert_allclose(quat_to_matrix(expmap_to_quat(big)), axis_matrix("Z", np.array([-90.0])), atol=1e-12)


def angle_sweep(start: float, stop: float, n: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Rotations about a fixed tilted axis with the angle sweeping start -> stop (radians):
    the axis (3,) and quaternions (n, 4)."""
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    angle = np.linspace(start, stop, n)
    return axis, Rotation.from_rotvec(angle[:, None] * axis).as_quat()


def test_quat_to_expmap_continuous_passes_angle_pi_without_jumps():
    axis, q = angle_sweep(0.8 * np.pi, 1.2 * np.pi)
    q[1::2] *= -1  # arbitrary signs, as data often has
    plain = quat_to_expmap(q)
    assert np.linalg.norm(np.diff(plain, axis=0), axis=-1).max() > np.pi  # the jump being fixed
    smooth = quat_to_expmap_continuous(q)
    step = 0.4 * np.pi / 100
    assert np.linalg.norm(np.diff(smooth, axis=0), axis=-1).max() < 1.01 * step
    np.testing.assert_allclose(smooth, np.linspace(0.8 * np.pi, 1.2 * np.pi, 101)[:, None] * axis, atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(expmap_to_quat(smooth)), quat_to_matrix(q), atol=1e-12)


def test_quat_to_expmap_continuous_per_joint_and_small_angles():
    _, q = angle_sweep(-0.3, 0.3)  # passes the identity
    both = np.stack([q, quat_conjugate(q)], axis=1)  # (T, 2 joints, 4)
    e = quat_to_expmap_continuous(both)
    assert e.shape == (101, 2, 3)
    np.testing.assert_allclose(e[:, 0], quat_to_expmap(q), atol=1e-9)
    np.testing.assert_allclose(e[:, 1], -e[:, 0], atol=1e-9)


def test_expmap_continuous_removes_2pi_jumps():
    axis, q = angle_sweep(0.5 * np.pi, 1.5 * np.pi)
    jumpy = quat_to_expmap(q)
    smooth = expmap_continuous(jumpy)
    assert np.linalg.norm(np.diff(smooth, axis=0), axis=-1).max() < 1.01 * np.pi / 100
    np.testing.assert_allclose(quat_to_matrix(expmap_to_quat(smooth)), quat_to_matrix(q), atol=1e-12)


def test_quat_continuous_makes_consecutive_dots_positive():
    _, q = angle_sweep(0.0, 4.0)
    signs = np.random.default_rng(9).choice([-1.0, 1.0], size=(len(q), 1))
    fixed = quat_continuous(q * signs)
    assert (np.sum(fixed[1:] * fixed[:-1], axis=-1) > 0).all()
    np.testing.assert_allclose(np.abs(fixed), np.abs(q), atol=1e-15)


def test_quat_multiply_and_rotate_match_scipy():
    a, b = random_quats(200, seed=10), random_quats(200, seed=11)
    v = np.random.default_rng(12).normal(size=(200, 3))
    ra, rb = Rotation.from_quat(a), Rotation.from_quat(b)
    np.testing.assert_allclose(quat_to_matrix(quat_multiply(a, b)), (ra * rb).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(quat_rotate(a, v), ra.apply(v), atol=1e-12)
    np.testing.assert_allclose(quat_rotate(quat_multiply(a, b), v), ra.apply(rb.apply(v)), atol=1e-12)
    # broadcasting: one rotation for many vectors
    np.testing.assert_allclose(quat_rotate(a[0], v), ra[0].apply(v), atol=1e-12)


def test_quat_conjugate_inverts():
    q = random_quats(50, seed=13)
    identity = quat_multiply(q, quat_conjugate(q))
    np.testing.assert_allclose(identity, np.tile([0.0, 0.0, 0.0, 1.0], (50, 1)), atol=1e-12)


def test_middle_angle_extent_is_the_largest_middle_angle_of_each_order():
    q = expmap_to_quat(np.random.default_rng(4).normal(0, 1.2, size=(300, 5, 3)))
    extent = middle_angle_extent(q)
    assert extent.shape == (6, 5)
    for k, order in enumerate(TAIT_BRYAN_ORDERS):
        np.testing.assert_allclose(extent[k], np.abs(quat_to_euler(q, order)[..., 1]).max(axis=0), atol=1e-6)
    bend = euler_to_quat(np.array([[10.0, 89.0, -20.0]]), "ZYX")  # near ZYX's gimbal lock
    assert middle_angle_extent(bend, ("ZYX",))[0] == pytest.approx(89.0)
    assert middle_angle_extent(bend, ("YZX",))[0] < 25
    assert middle_angle_extent(q[:0]).shape == (6, 5)
    with pytest.raises(ValueError, match="proper order"):
        middle_angle_extent(q, ("ZXZ",))
