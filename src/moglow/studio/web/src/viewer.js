// The takes in 3D side by side: three.js's BVHLoader, a stick character per take (bones drawn
// as lines, joints as spheres), a floor and an orbit camera. Every take is posed at one time t
// (seconds) given by the caller (the audio's clock), so they stay in sync with the speech.
import * as THREE from 'three';
import { BVHLoader } from 'three/addons/loaders/BVHLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { COLOURS } from './plot.js';

export class Viewer {
  constructor(container) {
    this.container = container;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xdde3e8);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 2.5));
    this.camera = new THREE.PerspectiveCamera(40, 1, 1, 10000);
    this.takes = [];
    this.error = null;
    try {
      this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
      container.appendChild(this.renderer.domElement);
      this.controls = new OrbitControls(this.camera, this.renderer.domElement);
      this.controls.addEventListener('change', () => this.draw());  // orbiting while paused redraws
    } catch (e) {
      this.renderer = null; // no WebGL here: the takes still animate, nothing is drawn
      this.error = `3D view unavailable: ${e.message}`;
    }
    new ResizeObserver(() => this.resize()).observe(container);
  }

  resize() {
    const { clientWidth: w, clientHeight: h } = this.container;
    if (!this.renderer || !w || !h) return;
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.draw();  // setSize clears the canvas: draw again, playing or not
  }

  // Draw the scene as it is posed now.
  draw() {
    if (this.renderer) this.renderer.render(this.scene, this.camera);
  }

  clear() {
    for (const take of this.takes) this.scene.remove(take.group);
    if (this.floor) this.scene.remove(this.floor);
    this.takes = [];
  }

  // Show BVH texts side by side, spaced by the figures' size, and frame them.
  show(texts) {
    this.clear();
    const loader = new BVHLoader();
    for (const [i, text] of texts.entries()) {
      const { skeleton, clip } = loader.parse(text);
      const mixer = new THREE.AnimationMixer(skeleton.bones[0]);
      mixer.clipAction(clip).play();
      this.addTake(skeleton, i, { mixer, clip });
    }
    this.setTime(0);
    this.frameTakes();
    this.setTime(0);
  }

  // One figure for a live stream's skeleton message (joints, parents, offsets), posed by pose().
  showLive(message) {
    this.clear();
    const bones = message.joints.map((name, j) => {
      const bone = new THREE.Bone();
      bone.name = name;
      bone.position.fromArray(message.offsets[j]);
      return bone;
    });
    bones.forEach((bone, j) => { if (message.parents[j] >= 0) bones[message.parents[j]].add(bone); });
    this.addTake(new THREE.Skeleton(bones), 0, { live: true, framed: false });
    this.setTime(0);
  }

  // Pose the live figure: root position [3] (BVH units) and local rotations (J * 4 quaternions x, y, z, w).
  pose(root, rotations) {
    const take = this.takes[0];
    if (!take?.live) return;
    const bones = take.skeleton.bones;
    bones[0].position.set(root[0], root[1], root[2]);
    bones.forEach((bone, j) => bone.quaternion.set(rotations[4 * j], rotations[4 * j + 1], rotations[4 * j + 2], rotations[4 * j + 3]));
    take.figure.update();
    this.scene.updateMatrixWorld(true);
    if (!take.framed) { take.framed = true; this.frameTakes(); }  // framed on the first pose: the root's place is known then
    this.draw();
  }

  addTake(skeleton, i, extra) {
    const group = new THREE.Group();
    group.add(skeleton.bones[0]);
    this.scene.add(group);
    this.takes.push({ group, skeleton, figure: stickFigure(skeleton, COLOURS[i % COLOURS.length], group), ...extra });
  }

  // Space the takes by the figures' size, lay the floor and aim the camera.
  frameTakes() {
    const box = this.figureBox();
    const size = Math.max(box.max.y - Math.min(box.min.y, 0), 1);  // the figure's height above the floor
    const middle = (box.min.y + box.max.y) / 2;  // look at the joints' middle (an upper body floats at hip height)
    for (const take of this.takes) take.figure.radius = size / 70;
    this.takes.forEach((take, i) => { take.group.position.x = (i - (this.takes.length - 1) / 2) * size * 0.9; });
    this.floor = new THREE.GridHelper(size * Math.max(3, this.takes.length + 1), 20, 0x8899aa, 0xaabbcc);
    this.floor.position.y = Math.min(box.min.y, 0);
    this.scene.add(this.floor);
    this.camera.near = size / 100;
    this.camera.far = size * 100;
    this.camera.position.set(0, middle + size * 0.25, size * (0.8 + 0.4 * this.takes.length));
    if (this.controls) { this.controls.target.set(0, middle, 0); this.controls.update(); } else this.camera.lookAt(0, middle, 0);
    this.camera.updateProjectionMatrix();
  }

  // The box around the first figure's joints, as posed now.
  figureBox() {
    const box = new THREE.Box3();
    for (const bone of this.takes[0]?.skeleton.bones || []) box.expandByPoint(bone.getWorldPosition(new THREE.Vector3()));
    return box;
  }

  // Pose every take at t seconds (held at its last frame past its end) and draw.
  setTime(t) {
    for (const take of this.takes) {
      if (take.mixer) take.mixer.setTime(Math.min(t, take.clip.duration));
      take.figure.update();
    }
    this.scene.updateMatrixWorld(true);
    this.draw();
  }

  // World positions [[x, y, z], ...] of take i's bones, as posed now (for tests and scripts).
  bonePositions(i) {
    return this.takes[i].skeleton.bones.map((b) => b.getWorldPosition(new THREE.Vector3()).toArray());
  }
}

// Lines from each bone to its parent and a sphere per joint, updated from the bones' world positions.
function stickFigure(skeleton, colour, group) {
  const bones = skeleton.bones;
  const pairs = bones.filter((b) => b.parent && b.parent.isBone);
  const geometry = new THREE.BufferGeometry();
  const positions = new Float32Array(pairs.length * 6);
  geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  const lines = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: colour }));
  lines.frustumCulled = false;
  group.add(lines);
  const joints = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 8, 6), new THREE.MeshLambertMaterial({ color: colour }), bones.length);
  joints.frustumCulled = false;
  group.add(joints);
  const inverse = new THREE.Matrix4();
  const a = new THREE.Vector3(), m = new THREE.Matrix4();
  return {
    radius: 1,
    update() {
      group.updateMatrixWorld(true);
      inverse.copy(group.matrixWorld).invert();
      const radius = this.radius;
      pairs.forEach((bone, k) => {
        a.setFromMatrixPosition(bone.matrixWorld).applyMatrix4(inverse).toArray(positions, k * 6);
        a.setFromMatrixPosition(bone.parent.matrixWorld).applyMatrix4(inverse).toArray(positions, k * 6 + 3);
      });
      bones.forEach((bone, k) => {
        a.setFromMatrixPosition(bone.matrixWorld).applyMatrix4(inverse);
        joints.setMatrixAt(k, m.makeScale(radius, radius, radius).setPosition(a));
      });
      geometry.attributes.position.needsUpdate = true;
      joints.instanceMatrix.needsUpdate = true;
    },
  };
}
