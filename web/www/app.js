// The page: files in (dropped or picked, or the sample), utm's Detector on this browser's GPU
// (the CPU reference where WebGPU is missing), the annotated frame, a heatmap per uncertainty map
// with its colour bar, the timings. `window.utmPage` exposes the steps for the browser test.
import init, { Detector, Frame } from "./pkg/utm_web.js";

const $ = (id) => document.getElementById(id);
const state = { detector: null, device: "auto", files: {}, lastSize: null };

function showError(message) {
  $("error").textContent = message;
  $("error").hidden = false;
  $("outputs").hidden = true;
}

function clearError() {
  $("error").hidden = true;
  $("error").textContent = "";
}

// What the detector says of the loaded radar cloud (ignored by a thermal-only checkpoint, or its
// calibration on another depth scale than the checkpoint learnt), shown above the result.
function showRadarWarning() {
  const f = state.files;
  const text = f.points && f.calib ? state.detector.radarWarning(f.calib.text) : undefined;
  $("warning").textContent = text || "";
  $("warning").hidden = !text;
}

// Which role a file plays, from its name.
function roleOf(name) {
  const ext = name.toLowerCase().split(".").pop();
  if (ext === "csv" || ext === "pcd") return "points";
  if (ext === "json") return "calib";
  if (ext === "safetensors" || ext === "pt") return "weights";
  return "image";
}

async function readFile(file) {
  return { name: file.name, bytes: new Uint8Array(await file.arrayBuffer()) };
}

function describeLoaded() {
  const f = state.files;
  const parts = ["image", "points", "calib"].filter((k) => f[k]).map((k) => `${k}: ${f[k].name}`);
  $("loaded").textContent = parts.length ? parts.join(", ") : "Nothing loaded.";
}

// A list of File objects (drop, picker or the test): each takes its role; then detect.
async function handleFiles(list) {
  clearError();
  // A new frame drops the last one's radar and calibration unless they come with it.
  if (list.some((f) => roleOf(f.name) === "image")) state.files = {};
  for (const file of list) {
    const role = roleOf(file.name);
    const read = await readFile(file);
    if (role === "weights") {
      await useWeights(read);
      continue;
    }
    if (role === "calib") read.text = new TextDecoder().decode(read.bytes);
    state.files[role] = read;
  }
  describeLoaded();
  if (state.files.image) return run();
  return null;
}

function makeFrame() {
  const f = state.files;
  if (!f.image) throw new Error("no frame loaded: drop or pick a picture first");
  let kind = $("kind").value;
  if (kind === "auto") kind = !f.points && Frame.isPseudoRgb(f.image.bytes, f.image.name) ? "picture" : "thermal";
  if (kind === "picture") {
    if (f.points || f.calib) throw new Error("a pseudo-RGB frame already holds its radar channel; drop the cloud and calibration with a thermal frame");
    return Frame.fromPicture(f.image.bytes, f.image.name);
  }
  return Frame.fromThermal(f.image.bytes, f.image.name, $("palette").value,
    f.points ? f.points.bytes : undefined, f.points ? f.points.name : undefined,
    f.calib ? f.calib.text : undefined);
}

function options() {
  const mc = $("mc").checked;
  return {
    conf: Number($("conf").value), iou: Number($("iou").value), mc,
    samples: mc ? Number($("samples").value) : undefined,
    precision: $("f16").checked ? "f16" : "f32",
  };
}

// One detection on the loaded files; the result is drawn and returned.
async function run() {
  clearError();
  let frame;
  try {
    frame = makeFrame();
    showRadarWarning();
    const opts = options();
    const key = `${frame.width}x${frame.height} ${opts.mc} ${opts.samples} ${opts.precision}`;
    const t0 = performance.now();
    const out = await state.detector.detect(frame, opts);
    const ms = performance.now() - t0;
    const first = state.lastSize !== key;
    state.lastSize = key;
    draw(frame, out, ms, first);
    window.utmResult = out;
    return out;
  } catch (e) {
    const message = e && e.message ? e.message : String(e);
    window.utmResult = null;
    $("warning").hidden = true;
    showError(message);
    throw new Error(message);
  } finally {
    if (frame) frame.free();
  }
}

function draw(frame, out, ms, first) {
  const c = $("frame");
  c.width = frame.width;
  c.height = frame.height;
  const g = c.getContext("2d");
  g.putImageData(new ImageData(new Uint8ClampedArray(frame.rgba()), frame.width, frame.height), 0, 0);
  g.lineWidth = Math.max(1, frame.width / 320);
  g.font = `${Math.max(10, Math.round(frame.width / 40))}px system-ui`;
  const rows = $("detections").tBodies[0];
  rows.replaceChildren();
  out.detections.forEach((d, i) => {
    g.strokeStyle = "#ff3b30";
    g.strokeRect(d.x1, d.y1, d.x2 - d.x1, d.y2 - d.y1);
    const label = `${d.name} ${d.score.toFixed(2)}`;
    const w = g.measureText(label).width + 4;
    g.fillStyle = "#ff3b30";
    g.fillRect(d.x1, Math.max(0, d.y1 - 14), w, 14);
    g.fillStyle = "#fff";
    g.fillText(label, d.x1 + 2, Math.max(11, d.y1 - 3));
    const tr = rows.insertRow();
    for (const v of [i + 1, d.name, d.score.toFixed(3), [d.x1, d.y1, d.x2, d.y2].map((x) => x.toFixed(1)).join(", ")]) {
      tr.insertCell().textContent = v;
    }
  });
  const n = out.detections.length;
  $("summary").textContent = `${n} ${n === 1 ? "person" : "people"} (network input ${out.input.width}x${out.input.height})`;
  drawMaps(out.maps);
  $("timings").textContent = first
    ? `First frame at this size: ${ms.toFixed(0)} ms (plan build, pipelines and the frame). Detect again for the frame time alone.`
    : `Frame: ${ms.toFixed(0)} ms (plan already built).`;
  $("outputs").hidden = false;
}

