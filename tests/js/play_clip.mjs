// Plays a three.js AnimationClip on `root` once with an AnimationMixer and returns the world
// position of each of `joints` at every `step`-th keyframe, set exactly on the keyframe:
// {frames: [N], positions: [N][J][3]}.
import { AnimationMixer, LoopOnce, Vector3 } from 'three';

export function worldPositions(root, clip, joints, step) {
  const times = clip.tracks[0].times; // the keyframe times as three.js stores them (float32)
  const mixer = new AnimationMixer(root);
  const action = mixer.clipAction(clip);
  action.setLoop(LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  const frames = [];
  const positions = [];
  const world = new Vector3();
  for (let i = 0; i < times.length; i += step) {
    mixer.setTime(times[i]);
    root.updateMatrixWorld(true);
    frames.push(i);
    positions.push(joints.map((joint) => joint.getWorldPosition(world).toArray()));
  }
  return { frames, positions };
}
