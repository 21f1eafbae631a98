// The 3D view of the hand (three.js): the estimate from the spools solid, the commanded pose
// as a translucent ghost, tendons as coloured strings through their routing points, the
// keyboard under the hand as key boxes, orbit and zoom (OrbitControls), and fingertip drag:
// pick a fingertip, drag it on the plane through it facing the camera.
//
// Coordinates are the hand's base frame as sent (mm, right-handed, +z dorsal), with the
// camera's up along +z, so no point is converted.

import * as THREE from 'three';
import { OrbitControls } from './vendor/three/OrbitControls.js';

const BONE_RADIUS_MM = 3.2;
const JOINT_RADIUS_MM = 4.2;
const TIP_RADIUS_MM = 4.6;
const PICK_RADIUS_MM = 10;
const KEY_DEPTH_MM = 5;
// The ghost of a chain is drawn only where the command is this far from the estimate.
const GHOST_MIN_MM = 1;

const KEY_COLORS = {
  idle: 0xf5f5f2,
  target: 0xffc83d,
  pressed: 0x3fb950,
  unreachable: 0xe5534b,
};

/** Whether this browser can give the page a WebGL context. */
export function webglAvailable() {
  try {
    const c = document.createElement('canvas');
    return !!(c.getContext('webgl2') || c.getContext('webgl'));
  } catch {
    return false;
  }
}

const UP = new THREE.Vector3(0, 1, 0);

/** Places a unit cylinder (along +y, height 1) from `a` to `b`. */
function placeCylinder(mesh, a, b, radius) {
  const dir = new THREE.Vector3().subVectors(b, a);
  const len = dir.length();
  mesh.visible = len > 1e-6;
  if (!mesh.visible) return;
  mesh.position.copy(a).addScaledVector(dir, 0.5);
  mesh.quaternion.setFromUnitVectors(UP, dir.multiplyScalar(1 / len));
  mesh.scale.set(radius, len, radius);
}

/** One drawing of the hand's bones (solid or ghost), rebuilt when the point counts change. */
class Skeleton {
  constructor(parent, materials, pickable) {
    this.group = new THREE.Group();
    parent.add(this.group);
    this.materials = materials;
    this.pickable = pickable;
    this.shape = '';
    this.chains = [];
    this.sphere = new THREE.SphereGeometry(1, 20, 14);
    this.cylinder = new THREE.CylinderGeometry(1, 1, 1, 16);
  }

  /** Draws `chains`; with `unlessNear`, a chain within 1 mm of it everywhere is hidden (the
   * ghost shows only where the command and the estimate differ). */
  update(chains, unlessNear = null) {
    const shape = chains.map((c) => c.length).join(',');
    if (shape !== this.shape) this.rebuild(chains);
    chains.forEach((pts, ci) => {
      const c = this.chains[ci];
      const other = unlessNear?.[ci];
      const same = other && other.length === pts.length &&
        pts.every((p, i) => Math.hypot(p[0] - other[i][0], p[1] - other[i][1], p[2] - other[i][2]) < GHOST_MIN_MM);
      c.group.visible = !same;
      if (same) return;
      const v = pts.map((p) => new THREE.Vector3(p[0], p[1], p[2]));
      v.forEach((p, i) => {
        c.joints[i].position.copy(p);
        if (i > 0) placeCylinder(c.bones[i - 1], v[i - 1], p, BONE_RADIUS_MM);
      });
      if (c.pick) c.pick.position.copy(v[v.length - 1]);
    });
  }