// Viridis-like ramp: dark blue, teal, green, yellow.
const STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
function ramp(t) {
  const x = Math.min(1, Math.max(0, t)) * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(x));
  const f = x - i;
  return STOPS[i].map((a, k) => Math.round(a + f * (STOPS[i + 1][k] - a)));
}

const SHOWN = [["thermal_variance", "Thermal uncertainty (variance)"], ["radar_variance", "Radar uncertainty (variance)"], ["fused", "Fused feature F"]];

function drawMaps(maps) {
  const box = $("maps");
  box.replaceChildren();
  if (!maps) return;
  for (const [key, title] of SHOWN) {
    const m = maps[key];
    const fig = document.createElement("figure");
    const cap = document.createElement("figcaption");
    cap.textContent = title;
    const c = document.createElement("canvas");
    c.className = "map";
    c.width = m.width;
    c.height = m.height;
    const img = new ImageData(m.width, m.height);
    const span = m.max - m.min || 1;
    m.data.forEach((v, i) => {
      const [r, g, b] = ramp((v - m.min) / span);
      img.data.set([r, g, b, 255], 4 * i);
    });
    c.getContext("2d").putImageData(img, 0, 0);
    const bar = document.createElement("canvas");
    bar.className = "bar";
    bar.width = 128;
    bar.height = 1;
    const bimg = new ImageData(128, 1);
    for (let i = 0; i < 128; i++) bimg.data.set([...ramp(i / 127), 255], 4 * i);
    bar.getContext("2d").putImageData(bimg, 0, 0);
    const ends = document.createElement("div");
    ends.className = "ends";
    ends.innerHTML = `<span>${m.min.toExponential(2)}</span><span>${m.max.toExponential(2)}</span>`;
    fig.append(cap, c, bar, ends);
    box.append(fig);
  }
}

// The sample: the shipped example frame (thermal, radar cloud, calibration).
async function loadSample() {
  const names = ["sample/thermal.png", "sample/radar.csv", "sample/calib.json"];
  const files = await Promise.all(names.map(async (n) => {
    const r = await fetch(n);
    if (!r.ok) throw new Error(`cannot fetch ${n}: ${r.status}`);
    return new File([await r.arrayBuffer()], n.split("/").pop());
  }));
  return handleFiles(files);
}

function wire() {
  const drop = $("drop");
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    handleFiles([...e.dataTransfer.files]).catch(() => {});
  });
  $("files").addEventListener("change", (e) => handleFiles([...e.target.files]).catch(() => {}));
  $("sample").addEventListener("click", () => loadSample().catch((e) => showError(e.message)));
  $("run").addEventListener("click", () => run().catch(() => {}));
}

// A dropped checkpoint (safetensors or the training's .pt) replaces the built-in one.
async function useWeights(file) {
  try {
    const d = await Detector.create(file.bytes, state.device);
    if (state.detector) state.detector.free();
    state.detector = d;
    state.lastSize = null;
    await describeBackend(`${file.name}`);
  } catch (e) {
    const message = `${file.name}: ${e && e.message ? e.message : e}`;
    showError(message);
    throw new Error(message);
  }
}

async function describeBackend(model, ms) {
  const d = state.detector;
  let name = d.backend;
  if (d.onGpu && navigator.gpu) {
    const a = await navigator.gpu.requestAdapter();
    const i = a && a.info;
    if (i) name = [i.vendor, i.architecture, i.description].filter(Boolean).join(" ") + ` (WebGPU: ${d.backend})`;
  }
  const where = d.onGpu ? "GPU" : "CPU reference (no WebGPU here: slower)";
  const ready = ms === undefined ? "" : `; ready in ${ms.toFixed(0)} ms`;
  $("backend").textContent = `${model} on the ${where}: ${name}${ready}` + (d.notice ? ` (${d.notice})` : "");
  $("f16").disabled = !d.hasF16;
  if (!d.hasF16) $("f16").checked = false;
}

async function start() {
  wire();
  await init();
  // ?device=gpu|reference|auto (default auto: the GPU, else the CPU reference).
  state.device = new URLSearchParams(location.search).get("device") || "auto";
  const t0 = performance.now();
  state.detector = await Detector.create(undefined, state.device);
  await describeBackend("The built-in UTM", performance.now() - t0);
  $("run").disabled = false;
  return state.detector;
}

const ready = start().catch((e) => {
  showError(`utm could not start: ${e && e.message ? e.message : e}`);
  throw e;
});
window.utmPage = { ready, handleFiles, loadSample, run, options, detector: () => state.detector };
