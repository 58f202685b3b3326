// Reads a .glb or .gltf file as a three.js app does (GLTFLoader.parse, the first clip played
// by an AnimationMixer on the scene) and prints the world position of the first JOINTS nodes
// (moglow writes joint j as node j) at every STEP-th keyframe as JSON:
// {"names": [J], "frames": [N], "positions": [N][J][3], "skinned": bool}.
// Usage: node gltf_world_positions.mjs FILE JOINTS [STEP]
import { readFileSync } from 'node:fs';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { worldPositions } from './play_clip.mjs';

// node has no ProgressEvent, which three.js's FileLoader raises while it reads a .gltf's data URI
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    Object.assign(this, init);
  }
};

const [file, jointsArg, stepArg] = process.argv.slice(2);
const count = Number(jointsArg);
const step = Number(stepArg ?? 1);
const bytes = readFileSync(file);
const data = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
const gltf = await new GLTFLoader().parseAsync(file.endsWith('.gltf') ? bytes.toString('utf8') : data, '');
const joints = await Promise.all(Array.from({ length: count }, (_, i) => gltf.parser.getDependency('node', i)));
const clip = gltf.animations[0];
let skinned = false;
gltf.scene.traverse((object) => { skinned ||= object.isSkinnedMesh === true; });
const { frames, positions } = worldPositions(gltf.scene, clip, joints, step);
process.stdout.write(JSON.stringify({ names: joints.map((n) => n.name), frames, positions, skinned }));
