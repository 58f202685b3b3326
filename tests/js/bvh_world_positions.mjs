// Reads a BVH file as a three.js app does (BVHLoader.parse on the file's text, the clip
// played by an AnimationMixer on the root bone) and prints the world position of every
// joint (End Sites left out) at every STEP-th frame as JSON:
// {"names": [J], "frames": [N], "positions": [N][J][3]}.
// Usage: node bvh_world_positions.mjs FILE.bvh [STEP]
import { readFileSync } from 'node:fs';
import { BVHLoader } from 'three/addons/loaders/BVHLoader.js';
import { worldPositions } from './play_clip.mjs';

const [file, stepArg] = process.argv.slice(2);
const step = Number(stepArg ?? 1);
const text = readFileSync(file, 'utf8');
const { skeleton, clip } = new BVHLoader().parse(text);
const root = skeleton.bones[0];
const joints = skeleton.bones.filter((bone) => bone.name !== 'ENDSITE');
const { frames, positions } = worldPositions(root, clip, joints, step);
process.stdout.write(JSON.stringify({ names: joints.map((b) => b.name), frames, positions }));
