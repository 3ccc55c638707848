// The ahrskit view page: live stream (Server-Sent Events), magnetometer calibration sphere,
// or replay of an estimate. window.ahrskitView is a small API for tests and benchmarks.
import { anglesDeg } from "./angles.js";
import { Plot } from "./plot.js";
import { buildScene, sensorAxisEnu, setEnuQuat, threeToEnu } from "./scene.js";

const $ = (id) => document.getElementById(id);
// ?antialias=1 or 0 forces multisampling on or off (default: off on software WebGL only)
const AA = new URLSearchParams(location.search).get("antialias");
const S = buildScene($("scene"), { antialias: AA === null ? null : AA === "1" });
const RING = 2000;  // frame times and latencies kept for the API
const PLOT_PERIOD_MS = 33;  // the plots are drawn at most ~30 times a second
const TEXT_PERIOD_MS = 250;  // the numbers, flags and counters at most 4 times a second
const frames = [], latencies = [], history = [], costs = [];
// ms of the page's own work by part, and how many times each ran (Performance API clock)
const profile = { message: 0, messages: 0, plot: 0, plots: 0, text: 0, texts: 0, render: 0,
  renders: 0 };
function timed(part, fn) {
  const t0 = performance.now();
  fn();
  profile[part] += performance.now() - t0;
  profile[`${part}s`]++;
}
let shown = { i: -1, q: null, ref: null };  // what the model shows
let pending = null;                          // newest state not yet on screen
let pointCount = 0, coverage = null, received = 0, messages = 0;
const points = [];                           // raw magnetometer samples, µT
let replay = null;

const keep = (ring, v) => { ring.push(v); if (ring.length > 2 * RING) ring.splice(0, RING); };
const last = (ring) => ring.slice(-RING);
const fmt = (v, d = 2) => (v === null || v === undefined ? "–" : Number(v).toFixed(d));
// DOM text and markup are written only when they change (a write costs style and layout)
const setText = (el, text) => { if (el.textContent !== text) el.textContent = text; };
const setHtml = (el, html) => { if (el.ahrskitHtml !== html) { el.ahrskitHtml = html; el.innerHTML = html; } };
const scratch = new Float64Array(4);

const anglesPlot = new Plot($("plot-angles"), { names: ["roll", "pitch", "yaw"],
  colors: ["#d32f2f", "#388e3c", "#1976d2"], yMin: -180, yMax: 180 });
const headingPlot = new Plot($("plot-heading"), { names: ["heading"],
  colors: ["#6a1b9a"], yMin: 0, yMax: 360 });
let errorPlot = null;

const angleCells = ["roll", "pitch", "yaw", "heading"].map((k) => $(k));
function showAngles(a) { angleCells.forEach((el, j) => setText(el, fmt(a[j]))); }

function showFlags(flags) {
  const chips = [["rest", "rest", ""], ["mag_used", "mag used", ""],
    ["mag_disturbed", "mag disturbed", "warn"], ["acc_rejected", "acc rejected", "warn"]];
  let html = chips.filter(([k]) => k in flags).map(([k, text, cls]) =>
    `<span class="flag ${cls} ${flags[k] ? "on" : ""}" data-flag="${k}">${text}</span>`).join("");
  if (flags.gyr_bias_deg_s) {
    html += `<p class="note">gyro bias (°/s): ${flags.gyr_bias_deg_s.map((v) => fmt(v, 3)).join(", ")}</p>`;
  }
  setHtml($("flags"), html || '<p class="note">none reported</p>');
}

// the table is rebuilt when its rows change; otherwise only the values that changed
function showCounters(rows) {
  const table = $("counters");
  setHtml(table, rows.map(([k]) => `<tr><th>${k}</th><td></td></tr>`).join(""));
  const cells = table.querySelectorAll("td");
  rows.forEach(([, v], j) => setText(cells[j], String(v)));
}

function setModel(q, ref) {
  setEnuQuat(S.main, q);
  S.ref.visible = Boolean(ref && ref[0] !== null);
  if (S.ref.visible) setEnuQuat(S.ref, ref);
}

