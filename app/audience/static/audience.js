// The audience page: the character arrives once as GLB, then a frame message per tick with the
// joints' skinning matrices, which three.js applies on the GPU (SkinnedMesh). The wire format is
// described in app/audience/protocol.py. The page sends nothing; it reconnects by itself.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const HEADER = 80;                 // bytes before the matrices in a frame message
const LATENCIES_KEPT = 4096;
const state = {                    // read by the tests (and a curious viewer's console)
  connected: false, connects: 0, generation: -1, characters: 0, frames: 0, drawn: 0,
  tick: -1, following: true, latencies: [], caption: null, error: null,
};
window.__audience = state;

const canvas = document.getElementById('view');
const stateLine = document.getElementById('state');
const captionText = document.getElementById('caption-text');
const swatch = document.getElementById('swatch');

// Software GL (SwiftShader, llvmpipe) draws without MSAA, as the engine's own renderer does.
function softwareGL() {
  const gl = document.createElement('canvas').getContext('webgl2');
  const info = gl && gl.getExtension('WEBGL_debug_renderer_info');
  const name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : '';
  return /swiftshader|llvmpipe|software/i.test(name);
}
const renderer = new THREE.WebGLRenderer({ canvas, antialias: !softwareGL() });
renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x12141c);
scene.add(new THREE.HemisphereLight(0xdde4ff, 0x30281e, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 2.2);
sun.position.set(2, 4, 3);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
camera.position.set(0, 1, 4);
const controls = new OrbitControls(camera, canvas);
controls.enableDamping = false;
// The viewer takes the camera by dragging; a double click gives it back to the performance.
controls.addEventListener('start', () => { state.following = false; });
canvas.addEventListener('dblclick', () => { state.following = true; });

let character = null;              // { root, meshes, bones }
let pending = null;                // the newest frame not drawn yet: { view, sentMs }
const loader = new GLTFLoader();

function resize() {
  const w = window.innerWidth, h = window.innerHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

function nowMs() { return performance.timeOrigin + performance.now(); }

// Skinning matrices straight into the skeleton's bone texture: the engine already made
// world · inverse bind, so three.js's bone inverses are not applied again.
function applyMatrices(view) {
  const j = view.getUint32(32, true);
  if (!character || character.bones !== j) return false;
  const m = new Float32Array(view.buffer, view.byteOffset + HEADER, j * 12);
  for (const mesh of character.meshes) {
    const out = mesh.skeleton.boneMatrices;
    for (let b = 0; b < j; b++) {
      const s = b * 12, o = b * 16;
      out[o] = m[s]; out[o + 1] = m[s + 4]; out[o + 2] = m[s + 8]; out[o + 3] = 0;
      out[o + 4] = m[s + 1]; out[o + 5] = m[s + 5]; out[o + 6] = m[s + 9]; out[o + 7] = 0;
      out[o + 8] = m[s + 2]; out[o + 9] = m[s + 6]; out[o + 10] = m[s + 10]; out[o + 11] = 0;
      out[o + 12] = m[s + 3]; out[o + 13] = m[s + 7]; out[o + 14] = m[s + 11]; out[o + 15] = 1;
    }
    if (mesh.skeleton.boneTexture) mesh.skeleton.boneTexture.needsUpdate = true;
  }
  if (view.getUint32(36, true) & 1 && state.following) {
    const f = (k) => view.getFloat32(40 + 4 * k, true);
    camera.position.set(f(0), f(1), f(2));
    camera.up.set(f(6), f(7), f(8));
    controls.target.set(f(3), f(4), f(5));
    camera.lookAt(controls.target);
    if (Math.abs(camera.fov - f(9)) > 1e-3) { camera.fov = f(9); camera.updateProjectionMatrix(); }
  }
  return true;
}

function frameCharacter(root) {
  const box = new THREE.Box3().setFromObject(root);
  if (box.isEmpty()) return;
  const c = box.getCenter(new THREE.Vector3());
  const r = box.getSize(new THREE.Vector3()).length() / 2;
  controls.target.copy(c);
  const d = r / Math.sin(THREE.MathUtils.degToRad(camera.fov) / 2);
  camera.position.copy(c).add(new THREE.Vector3(0, r * 0.3, d));
  camera.near = d / 100; camera.far = d * 100;
  camera.updateProjectionMatrix();
  camera.lookAt(c);
}

function takeCharacter(generation, glb) {
  loader.parse(glb, '', (gltf) => {
    if (generation < state.generation) return;       // a newer one arrived meanwhile
    if (character) scene.remove(character.root);
    const meshes = [];
    gltf.scene.traverse((o) => {
      if (!o.isSkinnedMesh) return;
      const colours = o.geometry.getAttribute('color') !== undefined;
      o.material = new THREE.MeshStandardMaterial({ vertexColors: colours, color: colours ? 0xffffff : 0xd98c5f,
                                                    roughness: 0.65, metalness: 0.0, side: THREE.DoubleSide });
      o.frustumCulled = false;                       // the pose moves it: the rest bounds do not hold
      o.skeleton.update = () => {};                  // the bone texture is written by applyMatrices
      meshes.push(o);
    });
    character = { root: gltf.scene, meshes, bones: meshes.length ? meshes[0].skeleton.bones.length : 0 };
    state.bones = character.bones;
    scene.add(gltf.scene);
    gltf.scene.updateMatrixWorld(true);
    if (state.characters === 0 || !state.following) frameCharacter(gltf.scene);
    state.generation = generation;
    state.characters += 1;
  }, (err) => { state.error = String(err); stateLine.textContent = 'cannot read the character: ' + err; });
}

function takeCaption(json) {
  const c = JSON.parse(json);
  state.caption = c;
  const parts = [c.character, c.take, c.performer].filter((s) => s);
  captionText.textContent = parts.length ? parts.join(' · ') : '';
  swatch.style.display = c.colour ? 'inline-block' : 'none';
  if (c.colour) swatch.style.background = c.colour;
}

function onMessage(ev) {
  const data = ev.data;
  const view = new DataView(data);
  const magic = String.fromCharCode(view.getUint8(0), view.getUint8(1), view.getUint8(2), view.getUint8(3));
  if (magic === 'AMF1') {
    state.frames += 1;
    pending = { view, sentMs: view.getFloat64(16, true), tick: view.getFloat64(8, true) };
  } else if (magic === 'AMC1') {
    takeCharacter(view.getUint32(4, true), data.slice(8));
  } else if (magic === 'AMT1') {
    takeCaption(new TextDecoder().decode(new Uint8Array(data, 8, view.getUint32(4, true))));
  }
}

let retry = 250;
function connect() {
  const ws = new WebSocket((location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/ws');
  ws.binaryType = 'arraybuffer';
  ws.onopen = () => { state.connected = true; state.connects += 1; retry = 250; stateLine.textContent = 'live'; };
  ws.onmessage = onMessage;
  ws.onclose = () => {
    state.connected = false;
    stateLine.textContent = 'reconnecting…';
    setTimeout(connect, retry);
    retry = Math.min(retry * 2, 2000);
  };
}

function draw() {
  requestAnimationFrame(draw);
  let shown = null;
  if (pending && applyMatrices(pending.view)) shown = pending;
  if (shown) pending = null;
  renderer.render(scene, camera);
  if (shown) {
    state.drawn += 1;
    state.tick = shown.tick;
    state.latencies.push(nowMs() - shown.sentMs);
    if (state.latencies.length > LATENCIES_KEPT) state.latencies.splice(0, state.latencies.length - LATENCIES_KEPT);
  }
}

connect();
requestAnimationFrame(draw);
