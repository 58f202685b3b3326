"""FBX through Blender: the take is written as glTF, imported by Blender in background mode and
exported with its FBX exporter (`blender/gltf_to_fbx.py`: Y up, -Z forward, FBX All scaling,
no leaf bones, the animation baked on every frame). Blender is found as `blender` on the PATH
or at $MOGLOW_BLENDER."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from moglow.errors import ExportError
from moglow.export.gltf import write_gltf
from moglow.formats.atomic import writing
from moglow.motion.skeleton import Motion

SCRIPTS = Path(__file__).with_name("blender")
NO_BLENDER = (
    "FBX is written by Blender, which is not installed here: install it (Debian/Ubuntu: apt-get install "
    "blender python3-numpy; or blender.org) so that `blender` is on the PATH, or point MOGLOW_BLENDER at it; "
    "or export .glb, which Unity, Unreal, Godot and Blender import as well"
)


def find_blender() -> str | None:
    """The Blender executable: $MOGLOW_BLENDER, else `blender` on the PATH; None if neither."""
    return shutil.which(os.environ.get("MOGLOW_BLENDER", "blender"))


def run_blender(script: str, *args, blender: str | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run SCRIPTS/`script` in background Blender with `args`; ExportError with Blender's last
    words when it fails."""
    blender = blender or find_blender()
    if blender is None:
        raise ExportError(NO_BLENDER)
    command = [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(SCRIPTS / script)]
    r = subprocess.run([*command, "--", *map(str, args)], capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-6:])
        raise ExportError(f"Blender ({blender}) failed running {script} on {args[0]}:\n{tail}")
    return r


def write_fbx(
    motion: Motion,
    path: str | os.PathLike,
    mesh: str = "capsules",
    units: str | None = None,
    blender: str | None = None,
) -> Path:
    """Write `motion` to `path` (.fbx) through Blender, atomically: the FBX appears complete or
    not at all. ExportError saying how to get Blender where it is missing."""
    path = Path(path)
    if path.suffix.lower() != ".fbx":
        raise ExportError(f"{path}: an FBX file ends in .fbx")
    blender = blender or find_blender()
    if blender is None:
        raise ExportError(f"{path}: {NO_BLENDER}")
    with writing(path, f"; {path.name} is as it was before"):
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as folder:
            glb, fbx = Path(folder) / "take.glb", Path(folder) / path.name
            write_gltf(motion, glb, mesh=mesh, units=units, source=str(path))
            run_blender("gltf_to_fbx.py", glb, fbx, repr(float(motion.fps)), blender=blender)
            if not fbx.is_file():
                raise ExportError(f"{path}: Blender ran but wrote no FBX")
            os.replace(fbx, path)
    return path
