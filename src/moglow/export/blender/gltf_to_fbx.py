"""Runs inside Blender: import a glTF written by moglow and export it as FBX for Unity and Unreal.

    blender -b --factory-startup --python gltf_to_fbx.py -- IN.glb OUT.fbx FPS

The scene plays at the take's FPS from frame 0; the FBX has Y up and -Z forward, units scaled
into the file (Apply Scalings: FBX All, so that engines read metres without a 100x scale), no
leaf bones, and the animation baked on every frame without simplification.
"""

import sys
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).parent))
from scene import empty_scene  # noqa: E402  (beside this script, not the moglow package)

source, out, fps = sys.argv[sys.argv.index("--") + 1 :]
scene = empty_scene(float(fps))
bpy.ops.import_scene.gltf(filepath=source)
actions = list(bpy.data.actions)
if actions:
    start, end = actions[0].frame_range
    scene.frame_start, scene.frame_end = int(round(start)), int(round(end))
bpy.ops.export_scene.fbx(
    filepath=out,
    use_selection=False,
    object_types={"ARMATURE", "MESH"},
    apply_unit_scale=True,
    apply_scale_options="FBX_SCALE_ALL",
    axis_forward="-Z",
    axis_up="Y",
    add_leaf_bones=False,
    primary_bone_axis="Y",
    secondary_bone_axis="X",
    bake_anim=True,
    bake_anim_use_all_bones=True,
    bake_anim_use_nla_strips=False,
    bake_anim_use_all_actions=False,
    bake_anim_force_startend_keying=True,
    bake_anim_step=1.0,
    bake_anim_simplify_factor=0.0,
)
print(f"moglow: wrote {out} (frames {scene.frame_start}..{scene.frame_end} at {fps} fps)")
