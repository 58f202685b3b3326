"""Takes for engines and other characters: glTF 2.0 (`gltf`), FBX through Blender (`fbx`), and
the file-level retargeting command. Knows nothing of torch."""
