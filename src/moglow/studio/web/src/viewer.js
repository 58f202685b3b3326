// The takes in 3D side by side: three.js's BVHLoader, a solid figure per take (capsules for the
// trunk, limbs and fingers, sized as moglow render's body: radii in shoulder widths; a head and
// hands), a floor under the lowest point of the take, each take's label under it, and an orbit
// camera that follows the figures as they walk. Every take is posed at one time t (seconds)
// given by the caller (the audio's clock), so they stay in sync with the speech.
import * as THREE from 'three';
import { BVHLoader } from 'three/addons/loaders/BVHLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { COLOURS } from './plot.js';

export class Viewer {
  constructor(container) {
    this.container = container;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xdde3e8);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 2.0));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(1, 2, 3);
    this.scene.add(sun);
    this.labels = container.querySelector('#labels') || container.appendChild(document.createElement('div'));
    this.center = new THREE.Vector3();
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
    this.placeLabels();
  }

  clear() {
    for (const take of this.takes) this.scene.remove(take.group);
    if (this.floor) this.scene.remove(this.floor);
    this.takes = [];
    this.labels.innerHTML = '';
  }

  // A label under each figure (texts in take order).
  setLabels(texts) {
    this.labels.innerHTML = '';
    this.takes.forEach((take, i) => {
      const label = document.createElement('div');
      label.className = 'take-label';
      label.textContent = texts[i] ?? '';
      take.label = label;
      this.labels.appendChild(label);
    });
    this.placeLabels();
  }

  // Screen pixels (x, y from the view's top left) of a world point.
  toScreen(point) {
    const p = point.clone().project(this.camera);
    return [(p.x + 1) / 2 * this.container.clientWidth, (1 - p.y) / 2 * this.container.clientHeight, p.z];
  }

  // Each label centred under its figure: at the floor below the figure's root.
  placeLabels() {
    for (const take of this.takes) {
      if (!take.label) continue;
      const root = take.skeleton.bones[0].getWorldPosition(new THREE.Vector3());
      root.y = this.floorY ?? 0;
      const [x, y, z] = this.toScreen(root);
      take.label.style.transform = `translate(${x}px, ${y + 4}px) translate(-50%, 0)`;
      take.label.hidden = !(z < 1);
    }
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
    this.followFigures();
    this.draw();
  }

  addTake(skeleton, i, extra) {
    const group = new THREE.Group();
    group.add(skeleton.bones[0]);
    this.scene.add(group);
    this.takes.push({ group, skeleton, figure: solidFigure(skeleton, COLOURS[i % COLOURS.length], group), ...extra });
  }

  // Space the takes by the figures' size, lay the floor under the take's lowest point (over its
  // whole length: an upper body's hips rest on it), and aim the camera, which then follows the
  // figures' middle on the floor as they walk (followFigures).
  frameTakes() {
    const box = this.figureBox();
    const scale = this.takes[0]?.figure.scale || 1;
    const size = Math.max(box.max.y - box.min.y, 3 * scale, 1);  // the figure's height
    this.takes.forEach((take, i) => { take.group.position.x = (i - (this.takes.length - 1) / 2) * Math.max(size * 0.6, 3 * scale); });
    const { lowest, extent } = this.takeExtent();
    this.floorY = lowest - (this.takes[0]?.figure.lowestRadius || 0);
    this.floor = new THREE.GridHelper(extent + size * Math.max(3, this.takes.length + 1), 20, 0x8899aa, 0xaabbcc);
    this.floor.position.y = this.floorY;
    this.scene.add(this.floor);
    this.scene.updateMatrixWorld(true);
    const middle = (this.floorY + box.max.y) / 2;
    const center = this.figuresCenter();
    this.center.copy(center);
    this.camera.near = size / 100;
    this.camera.far = size * 100 + extent * 4;
    this.camera.position.set(center.x, middle + size * 0.15, center.z + size * (1.3 + 0.35 * this.takes.length));
    if (this.controls) { this.controls.target.set(center.x, middle, center.z); this.controls.update(); } else this.camera.lookAt(center.x, middle, center.z);
    this.camera.updateProjectionMatrix();
  }

  // The lowest joint over the take (sampled) and the largest distance its root travels on the floor.
  takeExtent() {
    let lowest = Infinity, extent = 0;
    for (const take of this.takes) {
      const duration = take.clip ? take.clip.duration : 0;
      const start = take.skeleton.bones[0].getWorldPosition(new THREE.Vector3());
      for (let k = 0; k <= (take.clip ? 40 : 0); k++) {
        if (take.mixer) take.mixer.setTime((k / 40) * duration);
        take.group.updateMatrixWorld(true);
        for (const bone of take.skeleton.bones) lowest = Math.min(lowest, bone.getWorldPosition(new THREE.Vector3()).y);
        const root = take.skeleton.bones[0].getWorldPosition(new THREE.Vector3());
        extent = Math.max(extent, 2 * Math.hypot(root.x - start.x, root.z - start.z));
      }
      if (take.mixer) take.mixer.setTime(0);
    }
    if (this.takes.some((take) => take.live)) extent = Math.max(extent, 20 * (this.takes[0].figure.scale || 1) * 5);
    return { lowest: Number.isFinite(lowest) ? lowest : 0, extent };
  }

  // The middle of the figures' roots on the floor (world).
  figuresCenter() {
    const center = new THREE.Vector3();
    for (const take of this.takes) center.add(take.skeleton.bones[0].getWorldPosition(new THREE.Vector3()));
    center.divideScalar(Math.max(this.takes.length, 1));
    center.y = 0;
    return center;
  }

  // Move the camera and its target with the figures (walking FB-C and FB-U takes stay in view;
  // the user's orbit is kept).
  followFigures() {
    if (!this.takes.length) return;
    const center = this.figuresCenter();
    const delta = center.clone().sub(this.center);
    if (delta.lengthSq() === 0) return;
    this.center.copy(center);
    this.camera.position.add(delta);
    if (this.controls) { this.controls.target.add(delta); this.controls.update(); }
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
    this.followFigures();
    this.draw();
  }

  // Screen pixels [[x, y, depth], ...] of take i's bones (depth < 1: in front of the camera's far plane; > -1 beyond its near plane).
  screenPositions(i) {
    return this.takes[i].skeleton.bones.map((b) => this.toScreen(b.getWorldPosition(new THREE.Vector3())));
  }

  // Take i's figure parts: [{kind, name, radius}] (capsules, head, hands).
  figureParts(i) {
    return this.takes[i].figure.parts.map(({ kind, name, radius }) => ({ kind, name, radius }));
  }

  // World positions [[x, y, z], ...] of take i's bones, as posed now (for tests and scripts).
  bonePositions(i) {
    return this.takes[i].skeleton.bones.map((b) => b.getWorldPosition(new THREE.Vector3()).toArray());
  }
}

