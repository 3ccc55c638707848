// The 3-D scene: earth frame (N/E/Up), the board in its sensor frame, a reference board,
// and the magnetometer sphere. ENU maps to three.js's y-up world as x3 = E, y3 = U, z3 = -N
// (a rotation R_x(-90°); ahrskit/view/frames.py has the same mapping, and the tests check it).
import * as THREE from "./three.view.min.js";

const H = Math.SQRT1_2;
// three.js quaternions are (x, y, z, w); ahrskit's are [w, x, y, z]
export const Q_ENU_TO_THREE = new THREE.Quaternion(-H, 0, 0, H);
const Q_THREE_TO_ENU = Q_ENU_TO_THREE.clone().invert();

// sets a board's three.js quaternion to q_M ⊗ q for ahrskit's q = [w, x, y, z] (no allocation)
export function setEnuQuat(board, q) {
  board.quaternion.set(q[1], q[2], q[3], q[0]).premultiply(Q_ENU_TO_THREE);
}

export function threeToEnu(q3) {
  const q = Q_THREE_TO_ENU.clone().multiply(q3);
  return [q.w, q.x, q.y, q.z];
}

export const vecEnuToThree = (v) => new THREE.Vector3(v[0], v[2], -v[1]);
export const vecThreeToEnu = (v) => [v.x, -v.z, v.y];

// the ENU direction of a sensor axis ("x", "y", "z") of a board drawn in its sensor frame
export function sensorAxisEnu(board, axis) {
  const v = { x: [1, 0, 0], y: [0, 1, 0], z: [0, 0, 1] }[axis];
  return vecThreeToEnu(new THREE.Vector3(...v).applyQuaternion(board.quaternion));
}

function label(text, color, at, size = 0.32) {
  const c = document.createElement("canvas");
  c.width = 256; c.height = 64;
  const g = c.getContext("2d");
  g.font = "bold 40px sans-serif"; g.fillStyle = color; g.textAlign = "center";
  g.textBaseline = "middle"; g.fillText(text, 128, 32);
  const mat = new THREE.SpriteMaterial({ map: new THREE.CanvasTexture(c), depthTest: false });
  const s = new THREE.Sprite(mat);
  s.scale.set(size * 4, size, 1);
  s.position.copy(at);
  return s;
}

function arrow(dir, length, color, text, textColor) {
  const d = dir.clone().normalize();
  const g = new THREE.Group();
  g.add(new THREE.ArrowHelper(d, new THREE.Vector3(), length, color, 0.14, 0.08));
  if (text) g.add(label(text, textColor || color, d.clone().multiplyScalar(length + 0.22)));
  return g;
}

// the breakout, drawn in its sensor frame: x forward, y left, z up (out of the chip side)
function board(opacity) {
  const see = opacity < 1;
  const mat = (color) => new THREE.MeshLambertMaterial({ color, transparent: see, opacity,
                                                         depthWrite: !see });
  const g = new THREE.Group();
  g.add(new THREE.Mesh(new THREE.BoxGeometry(1.6, 1.0, 0.06), mat(see ? 0x9e9e9e : 0x5e35b1)));
  const chip = new THREE.Mesh(new THREE.BoxGeometry(0.34, 0.34, 0.08), mat(0x212121));
  chip.position.set(0.15, 0, 0.07);
  g.add(chip);
  for (let k = 0; k < 8; k++) {
    const pin = new THREE.Mesh(new THREE.BoxGeometry(0.07, 0.07, 0.12), mat(0xd4af37));
    pin.position.set(-0.7, -0.42 + k * 0.12, 0.06);
    g.add(pin);
  }
  if (!see) {
    const x = new THREE.Vector3(1, 0, 0), y = new THREE.Vector3(0, 1, 0);
    g.add(arrow(x, 1.3, 0xd32f2f, "x fwd"));
    g.add(arrow(y, 1.0, 0x388e3c, "y left"));
    g.add(arrow(new THREE.Vector3(0, 0, 1), 0.8, 0x1976d2, "z up"));
  }
  return g;
}

