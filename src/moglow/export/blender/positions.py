"""Runs inside Blender: import a glTF or FBX file and write the world position of every bone's
head on every frame of the scene, in glTF's frame (metres, Y up), as JSON.

    blender -b --factory-startup --python positions.py -- IN.glb|IN.fbx OUT.json FPS

JSON: {"names": [J], "frame_start", "frame_end", "positions": [N][J][3]}.
"""

import json
import sys
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).parent))
from scene import empty_scene  # noqa: E402  (beside this script, not the moglow package)

source, out, fps = sys.argv[sys.argv.index("--") + 1 :]
scene = empty_scene(float(fps))
if source.lower().endswith(".fbx"):
    bpy.ops.import_scene.fbx(filepath=source)
else:
    bpy.ops.import_scene.gltf(filepath=source)
armature = next(ob for ob in scene.objects if ob.type == "ARMATURE")
start, end = (int(round(f)) for f in bpy.data.actions[0].frame_range)
names = [bone.name for bone in armature.pose.bones]
positions = []
for frame in range(start, end + 1):
    scene.frame_set(frame)
    heads = (armature.matrix_world @ bone.head for bone in armature.pose.bones)
    positions.append([[h.x, h.z, -h.y] for h in heads])  # Blender's Z up -> Y up
with open(out, "w") as f:
    json.dump({"names": names, "frame_start": start, "frame_end": end, "positions": positions}, f)