  rebuild(chains) {
    this.group.clear();
    this.shape = chains.map((c) => c.length).join(',');
    this.chains = chains.map((pts, ci) => {
      const group = new THREE.Group();
      this.group.add(group);
      const joints = pts.map((_, i) => {
        const tip = i === pts.length - 1;
        const m = new THREE.Mesh(this.sphere, tip ? this.materials.tip : this.materials.joint);
        const r = tip ? TIP_RADIUS_MM : i === 0 ? BONE_RADIUS_MM : JOINT_RADIUS_MM;
        m.scale.setScalar(r);
        group.add(m);
        return m;
      });
      const bones = pts.slice(1).map(() => {
        const m = new THREE.Mesh(this.cylinder, this.materials.bone);
        group.add(m);
        return m;
      });
      let pick = null;
      if (this.pickable && pts.length > 0) {
        pick = new THREE.Mesh(this.sphere, new THREE.MeshBasicMaterial({ visible: false }));
        pick.scale.setScalar(PICK_RADIUS_MM);
        pick.userData.chain = ci;
        group.add(pick);
      }
      return { group, joints, bones, pick };
    });
  }

  pickTargets() {
    return this.chains.map((c) => c.pick).filter(Boolean);
  }
}

/** The 2D convex hull (in x, y) of points, counter-clockwise. */
function hullXY(points) {
  const p = [...points].sort((a, b) => a.x - b.x || a.y - b.y);
  if (p.length < 3) return p;
  const cross = (o, a, b) => (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
  const lower = [], upper = [];
  for (const q of p) {
    while (lower.length >= 2 && cross(lower.at(-2), lower.at(-1), q) <= 0) lower.pop();
    lower.push(q);
  }
  for (const q of p.reverse()) {
    while (upper.length >= 2 && cross(upper.at(-2), upper.at(-1), q) <= 0) upper.pop();
    upper.push(q);
  }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}

/** The palm: a plate through the fingers' bases and knuckles and the thumb's base (the
 * message has no palm of its own; this is only a visual cue). */
class Palm {
  constructor(parent, names) {
    this.names = names;
    this.capacity = 40;
    this.geom = new THREE.BufferGeometry();
    this.geom.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * (this.capacity + 1)), 3));
    const index = [];
    for (let i = 1; i <= this.capacity; i++) index.push(0, i, i % this.capacity + 1);
    this.geom.setIndex(index);
    this.mesh = new THREE.Mesh(this.geom, new THREE.MeshStandardMaterial({
      color: 0xe6d8c0, roughness: 0.7, side: THREE.DoubleSide, transparent: true, opacity: 0.85,
    }));
    parent.add(this.mesh);
  }

  update(chains) {
    const pts = [];
    chains.forEach((c, ci) => {
      const name = this.names[ci];
      if (name === 'wrist' || c.length < 2) return;
      pts.push(new THREE.Vector3(...c[0]));
      if (name !== 'thumb') pts.push(new THREE.Vector3(...c[1]));
    });
    const hull = hullXY(pts).slice(0, this.capacity);
    this.mesh.visible = hull.length >= 3;
    if (!this.mesh.visible) return;
    const pos = this.geom.getAttribute('position');
    const c = hull.reduce((a, p) => a.add(p), new THREE.Vector3()).multiplyScalar(1 / hull.length);
    pos.setXYZ(0, c.x, c.y, c.z);
    // Unused fan slots repeat the last hull point (degenerate triangles).
    for (let i = 0; i < this.capacity; i++) {
      const p = hull[Math.min(i, hull.length - 1)];
      pos.setXYZ(i + 1, p.x, p.y, p.z);
    }
    // Close the fan: the last slot's triangle goes back to the first hull point.
    pos.needsUpdate = true;
    this.geom.computeVertexNormals();
    this.geom.computeBoundingSphere();
  }
}

/** A label texture for a key top. */
function keyTexture(caption) {
  const c = document.createElement('canvas');
  c.width = 64;
  c.height = 64;
  const g = c.getContext('2d');
  g.fillStyle = '#ffffff';
  g.fillRect(0, 0, 64, 64);
  g.fillStyle = '#333';
  g.font = caption.length > 2 ? 'bold 16px sans-serif' : 'bold 30px sans-serif';
  g.textAlign = 'center';
  g.textBaseline = 'middle';
  g.fillText(caption, 32, 34);
  const t = new THREE.CanvasTexture(c);
  t.colorSpace = THREE.SRGBColorSpace;
  return t;
}

