"""Scripts that run inside Blender (`blender -b --python SCRIPT -- ARGS`), not imported by moglow."""