// The parts of a solid figure, as moglow render draws a body: radii in shoulder widths.
export const RADIUS = { torso: 0.24, neck: 0.13, arm: 0.12, leg: 0.15, foot: 0.1, hand: 0.13, palm: 0.06, finger: 0.028, head: 0.4 };
const FINGER = /thumb|index|middle|ring|pinky|little|finger/i;
const LEG = /leg|thigh|knee|shin|calf|femur|upleg/i;
const FOOT = /foot|toe|ankle/i;
const SIDED = /left|right|^l[_.]|^r[_.]|^l(?=[A-Z])|^r(?=[A-Z])|[_.]l$|[_.]r$/i;

function kindOf(bone, isHand) {
  const name = bone.name;
  if (FINGER.test(name)) return isHand(bone.parent) ? 'palm' : 'finger';
  if (isHand(bone.parent)) return 'palm';
  if (FOOT.test(name)) return 'foot';
  if (LEG.test(name) || LEG.test(bone.parent.name)) return 'leg';
  if (/neck|head/i.test(name)) return 'neck';
  if (SIDED.test(name) && !/shoulder|clavicle|collar/i.test(name)) return 'arm';
  return 'torso';
}

// Capsules from each bone to its parent (zero-length helper bones and end sites skipped), a head
// sphere above the Head joint and a hand blob at each hand; posed from the bones' world matrices.
function solidFigure(skeleton, colour, group) {
  const bones = skeleton.bones.filter((b) => b.name !== 'ENDSITE');
  group.updateMatrixWorld(true);
  const world = (b) => b.getWorldPosition(new THREE.Vector3());
  const hands = bones.filter((b) => /hand$|wrist$/i.test(b.name) && !FINGER.test(b.name));
  const isHand = (b) => hands.includes(b);
  const arms = hands.map((h) => h.parent?.parent).filter(Boolean);
  const extent = new THREE.Box3().setFromPoints(bones.map(world)).getSize(new THREE.Vector3());
  const scale = (arms.length === 2 ? world(arms[0]).distanceTo(world(arms[1])) : 0) || 0.15 * Math.max(extent.x, extent.y, extent.z) || 1;
  const material = new THREE.MeshLambertMaterial({ color: colour });
  const skin = new THREE.MeshLambertMaterial({ color: new THREE.Color(colour).lerp(new THREE.Color(0xffffff), 0.35) });
  const parts = [];
  const add = (mesh, part) => { mesh.frustumCulled = false; group.add(mesh); parts.push({ mesh, ...part }); };
  for (const bone of bones) {
    if (!bone.parent?.isBone) continue;
    const length = bone.position.length();
    if (length < 0.02 * scale) continue;
    const kind = kindOf(bone, isHand);
    const radius = kind === 'finger' || kind === 'palm' ? Math.min(RADIUS[kind] * scale, 0.3 * length) : RADIUS[kind] * scale;
    const geometry = new THREE.CapsuleGeometry(radius, length, 3, 12);
    add(new THREE.Mesh(geometry, kind === 'finger' || kind === 'palm' ? skin : material), { kind, name: bone.name, radius, from: bone.parent, to: bone });
  }
  const head = bones.find((b) => /^head$|head$/i.test(b.name) && !/end|top|site/i.test(b.name));
  // the head: above the Head joint, or (a skeleton without one) above the top of the spine, between the arms
  const top = head || commonAncestor(arms[0], arms[1]);
  if (top) add(new THREE.Mesh(new THREE.SphereGeometry(RADIUS.head * scale, 20, 14), skin), { kind: 'head', name: top.name, radius: RADIUS.head * scale, at: top, lift: head ? 0.9 : 1.9 });
  for (const hand of hands) {
    if (bones.some((b) => b.parent === hand && FINGER.test(b.name))) continue;  // fingers drawn: no blob
    add(new THREE.Mesh(new THREE.SphereGeometry(RADIUS.hand * scale, 12, 8), skin), { kind: 'hand', name: hand.name, radius: RADIUS.hand * scale, at: hand });
  }
  const inverse = new THREE.Matrix4(), a = new THREE.Vector3(), b = new THREE.Vector3(), up = new THREE.Vector3(0, 1, 0);
  const lowest = parts.filter((p) => p.kind === 'foot' || p.kind === 'leg');
  return {
    scale,
    parts,
    lowestRadius: (lowest.length ? RADIUS.foot : RADIUS.torso) * scale,  // what rests on the floor: feet, or a torso's hips
    update() {
      group.updateMatrixWorld(true);
      inverse.copy(group.matrixWorld).invert();
      for (const part of parts) {
        if (part.at) {
          a.setFromMatrixPosition(part.at.matrixWorld).applyMatrix4(inverse);
          if (part.kind === 'head') {  // above the head joint, along the neck
            b.setFromMatrixPosition(part.at.parent.matrixWorld).applyMatrix4(inverse);
            const along = a.clone().sub(b);
            a.add(along.lengthSq() > 0 ? along.normalize().multiplyScalar(part.lift * part.radius) : up.clone().multiplyScalar(part.lift * part.radius));
          }
          part.mesh.position.copy(a);
          continue;
        }
        a.setFromMatrixPosition(part.to.matrixWorld).applyMatrix4(inverse);
        b.setFromMatrixPosition(part.from.matrixWorld).applyMatrix4(inverse);
        part.mesh.position.copy(a).add(b).multiplyScalar(0.5);
        const direction = a.sub(b);
        if (direction.lengthSq() > 0) part.mesh.quaternion.setFromUnitVectors(up, direction.normalize());
      }
    },
  };
}

// The nearest bone above both a and b (null without both).
function commonAncestor(a, b) {
  if (!a || !b) return null;
  const above = new Set();
  for (let x = a; x?.isBone; x = x.parent) above.add(x);
  for (let x = b; x?.isBone; x = x.parent) if (above.has(x)) return x;
  return null;
}
