// 3D playback (three.js, vendored): the input keypoints and the embodiment's keypoints as two skeletons, and the
// embodiment's body frames as points, at the job view's current frame. Frames come in pages from
// GET …/view/skeleton (600 at a time), fetched when the scrubber first reaches them.

import * as THREE from "./vendor/three/three.module.js";
import { OrbitControls } from "./vendor/three/OrbitControls.js";
import { api } from "./api.js";
import { EMBODIMENT_COLOR, INPUT_COLOR } from "./plots.js";

const PAGE = 600;
const HIDDEN = -100; // where a missing point goes (below the floor, out of view)

export function webglAvailable() {
  try {
    const probe = document.createElement("canvas");
    return !!(probe.getContext("webgl2") || probe.getContext("webgl"));
  } catch {
    return false;
  }
}

function skeletonObject(nBones, nPoints, color, size) {
  const lineGeo = new THREE.BufferGeometry();
  lineGeo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(nBones * 6), 3));
  const lines = new THREE.LineSegments(lineGeo, new THREE.LineBasicMaterial({ color }));
  const pointGeo = new THREE.BufferGeometry();
  pointGeo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(nPoints * 3), 3));
  const points = new THREE.Points(pointGeo, new THREE.PointsMaterial({ color, size, sizeAttenuation: true }));
  lines.frustumCulled = false;
  points.frustumCulled = false;
  return { lines, points };
}

function fill(obj, pts, bones) {
  const p = obj.points.geometry.attributes.position;
  let shown = 0;
  for (let k = 0; k < pts.length; k++) {
    const q = pts[k];
    if (q && q[0] != null) { p.setXYZ(k, q[0], q[1], q[2]); shown += 1; } else p.setXYZ(k, 0, 0, HIDDEN);
  }
  p.needsUpdate = true;
  if (!obj.lines) return shown;
  const l = obj.lines.geometry.attributes.position;
  bones.forEach(([a, b], j) => {
    const qa = pts[a], qb = pts[b];
    const ok = qa && qb && qa[0] != null && qb[0] != null;
    l.setXYZ(2 * j, ok ? qa[0] : 0, ok ? qa[1] : 0, ok ? qa[2] : HIDDEN);
    l.setXYZ(2 * j + 1, ok ? qb[0] : 0, ok ? qb[1] : 0, ok ? qb[2] : HIDDEN);
  });
  l.needsUpdate = true;
  return shown;
}

export function createPlayback(canvas, base, view, { onError } = {}) {
  const width = canvas.clientWidth || 560, height = canvas.clientHeight || 360;
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(width, height, false);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf7f7f7);
  const camera = new THREE.PerspectiveCamera(38, width / height, 0.01, 50);
  camera.up.set(0, 0, 1); // keypoints are z up
  const controls = new OrbitControls(camera, canvas);
  controls.enableDamping = false;
  const grid = new THREE.GridHelper(1.0, 10, 0x999999, 0xdddddd); // 10 cm squares
  grid.rotation.x = Math.PI / 2;
  scene.add(grid);

  let input = null, embodiment = null, bodies = null, bones = [];
  const pages = new Map();
  let framed = false;
  let current = 0;
  const stats = { frame: -1, inputPoints: 0, embodimentPoints: 0, bodyPoints: 0 };

  function render() { renderer.render(scene, camera); }
  controls.addEventListener("change", render);

  function page(index) {
    if (!pages.has(index)) {
      const start = index * PAGE;
      const stop = Math.min(view.frames, start + PAGE);
      pages.set(index, api(`${base}/skeleton?start=${start}&stop=${stop}`).catch((err) => {
        pages.delete(index);
        throw err;
      }));
    }
    return pages.get(index);
  }

  function build(data) {
    bones = data.bones;
    input = skeletonObject(bones.length, data.names.length, INPUT_COLOR, 0.014);
    embodiment = skeletonObject(bones.length, data.names.length, EMBODIMENT_COLOR, 0.014);
    scene.add(input.lines, input.points, embodiment.lines, embodiment.points);
    if (data.bodies) {
      bodies = skeletonObject(0, data.bodies.length, 0x555555, 0.02);
      bodies.lines = null;
      scene.add(bodies.points);
    }
  }

  function frameCamera(data) {
    const hip = data.names.indexOf("MidHip");
    const centre = new THREE.Vector3();
    let n = 0;
    for (const pts of data.input) {
      const q = pts[hip >= 0 ? hip : 0];
      if (q && q[0] != null) { centre.add(new THREE.Vector3(q[0], q[1], q[2])); n += 1; }
    }
    if (n) centre.divideScalar(n);
    controls.target.copy(centre);
    camera.position.set(centre.x + 0.45, centre.y - 0.75, centre.z + 0.55);
    grid.position.set(centre.x, centre.y, 0);
    controls.update();
    framed = true;
  }

  async function setFrame(frame) {
    current = frame;
    let data;
    try {
      data = await page(Math.floor(frame / PAGE));
    } catch (err) {
      onError?.(err);
      return;
    }
    if (current !== frame) return; // the scrubber moved on meanwhile
    if (!input) build(data);
    if (!framed) frameCamera(data);
    const k = frame - data.frames[0];
    stats.inputPoints = fill(input, data.input[k], bones);
    stats.embodimentPoints = fill(embodiment, data.embodiment[k], bones);
    if (bodies && data.body_points) stats.bodyPoints = fill(bodies, data.body_points[k], []);
    stats.frame = frame;
    render();
    // the next page, before the playback gets there
    if (k > PAGE / 2 && (Math.floor(frame / PAGE) + 1) * PAGE < view.frames) page(Math.floor(frame / PAGE) + 1).catch(() => {});
  }

  return {
    setFrame, stats,
    resize(w, h) { renderer.setSize(w, h, false); camera.aspect = w / h; camera.updateProjectionMatrix(); render(); },
    dispose() { controls.dispose(); renderer.dispose(); },
  };
}
