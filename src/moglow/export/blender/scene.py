"""Runs inside Blender, imported by its sibling scripts: an empty scene at a frame rate."""

import bpy
import numpy

# Debian's Blender 3.4.1 glTF importer uses numpy.bool, which numpy 1.24 removed
if not hasattr(numpy, "bool") or numpy.bool is not bool:
    numpy.bool = bool


def empty_scene(fps: float):
    """Blender's factory scene emptied, playing at `fps` (a whole rate and its base)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = round(fps), round(fps) / fps
    return scene
