// The scene the planner saw (core/debug_scene.py) in three.js: the last answers that asked for
// debug (GET answers), or a GLB dropped on the view; a checkbox per layer; a grasp's name, score
// and completed label (where the answer has one) under the mouse. The loaded node names go into
// #nodes and body[data-loaded], for tests.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const LAYERS = ['points', 'table', 'workspace', 'object', 'camera', 'grasp', 'dropped', 'robot_base'];
const view = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xffffff);
scene.add(new THREE.AmbientLight(0xffffff, 1.5));
const light = new THREE.DirectionalLight(0xffffff, 1.5);
light.position.set(1, -1, 2);
scene.add(light);
const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 50);
camera.up.set(0, 0, 1);  // the world's z is up
const controls = new OrbitControls(camera, renderer.domElement);
const raycaster = new THREE.Raycaster();
raycaster.params.Line.threshold = 0.004;
let root = null;

function resize() {
  renderer.setSize(view.clientWidth, view.clientHeight);
  camera.aspect = view.clientWidth / view.clientHeight;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

function layerOf(name) {
  return LAYERS.find((layer) => name === layer || name.startsWith(layer + '_')) || 'other';
}

function dispose(object) {
  object.traverse((node) => {
    if (node.geometry) node.geometry.dispose();
    if (node.material) [].concat(node.material).forEach((m) => m.dispose());
  });
}

function show(gltf, info) {
  if (root) {
    scene.remove(root);
    dispose(root);
  }
  root = gltf.scene;
  scene.add(root);
  const names = root.children.map((child) => child.name);
  document.getElementById('nodes').textContent = names.join('\n');
  const layers = document.getElementById('layers');
  layers.innerHTML = '';
  for (const layer of LAYERS.filter((l) => names.some((n) => layerOf(n) === l))) {
    const label = document.createElement('label');
    const box = document.createElement('input');
    box.type = 'checkbox';
    box.checked = layer !== 'dropped';  // the dropped candidates start hidden: they crowd the kept ones
    box.onchange = () => root.children.forEach((c) => { if (layerOf(c.name) === layer) c.visible = box.checked; });
    box.onchange();
    label.append(box, ` ${layer} (${names.filter((n) => layerOf(n) === layer).length})`);
    layers.append(label, document.createElement('br'));
  }
  document.getElementById('info').textContent = info || '';
  const bounds = new THREE.Box3().setFromObject(root.getObjectByName('workspace') || root);
  const centre = bounds.getCenter(new THREE.Vector3());
  const size = bounds.getSize(new THREE.Vector3()).length();
  camera.position.copy(centre).add(new THREE.Vector3(0.6 * size, -0.9 * size, 0.7 * size));
  controls.target.copy(centre);
  controls.update();
  document.body.dataset.loaded = String(names.length);
}

function load(buffer, info) {
  new GLTFLoader().parse(buffer, '', (gltf) => show(gltf, info), (err) => {
    document.getElementById('info').textContent = `cannot read the GLB: ${err}`;
  });
}

async function loadAnswer(id, info) {
  const response = await fetch(`answers/${encodeURIComponent(id)}.glb`);
  if (!response.ok) {
    document.getElementById('info').textContent = `answer ${id} is no longer kept`;
    return;
  }
  load(await response.arrayBuffer(), info);
}

async function listAnswers() {
  const answers = await (await fetch('answers')).json();
  const select = document.getElementById('answers');
  select.innerHTML = '';
  for (const a of answers) {
    const option = document.createElement('option');
    option.value = a.request_id;
    option.textContent = `${a.method}: ${a.grasps} grasp(s), ${a.objects} object(s) [${a.request_id}]`;
    select.append(option);
  }
  select.onchange = () => loadAnswer(select.value, select.selectedOptions[0].textContent);
  if (answers.length) {
    select.value = answers[0].request_id;
    await loadAnswer(answers[0].request_id, select.selectedOptions[0].textContent);
  }
}

view.addEventListener('dragover', (e) => e.preventDefault());
view.addEventListener('drop', (e) => {
  e.preventDefault();
  const file = e.dataTransfer.files[0];
  if (file) file.arrayBuffer().then((buffer) => load(buffer, file.name));
});
renderer.domElement.addEventListener('pointermove', (e) => {
  if (!root) return;
  const rect = renderer.domElement.getBoundingClientRect();
  const pointer = new THREE.Vector2(((e.clientX - rect.left) / rect.width) * 2 - 1, -((e.clientY - rect.top) / rect.height) * 2 + 1);
  raycaster.setFromCamera(pointer, camera);
  const grasps = root.children.filter((c) => c.visible && ['grasp', 'dropped'].includes(layerOf(c.name)));
  const hit = raycaster.intersectObjects(grasps, true)[0];
  let node = hit ? hit.object : null;
  while (node && node.parent !== root) node = node.parent;
  const named = node ? node.name.match(/^(.*)_score_(-?\d+)(?:_label_(-?\d+))?$/) : null;
  const label = named && named[3] !== undefined ? `, completed label ${(named[3] / 100).toFixed(2)}` : '';
  document.getElementById('hover').textContent = node ? (named ? `${named[1]}, score ${(named[2] / 100).toFixed(2)}${label}` : node.name) : '';
});

function frame() {
  requestAnimationFrame(frame);
  renderer.render(scene, camera);
}
frame();
listAnswers().catch((err) => { document.getElementById('info').textContent = `no answers: ${err}`; });
