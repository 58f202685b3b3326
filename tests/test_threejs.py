"""three.js reads the BVH moglow writes where moglow's forward kinematics puts it: its
BVHLoader runs under node on the file's text (tests/js/bvh_world_positions.mjs), and every
joint's world position is compared with ours. Needs node and the `three` npm package of
tests/js (`make test` installs it with npm ci); skips with the reason otherwise."""

import json
import shutil
import subprocess

import numpy as np
import pytest
from conftest import FIXTURES, ROOT, ZEGGS_067, ZEGGS_9J

from moglow.motion.bvh import read_bvh, write_bvh
from moglow.motion.convert import convert_bvh
from moglow.motion.kinematics import forward_kinematics

JS = ROOT / "tests" / "js"
SCRIPT = JS / "bvh_world_positions.mjs"
STEP = 7  # every 7th frame: a few hundred frames per take
TOLERANCE_CM = 1e-3  # three.js keeps track values as float32 (about 1e-5 cm at 150 cm)


def threejs_positions(path) -> dict:
    """What three.js's BVHLoader and AnimationMixer make of `path` (see the .mjs script)."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: install Node.js (and npm) to read BVH files with three.js")
    if not (JS / "node_modules" / "three" / "package.json").is_file():
        pytest.skip("the three npm package is missing: run `npm ci --prefix tests/js` (make test does)")
    r = subprocess.run([node, str(SCRIPT), str(path), str(STEP)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "THREE.BVHLoader" not in r.stderr, r.stderr  # its parse errors are only logged
    return json.loads(r.stdout)


def assert_threejs_agrees(path) -> float:
    """three.js's world joint positions of `path` equal our FK of the file; returns the
    largest difference (BVH units)."""
    motion = read_bvh(path)
    seen = threejs_positions(path)
    assert seen["names"] == motion.skeleton.names  # whole names: none cut at a space
    assert seen["frames"] == list(range(0, motion.num_frames, STEP))
    ours = forward_kinematics(motion)[seen["frames"]]
    error = np.abs(np.array(seen["positions"]) - ours).max()
    assert error < TOLERANCE_CM, f"{path.name}: three.js differs from our FK by {error:.2e}"
    return error


def test_threejs_reads_a_converted_full_body_zeggs_take_standing_on_the_floor(data_dir, tmp_path):
    out = tmp_path / "067_20fps.bvh"
    source = convert_bvh(ZEGGS_067 / "067_Speech_2_x_1_0.bvh", out, fps=20)
    written = read_bvh(out).skeleton
    assert written.rotation_order(written.index("LeftForeArm")) != "ZYX" and written.rotation_order(0) == "ZYX"
    assert assert_threejs_agrees(out) < 3e-4
    feet = [source.skeleton.index(n) for n in ("LeftFoot", "RightFoot")]
    lowest = np.array(threejs_positions(out)["positions"])[:, feet, 1].min()
    assert 0 < lowest < 15  # on the floor, not 87 cm above it


def test_threejs_reads_mixed_per_joint_orders(data_dir, tmp_path):
    from synthetic_motion import near_gimbal_lock_motion

    out = tmp_path / "mixed.bvh"
    write_bvh(near_gimbal_lock_motion(), out)
    written = read_bvh(out).skeleton
    assert {written.rotation_order(j) for j in range(written.num_joints)} >= {"ZYX", "YXZ"}
    assert assert_threejs_agrees(out) < 3e-4


def test_threejs_reads_a_9_joint_zeggs_take(data_dir, tmp_path):
    out = tmp_path / "9j.bvh"
    convert_bvh(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh", out, fps=20)
    assert_threejs_agrees(out)


def test_threejs_reads_the_beat_fixture_and_names_with_spaces(data_dir, tmp_path):
    beat = read_bvh(FIXTURES / "beat_10_kieks_0_96_96_1.bvh")  # XYZ order, 120 fps
    out = tmp_path / "beat.bvh"
    write_bvh(beat, out)
    assert_threejs_agrees(out)
    spaced = read_bvh(FIXTURES / "zeggs_pose_3.bvh")
    spaced.skeleton.names[spaced.skeleton.index("LeftArm")] = "Left Arm"
    spaced.skeleton.names[spaced.skeleton.index("LeftLeg")] = "Left Leg"
    with pytest.warns(UserWarning, match="'Left Arm' -> 'Left_Arm'"):
        write_bvh(spaced, tmp_path / "spaced.bvh")
    assert_threejs_agrees(tmp_path / "spaced.bvh")


def test_threejs_reads_a_synthesized_full_body_sample(data_dir, tmp_path):
    from synthesis_checkpoints import tiny_checkpoint

    from moglow.audio import load_wav
    from moglow.synthesis import Synthesizer

    samples, rate = load_wav(ZEGGS_067 / "067_Speech_2_x_1_0.wav")
    synth = Synthesizer(tiny_checkpoint("full"))
    take = synth.synthesize((samples[: 6 * rate], rate), seed=3)[0]
    out = tmp_path / "sample.bvh"
    write_bvh(take, out)
    assert_threejs_agrees(out)