// -- live and calibrate ------------------------------------------------------------------
let lastText = 0, counters = {}, flags = {};
function onMessage(ev) { timed("message", () => handleMessage(ev)); }
function handleMessage(ev) {
  const msg = JSON.parse(ev.data);
  messages++;
  if (msg.ended) { $("status").textContent = "stream ended"; source.close(); return; }
  counters = msg.counters || counters;
  flags = msg.flags || flags;
  if (msg.state) { pending = msg.state; received = msg.state.i + 1; }
  for (const row of msg.plot || []) {  // [t, w, x, y, z]
    anglesDeg(row, scratch, 1);
    anglesPlot.push(row[0], scratch);
    headingPlot.push(row[0], scratch, 3);
  }
  if (msg.points) addPoints(msg.points, msg.coverage);
}

function addPoints(rows, cov) {
  for (const p of rows) points.push(p);
  pointCount = points.length;
  if (cov !== undefined) coverage = cov;
  // directions about the running centre (max + min) / 2, on the unit sphere
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (const p of points) for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); }
  const c = lo.map((v, k) => (v + hi[k]) / 2);
  const { pos, geom, capacity } = S.cloud;
  const n = Math.min(points.length, capacity);
  for (let i = 0; i < n; i++) {
    const p = points[i], d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
    const r = Math.hypot(d[0], d[1], d[2]) || 1;
    pos[3 * i] = d[0] / r; pos[3 * i + 1] = d[1] / r; pos[3 * i + 2] = d[2] / r;
  }
  geom.attributes.position.needsUpdate = true;
  geom.setDrawRange(0, n);
}

function liveText(now) {
  if (now - lastText < TEXT_PERIOD_MS) return;
  lastText = now;
  if (shown.q) showAngles(shown.angles || anglesDeg(shown.q, scratch));
  showFlags(flags);
  const rows = [["rate (Hz)", fmt(counters.rate_hz, 1)], ["received", counters.received ?? "–"],
    ["dropped", counters.dropped ?? "–"], ["CRC errors", counters.crc_errors ?? "–"],
    ["resyncs", counters.resyncs ?? "–"]];
  if (mode === "live") rows.push(["shown sample", shown.i]);
  if (mode === "calibrate") {
    rows.push(["mag points", pointCount]);
    rows.push(["coverage", coverage === null ? "–" : `${Math.round(100 * coverage)} %`]);
  }
  showCounters(rows);
}

// -- replay ------------------------------------------------------------------------------
const play = { on: false, t: 0, k: 0, wall: null };
function setupReplay(data) {
  replay = data;
  const n = data.t.length;
  const col = (flat, w, j) => Array.from({ length: n }, (_, i) => flat[w * i + j]);
  anglesPlot.setSeries(data.t, [0, 1, 2].map((j) => col(data.angles_deg, 4, j)));
  const headings = [col(data.angles_deg, 4, 3)];
  if (data.q_ref) {
    headingPlot.names = ["heading", "reference"];
    headingPlot.colors = ["#6a1b9a", "#9e9e9e"];
    headings.push(col(data.angles_ref_deg, 4, 3));
    const err = [0, 1, 2].map((j) => col(data.error_deg, 3, j));
    const top = Math.max(5, ...err[0].filter((v) => v !== null));
    errorPlot = new Plot($("plot-error"), { names: ["total err", "heading err", "incl. err"],
      colors: ["#000000", "#6a1b9a", "#ef6c00"], yMin: 0, yMax: Math.ceil(top / 5) * 5 });
    errorPlot.setSeries(data.t, err);
    $("plot-error").hidden = false;
  }
  headingPlot.setSeries(data.t, headings);
  $("timeline").hidden = false;
  $("scrub").max = String(n - 1);
  $("scrub").addEventListener("input", () => { seek(Number($("scrub").value)); });
  $("play").addEventListener("click", () => (play.on ? pause() : start()));
  showCounters([["samples", data.n], ["stride", data.stride], ["method", data.method]]);
  seek(0);
}

function quatAt(flat, k) {
  return flat ? [flat[4 * k], flat[4 * k + 1], flat[4 * k + 2], flat[4 * k + 3]] : null;
}

function seek(k) {
  const d = replay;
  k = Math.max(0, Math.min(d.t.length - 1, k | 0));
  play.k = k; play.t = d.t[k];
  const q = quatAt(d.q, k), ref = quatAt(d.q_ref, k);
  pending = { i: d.index[k], t: d.t[k], q, ref, angles_deg: d.angles_deg.slice(4 * k, 4 * k + 4) };
  $("scrub").value = String(k);
  $("clock").textContent = `${fmt(d.t[k])} s`;
  const f = {};
  for (const [name, v] of Object.entries(d.flags)) f[name] = Boolean(v[k]);
  showFlags(f);
  showAngles(pending.angles_deg);
  for (const p of [anglesPlot, headingPlot, errorPlot]) if (p) p.setCursor(d.t[k]);
}