export class View3D {
  /**
   * `hello`: the server's hello; `colors`: a CSS colour per tendon; `caption(label)`: a key's
   * caption; `onDrag(chain, target_mm, done)`: a fingertip dragged to a point; `maxFps`: the
   * most frames drawn per second.
   */
  constructor(container, hello, { colors, caption, onDrag, maxFps = 30 }) {
    this.container = container;
    this.onDrag = onDrag;
    this.enabled = true;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.domElement.id = 'view3d-canvas';
    container.replaceChildren(this.renderer.domElement);

    const scene = new THREE.Scene();
    scene.background = new THREE.Color(0xe9edf2);
    this.scene = scene;
    scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(-150, -200, 400);
    scene.add(sun);

    this.camera = new THREE.PerspectiveCamera(40, 1, 1, 5000);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.addEventListener('change', () => this.dirty = true);

    this.solid = new Skeleton(scene, {
      bone: new THREE.MeshStandardMaterial({ color: 0xe6d8c0, roughness: 0.55 }),
      joint: new THREE.MeshStandardMaterial({ color: 0xc9ae86, roughness: 0.5 }),
      tip: new THREE.MeshStandardMaterial({ color: 0xd9534f, roughness: 0.4 }),
    }, true);
    const ghost = new THREE.MeshStandardMaterial({
      color: 0x2f7bff, transparent: true, opacity: 0.3, depthWrite: false, roughness: 0.6,
    });
    this.ghost = new Skeleton(scene, { bone: ghost, joint: ghost, tip: ghost }, false);
    this.palm = new Palm(scene, hello.hand.chains.map((c) => c.name));

    this.tendons = hello.hand.tendons.map((t, i) => {
      const geom = new THREE.BufferGeometry();
      const solidMat = new THREE.LineBasicMaterial({ color: colors[i] });
      const slackMat = new THREE.LineDashedMaterial({ color: colors[i], dashSize: 2.5, gapSize: 2, transparent: true, opacity: 0.55 });
      const line = new THREE.Line(geom, solidMat);
      line.renderOrder = 2;
      scene.add(line);
      return { line, geom, solidMat, slackMat, capacity: 0 };
    });

    this.keys = new Map();
    this.keyGroup = new THREE.Group();
    scene.add(this.keyGroup);
    const keyBox = new THREE.BoxGeometry(1, 1, 1);
    const edges = new THREE.EdgesGeometry(keyBox);
    const edgeMat = new THREE.LineBasicMaterial({ color: 0x7d8590 });
    for (const k of hello.keyboard?.keys ?? []) {
      const [w, h] = k.size_mm;
      const side = new THREE.MeshStandardMaterial({ color: 0xd0d4da, roughness: 0.8 });
      const top = new THREE.MeshStandardMaterial({ color: KEY_COLORS.idle, map: keyTexture(caption(k.label)), roughness: 0.7 });
      // BoxGeometry's groups: +x, -x, +y, -y, +z (the key top), -z.
      const mesh = new THREE.Mesh(keyBox, [side, side, side, side, top, side]);
      mesh.scale.set(Math.max(w - 1.2, 1), Math.max(h - 1.2, 1), KEY_DEPTH_MM);
      mesh.position.set(k.center_mm[0], k.center_mm[1], k.center_mm[2] - KEY_DEPTH_MM / 2);
      const outline = new THREE.LineSegments(edges, edgeMat);
      mesh.add(outline);
      this.keyGroup.add(mesh);
      this.keys.set(k.label, { mesh, top, state: 'idle', pressedAt: 0 });
    }

    // The drag target: a marker and a line from the fingertip to it.
    this.marker = new THREE.Mesh(new THREE.SphereGeometry(3, 16, 12), new THREE.MeshBasicMaterial({ color: 0xff2d55 }));
    this.marker.visible = false;
    scene.add(this.marker);
    this.markerLine = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3()]),
      new THREE.LineDashedMaterial({ color: 0xff2d55, dashSize: 3, gapSize: 2 }));
    this.markerLine.visible = false;
    scene.add(this.markerLine);

    this.raycaster = new THREE.Raycaster();
    this.dragging = null;
    this.framed = false;
    this.lastState = null;
    this.bindPointer();

    this.resizer = new ResizeObserver(() => this.resize());
    this.resizer.observe(container);
    this.resize();
    this.dirty = true;
    // Software WebGL cannot redraw for every state (50/s): the newest state is applied and
    // drawn at most `maxFps` times a second, and only when something changed.
    this.frameMs = 1000 / Math.max(maxFps, 1);
    this.lastFrame = -Infinity;
    this.pending = null;
    const loop = (now) => {
      this.frame = requestAnimationFrame(loop);
      if ((this.dirty || this.pending) && now - this.lastFrame >= this.frameMs - 1) {
        this.lastFrame = now;
        this.draw();
      }
    };
    this.frame = requestAnimationFrame(loop);
  }

  /** Applies the newest state (if one came since the last frame) and draws the scene. */
  draw() {
    if (this.pending) {
      const s = this.pending;
      this.pending = null;
      this.applyState(s);
    }
    this.dirty = false;
    this.renderer.render(this.scene, this.camera);
  }

  resize() {
    const w = Math.max(this.container.clientWidth, 100);
    const h = Math.max(this.container.clientHeight, 100);
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = '100%';
    this.renderer.domElement.style.height = '100%';
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  /** Frames the hand and the keyboard once, from the wrist side, above and to the thumb. */
  frameScene(state) {
    const box = new THREE.Box3();
    for (const pts of state.estimate?.chains ?? []) for (const p of pts) box.expandByPoint(new THREE.Vector3(...p));
    for (const { mesh } of this.keys.values()) box.expandByPoint(mesh.position);
    if (box.isEmpty()) return;
    const center = box.getCenter(new THREE.Vector3());
    const size = Math.max(box.getSize(new THREE.Vector3()).length(), 220);
    this.controls.target.copy(center);
    const dir = new THREE.Vector3(-0.35, -1.0, 1.05).normalize();
    this.camera.position.copy(center).addScaledVector(dir, size * 0.85);
    this.camera.near = size / 100;
    this.camera.far = size * 20;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.framed = true;
  }

  /** Takes one state message; the next frame draws the newest one taken. */
  setState(state) {
    this.lastState = state;
    this.pending = state;
    // Framed at once, so the fingertip's place on screen is known before the first frame.
    if (!this.framed) this.frameScene(state);
  }

  applyState(state) {
    if (state.estimate?.chains) {
      this.solid.update(state.estimate.chains);
      this.palm.update(state.estimate.chains);
    }
    if (state.commanded?.chains) this.ghost.update(state.commanded.chains, state.estimate?.chains);
    const tendons = state.estimate?.tendons ?? [];
    this.tendons.forEach((t, i) => {
      const pts = tendons[i] ?? [];
      if (pts.length > t.capacity) {
        t.capacity = Math.max(pts.length, 2);
        t.geom.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * t.capacity), 3));
      }
      const pos = t.geom.getAttribute('position');
      pts.forEach((p, j) => pos.setXYZ(j, p[0], p[1], p[2]));
      if (pos) pos.needsUpdate = true;
      t.geom.setDrawRange(0, pts.length);
      t.geom.computeBoundingSphere();
      t.line.visible = pts.length >= 2;
      const slack = !!state.slack?.[i];
      t.line.material = slack ? t.slackMat : t.solidMat;
      if (slack && t.line.visible) t.line.computeLineDistances();
    });
    if (this.dragging) this.updateMarkerLine();
    this.dirty = true;
  }

  /** Colours the key boxes: `marks` label -> {target, pressed, unreachable}. */
  setKeyMarks(marks) {
    for (const [label, k] of this.keys) {
      const m = marks.get(label);
      const state = m?.pressed ? 'pressed' : m?.target ? 'target' : m?.unreachable ? 'unreachable' : 'idle';
      if (state === k.state) continue;
      k.state = state;
      k.top.color.setHex(KEY_COLORS[state]);
      k.mesh.position.z = this.keyTopZ(k) - KEY_DEPTH_MM / 2 - (state === 'pressed' ? 2 : 0);
      this.dirty = true;
    }
  }

  keyTopZ(k) {
    if (k.topZ === undefined) k.topZ = k.mesh.position.z + KEY_DEPTH_MM / 2;
    return k.topZ;
  }

  /** Whether fingertip drag is allowed (the page holds, or may take, control). */
  setEnabled(on) {
    this.enabled = on;
    if (!on && this.dragging) this.endDrag(null);
  }

  /** Shows the drag target (or hides it with `null`). */
  showTarget(chain, target) {
    this.marker.visible = !!target;
    this.markerLine.visible = !!target;
    if (target) {
      this.marker.position.set(...target);
      this.markerChain = chain;
      this.updateMarkerLine();
    }
    this.dirty = true;
  }

  updateMarkerLine() {
    const tip = this.lastState?.estimate?.chains?.[this.markerChain]?.at(-1);
    if (!tip) return;
    const pos = this.markerLine.geometry.getAttribute('position');
    pos.setXYZ(0, tip[0], tip[1], tip[2]);
    pos.setXYZ(1, this.marker.position.x, this.marker.position.y, this.marker.position.z);
    pos.needsUpdate = true;
    this.markerLine.geometry.computeBoundingSphere();
    this.markerLine.computeLineDistances();
  }

  ray(ev) {
    const r = this.renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
    this.raycaster.setFromCamera(ndc, this.camera);
    return this.raycaster;
  }

  bindPointer() {
    const el = this.renderer.domElement;
    // Capture phase: decide before OrbitControls whether this press grabs a fingertip.
    el.addEventListener('pointerdown', (ev) => {
      if (!this.enabled || ev.button !== 0) return;
      const hit = this.ray(ev).intersectObjects(this.solid.pickTargets(), false)[0];
      if (!hit) return;
      ev.stopImmediatePropagation();
      ev.preventDefault();
      const chain = hit.object.userData.chain;
      const tip = hit.object.position.clone();
      const normal = this.camera.getWorldDirection(new THREE.Vector3());
      this.dragging = { chain, plane: new THREE.Plane().setFromNormalAndCoplanarPoint(normal, tip), target: null };
      this.controls.enabled = false;
      el.setPointerCapture(ev.pointerId);
    }, { capture: true });
    el.addEventListener('pointermove', (ev) => {
      if (this.dragging) {
        const p = this.ray(ev).ray.intersectPlane(this.dragging.plane, new THREE.Vector3());
        if (!p) return;
        const target = [p.x, p.y, p.z].map((v) => Math.round(v * 10) / 10);
        this.dragging.target = target;
        this.showTarget(this.dragging.chain, target);
        this.onDrag(this.dragging.chain, target, false);
        return;
      }
      if (!this.enabled) return;
      const over = this.ray(ev).intersectObjects(this.solid.pickTargets(), false).length > 0;
      el.style.cursor = over ? 'grab' : '';
    });
    const end = (ev) => this.dragging && this.endDrag(ev);
    el.addEventListener('pointerup', end);
    el.addEventListener('pointercancel', end);
  }

  endDrag(ev) {
    const d = this.dragging;
    this.dragging = null;
    this.controls.enabled = true;
    if (ev) {
      try { this.renderer.domElement.releasePointerCapture(ev.pointerId); } catch { /* already released */ }
    }
    if (d?.target && ev) this.onDrag(d.chain, d.target, true);
  }

  /** The fingertip of `chain` on screen, in client pixels (for tests and the drag help). */
  fingertipOnScreen(chain) {
    const tip = this.lastState?.estimate?.chains?.[chain]?.at(-1);
    if (!tip) return null;
    const v = new THREE.Vector3(...tip).project(this.camera);
    const r = this.renderer.domElement.getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height };
  }

  dispose() {
    cancelAnimationFrame(this.frame);
    this.resizer.disconnect();
    this.controls.dispose();
    this.renderer.dispose();
    this.container.replaceChildren();
  }
}
