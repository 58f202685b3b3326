"""glTF export (issue 26): the Khronos glTF-Validator finds nothing wrong with what we write, and
three.js's GLTFLoader plays it with every joint where moglow's forward kinematics puts it, on
every frame. Both run under node from tests/js (`npm ci --prefix tests/js`; make test does) and
skip with the reason where node or the packages are missing."""

import json
import shutil
import subprocess

import numpy as np
import pytest
from conftest import FIXTURES, ROOT, ZEGGS_067, ZEGGS_9J

from moglow.errors import ExportError
from moglow.export.gltf import read_gltf_skeleton, write_gltf
from moglow.motion.bvh import read_bvh
from moglow.motion.kinematics import forward_kinematics
from moglow.motion.rotations import quat_rotate
from moglow.motion.skeleton import Motion

JS = ROOT / "tests" / "js"
TOLERANCE_CM = 1e-3


def node_script(script: str, *args) -> dict:
    """Run tests/js/SCRIPT under node with `args`; its JSON output."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: install Node.js (and npm) to check glTF files")
    for package in ("three", "gltf-validator"):
        if not (JS / "node_modules" / package / "package.json").is_file():
            pytest.skip(f"the {package} npm package is missing: run `npm ci --prefix tests/js` (make test does)")
    r = subprocess.run([node, str(JS / script), *map(str, args)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def assert_valid(path) -> dict:
    report = node_script("gltf_validate.mjs", path)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    return report


def threejs_error_cm(motion: Motion, path, frame) -> float:
    """Largest distance (BVH units) between three.js's joints in `path` and our FK of `motion`,
    on every frame; `frame`: the GltfFrame it was written with."""
    seen = node_script("gltf_world_positions.mjs", path, motion.skeleton.num_joints, 1)
    assert seen["frames"] == list(range(motion.num_frames))
    back = quat_rotate(frame.turn * [-1, -1, -1, 1], np.array(seen["positions"]) / frame.scale)  # to the BVH's frame
    return float(np.linalg.norm(back - forward_kinematics(motion), axis=-1).max())


@pytest.mark.parametrize(
    "source, frames, unit_scale",
    [
        (ZEGGS_067 / "067_Speech_2_x_1_0.bvh", slice(0, 400), 0.01),  # 75 joints, ZYX, cm
        (ZEGGS_9J / "003_Neutral_2_x_1_0.bvh", slice(0, 600), 0.01),  # 9 joints, mean-pose rest
        (FIXTURES / "beat_10_kieks_0_96_96_1.bvh", slice(None), 0.01),  # XYZ order, 120 fps
    ],
)
def test_glb_is_valid_and_threejs_plays_it_on_our_forward_kinematics(data_dir, tmp_path, source, frames, unit_scale):
    motion = read_bvh(source)
    motion = motion.slice(frames.start or 0, frames.stop or motion.num_frames)
    out = tmp_path / "take.glb"
    frame = write_gltf(motion, out)
    assert frame.scale == unit_scale and frame.up == "+Y"
    assert_valid(out)
    error = threejs_error_cm(motion, out, frame)
    assert error < TOLERANCE_CM, f"{source.name}: three.js differs from our FK by {error:.2e} cm"
    assert node_script("gltf_world_positions.mjs", out, 1, 1000)["skinned"]  # the capsule figure


def test_gltf_json_without_mesh_is_valid_and_agrees(data_dir, tmp_path):
    motion = read_bvh(FIXTURES / "zeggs_pose_3.bvh")
    out = tmp_path / "take.gltf"
    frame = write_gltf(motion, out, mesh="none")
    assert out.read_text().lstrip().startswith("{")
    report = assert_valid(out)
    assert {m["code"] for m in report["messages"]} <= {"NODE_EMPTY"}  # leaf joints without a mesh: infos
    assert threejs_error_cm(motion, out, frame) < TOLERANCE_CM
    assert not node_script("gltf_world_positions.mjs", out, 1, 1000)["skinned"]


def test_a_z_up_take_in_metres_is_turned_to_y_up(data_dir, tmp_path):
    source = read_bvh(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh").slice(0, 100)
    turn = np.array([np.sqrt(0.5), 0, 0, np.sqrt(0.5)])  # +Y -> +Z: the take as Blender exports it
    from moglow.motion.rotations import quat_multiply

    z_up = Motion(
        source.skeleton.subset(list(range(source.skeleton.num_joints))),
        source.fps,
        quat_multiply(quat_multiply(turn, source.rotations), turn * [-1, -1, -1, 1]),
        quat_rotate(turn, source.positions) * 0.01,
    )
    z_up.skeleton.offsets = quat_rotate(turn, z_up.skeleton.offsets) * 0.01
    out = tmp_path / "z.glb"
    frame = write_gltf(z_up, out)
    assert frame.up == "+Z" and frame.units == "m"
    assert_valid(out)
    seen = np.array(node_script("gltf_world_positions.mjs", out, 9, 1)["positions"])
    np.testing.assert_allclose(seen, forward_kinematics(source) * 0.01, atol=1e-5)  # metres, Y up again


def test_the_skeleton_reads_back_from_the_glb_at_its_rest_in_metres(data_dir, tmp_path):
    motion = read_bvh(FIXTURES / "beat_10_kieks_0_96_96_1.bvh")
    write_gltf(motion, tmp_path / "beat.glb")
    back = read_gltf_skeleton(tmp_path / "beat.glb")
    assert back.skeleton.names == motion.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, motion.skeleton.parents)
    rest = forward_kinematics(Motion.rest(motion.skeleton, 1, 30))
    np.testing.assert_allclose(forward_kinematics(back), rest * 0.01, atol=1e-7)


def test_bad_requests_name_the_problem_and_write_nothing(data_dir, tmp_path):
    motion = read_bvh(FIXTURES / "zeggs_pose_3.bvh")
    with pytest.raises(ExportError, match=r"\.glb \(binary\) or \.gltf"):
        write_gltf(motion, tmp_path / "take.obj")
    with pytest.raises(ExportError, match="mesh=cubes"):
        write_gltf(motion, tmp_path / "take.glb", mesh="cubes")
    with pytest.raises(ExportError, match="units=furlongs"):
        write_gltf(motion, tmp_path / "take.glb", units="furlongs")
    with pytest.raises(ExportError, match="no frames"):
        write_gltf(motion.slice(0, 0), tmp_path / "take.glb")
    (tmp_path / "broken.glb").write_bytes(b"glTF nonsense")
    with pytest.raises(ExportError, match="broken.glb: cannot be read as glTF"):
        read_gltf_skeleton(tmp_path / "broken.glb")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.glb"]


def test_moglow_export_writes_a_glb_and_refuses_other_suffixes(data_dir, tmp_path, capsys):
    from moglow.cli import main

    out = tmp_path / "take.glb"
    assert main(["export", str(FIXTURES / "zeggs_pose_3.bvh"), str(out), "--mesh", "none"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert_valid(out)
    assert main(["export", str(FIXTURES / "zeggs_pose_3.bvh"), str(tmp_path / "take.obj")]) == 2
    err = capsys.readouterr().err
    assert "take.obj: export writes .glb, .gltf or .fbx" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.glb"]


def test_synthesize_format_bvh_glb_writes_both_for_every_sample(data_dir, tmp_path, monkeypatch):
    from synthesis_checkpoints import TAKE_9J, tiny_checkpoint

    from moglow.cli import main
    from moglow.formats.checkpoint import save_checkpoint

    ckpt = tiny_checkpoint("upper")
    path = save_checkpoint(
        tmp_path / "best.pt",
        ckpt.model,
        ckpt.pipeline.to_dict(),
        ckpt.speech_config.to_dict(),
        ckpt.style,
        ckpt.train_config,
        step=1,
    )
    import soundfile

    from moglow.audio import load_wav

    samples, rate = load_wav(TAKE_9J.with_suffix(".wav"))
    soundfile.write(tmp_path / "speech.wav", samples[: 3 * rate], rate)
    out = tmp_path / "takes"
    argv = ["synthesize", str(path), str(tmp_path / "speech.wav"), "--out", str(out), "--samples", "2"]
    assert main([*argv, "--format", "bvh,glb"]) == 0
    for i in range(2):
        take = read_bvh(out / f"sample_{i:03d}.bvh")
        frame = write_gltf(take, tmp_path / "again.glb")  # what export makes of the BVH
        assert_valid(out / f"sample_{i:03d}.glb")
        assert threejs_error_cm(take, out / f"sample_{i:03d}.glb", frame) < TOLERANCE_CM
    monkeypatch.setenv("MOGLOW_BLENDER", str(tmp_path / "no-such-blender"))
    assert main([*argv[:4], str(tmp_path / "fbx"), "--format", "bvh,fbx"]) == 2
    assert main([*argv[:4], str(tmp_path / "obj"), "--format", "obj"]) == 2
    assert not (tmp_path / "fbx").exists() and not (tmp_path / "obj").exists()