function start() {
  if (play.k >= replay.t.length - 1) seek(0);
  play.on = true; play.wall = null; $("play").textContent = "❚❚ pause";
}
function pause() { play.on = false; $("play").textContent = "▶ play"; }

function advance(now) {
  if (!play.on) return;
  if (play.wall !== null) {
    play.t += ((now - play.wall) / 1000) * Number($("speed").value);
    const t = replay.t;
    let k = play.k;
    while (k + 1 < t.length && t[k + 1] <= play.t) k++;
    if (k !== play.k) { const tt = play.t; seek(k); play.t = tt; }
    if (k >= t.length - 1) pause();
  }
  play.wall = now;
}

// -- the frame loop ----------------------------------------------------------------------
let lastPlot = -Infinity;
function frame(now) {
  requestAnimationFrame(frame);
  const begin = performance.now();
  if (replay) advance(now);
  const applied = pending;
  if (applied) {
    setModel(applied.q, applied.ref);
    shown = { i: applied.i, q: applied.q, ref: applied.ref || null, angles: applied.angles_deg };
    pending = null;
    keep(history, [shown.i, threeToEnu(S.main.quaternion)]);
  }
  if (!replay) timed("text", () => liveText(now));
  if (now - lastPlot >= PLOT_PERIOD_MS) {
    lastPlot = now;
    timed("plot", () => { for (const p of [anglesPlot, headingPlot, errorPlot]) if (p) p.draw(); });
  }
  timed("render", () => S.render());
  const end = performance.now(), wall = performance.timeOrigin + end;
  keep(frames, wall);
  keep(costs, end - begin);
  if (applied && applied.arrival_ms !== undefined) keep(latencies, [applied.i, wall - applied.arrival_ms]);
}

// -- start -------------------------------------------------------------------------------
let mode = null, source = null;
window.ahrskitView = {
  ready: false,
  webgl: S.webgl,
  antialias: S.antialias,                                   // the 3-D view is multisampled
  mode: () => mode,
  lastQuat: () => threeToEnu(S.main.quaternion),            // read back from the model
  refQuat: () => (S.ref.visible ? threeToEnu(S.ref.quaternion) : null),
  threeQuat: () => { const q = S.main.quaternion; return [q.w, q.x, q.y, q.z]; },
  lastSampleIndex: () => shown.i,
  snapshot: () => ({ i: shown.i, q: threeToEnu(S.main.quaternion), received }),
  boardAxisEnu: (axis) => sensorAxisEnu(S.main, axis),     // a sensor axis, ENU coordinates
  pointCount: () => pointCount,
  messages: () => messages,                                 // event-stream messages received
  coverage: () => coverage,
  shownAnglesDeg: () => Array.from(shown.angles || anglesDeg(shown.q, new Float64Array(4))),
  frameTimes: () => last(frames),
  frameCosts: () => last(costs),                            // ms of work in each frame
  profile: () => ({ ...profile }),                          // ms of work by part, and counts
  resetProfile: () => { for (const k of Object.keys(profile)) profile[k] = 0; },
  history: () => last(history),                             // [sample index, model quat] per frame
  latencies: () => last(latencies),
  errorPlotShown: () => errorPlot !== null && !$("plot-error").hidden,
  replayLength: () => (replay ? replay.t.length : 0),
  seek: (k) => seek(k), play: () => start(), pause: () => pause(),
  playing: () => play.on,
};

async function main() {
  const config = await (await fetch("/config.json")).json();
  mode = config.mode;
  $("title").textContent = config.title || "";
  document.title = `ahrskit view — ${config.title || mode}`;
  if (config.exposed) {
    $("exposed").hidden = false;
    $("exposed").textContent = `Served on ${config.host}:${config.port}: reachable from other ` +
      "machines on the network (bind to 127.0.0.1 to keep it on this one).";
  }
  $("nowebgl").hidden = S.webgl;
  if (mode === "replay") {
    setupReplay(await (await fetch("/replay.json")).json());
    $("status").textContent = "replay";
  } else {
    if (mode === "calibrate") {
      S.main.visible = false; S.cloud.group.visible = true; document.body.classList.add("calibrate");
    }
    source = new EventSource("/events");
    source.onmessage = onMessage;
    source.onopen = () => { $("status").textContent = "live"; };
  }
  window.ahrskitView.ready = true;
  requestAnimationFrame(frame);
}
main();
