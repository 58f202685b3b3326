"""Blender reads what `moglow export` writes where moglow's forward kinematics puts it: the glTF
through Blender's glTF importer, and the FBX (written by Blender from that glTF) re-imported by
its FBX importer, every joint on every frame within 1e-3 cm. Runs Blender in background mode
(src/moglow/export/blender/positions.py); skips with the reason where Blender is missing."""

import json

import numpy as np
import pytest
from conftest import FIXTURES, ZEGGS_9J

from moglow.cli import main
from moglow.export.fbx import find_blender, run_blender
from moglow.motion.bvh import read_bvh
from moglow.motion.kinematics import forward_kinematics

TOLERANCE_CM = 1e-3


@pytest.fixture(scope="module")
def blender():
    path = find_blender()
    if path is None:
        pytest.skip("Blender is not installed (apt-get install blender python3-numpy, or set MOGLOW_BLENDER)")
    return path


def blender_error_cm(path, bvh, blender) -> float:
    """Largest distance (cm, the BVH's units) between Blender's bone heads of `path` and our FK."""
    motion = read_bvh(bvh)
    out = path.with_suffix(".json")
    run_blender("positions.py", path, out, repr(motion.fps), blender=blender)
    seen = json.loads(out.read_text())
    order = [seen["names"].index(n) for n in motion.skeleton.names]
    positions = np.array(seen["positions"])[:, order]
    assert len(positions) == motion.num_frames
    return float(np.linalg.norm(positions * 100 - forward_kinematics(motion), axis=-1).max())


@pytest.mark.parametrize("bvh", [FIXTURES / "beat_10_kieks_0_96_96_1.bvh", FIXTURES / "zeggs_pose_3.bvh"])
@pytest.mark.parametrize("suffix", [".glb", ".fbx"])
def test_blender_reads_the_export_on_our_forward_kinematics(data_dir, tmp_path, blender, bvh, suffix):
    out = tmp_path / f"take{suffix}"
    assert main(["export", str(bvh), str(out)]) == 0
    error = blender_error_cm(out, bvh, blender)
    assert error < TOLERANCE_CM, f"{bvh.name} as {suffix}: Blender differs from our FK by {error:.2e} cm"


@pytest.mark.slow
def test_a_longer_take_as_fbx(data_dir, tmp_path, blender):
    from moglow.motion.bvh import write_bvh

    take = tmp_path / "9j.bvh"
    write_bvh(read_bvh(ZEGGS_9J / "003_Neutral_2_x_1_0.bvh").slice(0, 600), take)
    assert main(["export", str(take), str(tmp_path / "9j.fbx")]) == 0
    assert blender_error_cm(tmp_path / "9j.fbx", take, blender) < TOLERANCE_CM


def test_without_blender_fbx_says_how_to_get_it_and_writes_nothing(data_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MOGLOW_BLENDER", str(tmp_path / "no-such-blender"))
    assert main(["export", str(FIXTURES / "zeggs_pose_3.bvh"), str(tmp_path / "take.fbx")]) == 2
    err = capsys.readouterr().err
    assert "take.fbx: FBX is written by Blender, which is not installed here: install it" in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