function earthFrame() {
  const g = new THREE.Group();
  const grey = 0x78909c;
  g.add(arrow(vecEnuToThree([0, 1, 0]), 2.2, grey, "N", "#37474f"));
  g.add(arrow(vecEnuToThree([1, 0, 0]), 2.2, grey, "E", "#37474f"));
  g.add(arrow(vecEnuToThree([0, 0, 1]), 1.6, grey, "Up", "#37474f"));
  const grid = new THREE.GridHelper(4, 8, 0xb0bec5, 0xe0e0e0);
  grid.position.y = -0.6;
  g.add(grid);
  return g;
}

// unit directions of the magnetometer samples, in the sensor frame shown flat, y north
function sphere(capacity) {
  const g = new THREE.Group();
  g.quaternion.copy(Q_ENU_TO_THREE);
  const shell = new THREE.Mesh(new THREE.SphereGeometry(1, 32, 16), new THREE.MeshLambertMaterial(
    { color: 0x90caf9, transparent: true, opacity: 0.15, depthWrite: false }));
  g.add(shell);
  const geom = new THREE.BufferGeometry();
  const pos = new Float32Array(3 * capacity);
  geom.setAttribute("position", new THREE.BufferAttribute(pos, 3));
  geom.setDrawRange(0, 0);
  g.add(new THREE.Points(geom, new THREE.PointsMaterial({ color: 0xef6c00, size: 0.05 })));
  g.add(arrow(new THREE.Vector3(1, 0, 0), 1.4, 0xd32f2f, "x"));
  g.add(arrow(new THREE.Vector3(0, 1, 0), 1.4, 0x388e3c, "y"));
  g.add(arrow(new THREE.Vector3(0, 0, 1), 1.4, 0x1976d2, "z"));
  return { group: g, geom, pos, capacity };
}

// true when WebGL is rasterised on the CPU (SwiftShader, llvmpipe: headless or no GPU), where
// multisampling costs more than the rest of the frame (measured: 42 → 30 ms of browser CPU a
// frame without it, see docs/view.md)
export function softwareWebgl() {
  try {
    const gl = document.createElement("canvas").getContext("webgl2");
    if (!gl) return false;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    const lose = gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
    return /swiftshader|llvmpipe|softpipe|software/i.test(name);
  } catch (err) {
    return false;
  }
}

// antialias: multisample the 3-D view (default: unless WebGL is software-rendered)
export function buildScene(container, { pointCapacity = 50000, antialias = null } = {}) {
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xfafafa);
  scene.add(new THREE.AmbientLight(0xffffff, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.copy(vecEnuToThree([2, -3, 5]));
  scene.add(sun);
  const camera = new THREE.PerspectiveCamera(45, 1, 0.1, 100);
  camera.position.copy(vecEnuToThree([3.4, -3.0, 2.6]));  // south-east, above: north ahead, east right
  camera.lookAt(0, 0, 0);
  scene.add(earthFrame());
  const main = board(1.0);
  const ref = board(0.3);  // the reference: translucent, a little larger, so both show
  ref.scale.setScalar(1.12);
  ref.visible = false;
  scene.add(main, ref);
  const cloud = sphere(pointCapacity);
  cloud.group.visible = false;
  scene.add(cloud.group);
  let renderer = null;
  try {
    antialias = antialias === null ? !softwareWebgl() : antialias;
    renderer = new THREE.WebGLRenderer({ antialias, preserveDrawingBuffer: true });
    container.appendChild(renderer.domElement);
  } catch (err) {
    console.warn("no WebGL:", err);
    renderer = null;
  }
  // the size is read only when the layout changed it (reading it each frame forces a layout)
  let size = "", resized = true;
  const resize = () => {
    resized = false;
    const w = container.clientWidth, h = container.clientHeight;
    if (`${w}x${h}` === size) return;
    size = `${w}x${h}`;
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    if (renderer) renderer.setSize(w, h);
  };
  resize();
  if (typeof ResizeObserver !== "undefined") {
    new ResizeObserver(() => { resized = true; }).observe(container);
  } else {
    window.addEventListener("resize", () => { resized = true; });
  }
  return {
    webgl: renderer !== null, antialias: renderer !== null && antialias, main, ref, cloud,
    render() {
      if (resized) resize();  // the layout changed (fonts, panels filled in, the window)
      scene.updateMatrixWorld();
      if (renderer) renderer.render(scene, camera);
    },
  };
}
