// nereis console: the page only draws; every simulation runs on the server (POST /api/simulate).
const $ = (id) => document.getElementById(id);
const state = { result: null, seq: 0, controller: null, timer: null, t0: performance.now() };

const LAW_KEYS = {
  viscous: [["c", 0.22, "kg/s"]],
  coulomb: [["mu", 0.22, ""]],
  general: [["mu", 0.88, ""], ["sigma", 1.18, ""], ["c", 0, "kg/s"], ["v_b", 0.001, "m/s"]],
};

function lawFields(side, law, values = {}) {
  const box = $(`${side}-params`);
  box.innerHTML = "";
  for (const [key, def, unit] of LAW_KEYS[law]) {
    const label = document.createElement("label");
    label.textContent = `${key}${unit ? " (" + unit + ")" : ""} `;
    const input = document.createElement("input");
    input.type = "number";
    input.step = "any";
    input.id = `${side}-${key}`;
    input.value = values[key] ?? def;
    input.addEventListener("input", schedule);
    label.appendChild(input);
    box.appendChild(label);
  }
}

function pairSlider(id) {
  const range = $(id), num = $(`${id}-num`);
  range.addEventListener("input", () => { num.value = range.value; schedule(); });
  num.addEventListener("input", () => { range.value = num.value; schedule(); });
}

function setPair(id, v) {
  $(id).value = v;
  $(`${id}-num`).value = v;
}

function num(id) {
  return Number($(id).value);
}

function scenario() {
  const kind = $("kind").value;
  const s = {
    robot: { links: num("links"), length_m: num("length"), width_m: num("width"), mass_kg: num("mass") },
    gait: {
      kind,
      amplitude_deg: num("amplitude-num"),
      frequency_hz: num("frequency-num"),
      phase_lag_rad: num("phase-num"),
    },
    simulation: { model: $("model").value, max_cycles: num("max-cycles") },
  };
  if (kind !== "forward") s.gait.offset_deg = num("offset-num");
  if ($("substrate-mode").value === "preset") {
    s.substrate = { preset: $("preset").value };
  } else {
    s.substrate = {};
    for (const [side, key] of [["t", "tangential"], ["n", "normal"]]) {
      const law = $(`${side}-law`).value;
      const d = { law };
      for (const [k] of LAW_KEYS[law]) d[k] = num(`${side}-${k}`);
      s.substrate[key] = d;
    }
  }
  return s;
}

function schedule() {
  $("offset").disabled = $("offset-num").disabled = $("kind").value === "forward";
  clearTimeout(state.timer);
  state.timer = setTimeout(simulate, 150);
}

async function simulate() {
  if (state.controller) state.controller.abort();
  const controller = new AbortController();
  state.controller = controller;
  $("sim-state").textContent = "simulating…";
  const body = { scenario: scenario(), view: { cycles: num("view-cycles") || 1, frames_per_cycle: 40 } };
  try {
    const r = await fetch("/api/simulate", {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body), signal: controller.signal,
    });
    const data = await r.json();
    if (controller !== state.controller) return;
    if (!r.ok) throw new Error(data.error || `HTTP ${r.status}`);
    $("error").hidden = true;
    show(data);
  } catch (e) {
    if (e.name === "AbortError") return;
    $("error").textContent = e.message;
    $("error").hidden = false;
    $("sim-state").textContent = "error";
  }
}

function fmt(x, digits) {
  if (!Number.isFinite(x)) return "–";
  const s = x.toFixed(digits);
  return Number(s) === 0 ? (0).toFixed(digits) : s;
}

function show(data) {
  const m = data.metrics;
  state.result = data;
  state.view = null;
  state.t0 = performance.now();
  state.seq += 1;
  document.body.dataset.simSeq = String(state.seq);
  $("stride").textContent = `${fmt(m.stride_m * 1000, 2)} mm`;
  $("stride").title = `${fmt(m.stride_body_lengths, 4)} body lengths per cycle`;
  $("speed").textContent = `${fmt(m.velocity_m_per_h, 2)} m/h`;
  $("power").textContent = !Number.isFinite(m.power_w) ? "–"
    : m.power_w >= 1 ? `${m.power_w.toPrecision(3)} W` : `${(m.power_w * 1000).toPrecision(3)} mW`;
  $("heading").textContent = `${fmt(m.heading_change_deg_per_cycle, 2)}°/cycle`;
  $("steady").textContent = data.steady ? `after ${data.cycles} cycles` : `not after ${data.cycles}`;
  $("sim-state").textContent =
    `${data.links} links, ${data.law}, ${data.gait} gait, ${data.model}: ${fmt(data.elapsed_ms, 0)} ms on the server`;
  drawJoints(data);
}

function trailLinks(n) {
  return $("trail").value.split(",").map((s) => parseInt(s.trim(), 10))
    .filter((i) => Number.isInteger(i) && i >= 0 && i < n);
}

const TRAIL_COLOURS = ["#1f6feb", "#d97706", "#16a34a", "#9333ea", "#dc2626"];

// The frames turned so that the net motion over the cycles shown points right (as Fig. 4).
function levelled(data) {
  const poses = data.frames.poses, n = data.links;
  const mean = (f, c) => { let s = 0; for (let i = 0; i < n; i++) s += f[3 * i + c]; return s / n; };
  const a = poses[0], b = poses[poses.length - 1];
  const dx = mean(b, 0) - mean(a, 0), dy = mean(b, 1) - mean(a, 1);
  const moved = Math.hypot(dx, dy) > 0.05 * data.body_length_m;
  const rot = moved ? -Math.atan2(dy, dx) : 0;
  const c = Math.cos(rot), s = Math.sin(rot);
  return poses.map((f) => {
    const g = new Array(f.length);
    for (let i = 0; i < n; i++) {
      const x = f[3 * i], y = f[3 * i + 1];
      g[3 * i] = c * x - s * y; g[3 * i + 1] = s * x + c * y; g[3 * i + 2] = f[3 * i + 2] + rot;
    }
    return g;
  });
}

function drawBody(now) {
  requestAnimationFrame(drawBody);
  const data = state.result;
  const cv = $("body"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  if (!data) return;
  const poses = state.view || (state.view = levelled(data)), times = data.frames.times_s, n = data.links;
  const half = data.link_length_m / 2;
  let [x0, x1, y0, y1] = [Infinity, -Infinity, Infinity, -Infinity];
  for (const f of poses) for (let i = 0; i < n; i++) {
    x0 = Math.min(x0, f[3 * i]); x1 = Math.max(x1, f[3 * i]);
    y0 = Math.min(y0, f[3 * i + 1]); y1 = Math.max(y1, f[3 * i + 1]);
  }
  const pad = 1.5 * data.link_length_m;
  x0 -= pad; x1 += pad; y0 -= pad; y1 += pad;
  const scale = Math.min((cv.width - 20) / (x1 - x0), (cv.height - 40) / (y1 - y0));
  const ox = (cv.width - scale * (x1 - x0)) / 2, oy = (cv.height - 20 - scale * (y1 - y0)) / 2;
  const X = (x) => ox + scale * (x - x0), Y = (y) => cv.height - 20 - oy - scale * (y - y0);
  // Animation time: real time, looping over the cycles shown.
  const span = times[times.length - 1] || 1;
  const t = ((now - state.t0) / 1000) % span;
  let k = 0;
  while (k + 1 < times.length && times[k + 1] <= t) k++;
  // Trails of the chosen links (as the paper's Fig. 4), up to now, then faint ahead.
  trailLinks(n).forEach((i, c) => {
    g.strokeStyle = TRAIL_COLOURS[c % TRAIL_COLOURS.length];
    g.lineWidth = 1.5;
    g.beginPath();
    poses.forEach((f, j) => { if (j <= k) (j ? g.lineTo : g.moveTo).call(g, X(f[3 * i]), Y(f[3 * i + 1])); });
    g.stroke();
    g.globalAlpha = 0.25;
    g.beginPath();
    poses.forEach((f, j) => { if (j >= k) (j > k ? g.lineTo : g.moveTo).call(g, X(f[3 * i]), Y(f[3 * i + 1])); });
    g.stroke();
    g.globalAlpha = 1;
  });
  // The body now: each link a thick segment, the head (link N) marked.
  const f = poses[k];
  g.lineCap = "round";
  for (let i = 0; i < n; i++) {
    const x = f[3 * i], y = f[3 * i + 1], th = f[3 * i + 2];
    const dx = half * Math.cos(th), dy = half * Math.sin(th);
    g.strokeStyle = i === n - 1 ? "#b42318" : "#344054";
    g.lineWidth = Math.max(3, scale * data.link_width_m * 0.5);
    g.beginPath();
    g.moveTo(X(x - dx), Y(y - dy));
    g.lineTo(X(x + dx), Y(y + dy));
    g.stroke();
  }
  // Scale bar: one body length.
  const L = data.body_length_m;
  g.strokeStyle = "#667085"; g.lineWidth = 2; g.fillStyle = "#667085"; g.font = "12px system-ui";
  g.beginPath(); g.moveTo(10, cv.height - 8); g.lineTo(10 + scale * L, cv.height - 8); g.stroke();
  g.fillText(`${(L * 100).toFixed(1)} cm (1 body length)`, 12, cv.height - 14);
  g.fillText(`t = ${times[k].toFixed(2)} s of ${span.toFixed(2)} s shown; trails: links ${trailLinks(n).join(", ")} (0 = tail), head in red; view turned so the net motion points right`, 10, 16);
}

function drawJoints(data) {
  const cv = $("joints"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  const t = data.joints.times_s, a = data.joints.angles_deg;
  if (!t.length) return;
  const J = a[0].length;
  let amax = 1;
  for (const row of a) for (const v of row) amax = Math.max(amax, Math.abs(v));
  amax = Math.ceil(amax / 10) * 10;
  const left = 46, right = 10, top = 10, bottom = 28;
  const W = cv.width - left - right, H = cv.height - top - bottom;
  const X = (x) => left + W * x / t[t.length - 1], Y = (y) => top + H * (0.5 - y / (2 * amax));
  g.strokeStyle = "#d0d5dd"; g.fillStyle = "#667085"; g.font = "12px system-ui"; g.lineWidth = 1;
  for (const y of [-amax, -amax / 2, 0, amax / 2, amax]) {
    g.beginPath(); g.moveTo(left, Y(y)); g.lineTo(left + W, Y(y)); g.stroke();
    g.fillText(`${y}°`, 4, Y(y) + 4);
  }
  g.fillText("0", left, cv.height - 10);
  g.fillText(`t (s) → ${t[t.length - 1].toFixed(2)}`, left + W - 90, cv.height - 10);
  for (let j = 0; j < J; j++) {
    g.strokeStyle = `hsl(${(j * 300) / Math.max(1, J - 1)}, 70%, 45%)`;
    g.lineWidth = 1.5;
    g.beginPath();
    t.forEach((x, k) => (k ? g.lineTo : g.moveTo).call(g, X(x), Y(a[k][j])));
    g.stroke();
  }
  g.fillStyle = "#344054";
  g.fillText(`${J} joints (joint 1 red … joint ${J} violet)`, left + 8, top + 14);
}

// ---- Robot control ----------------------------------------------------------------------
function streamRequest() {
  const kind = $("target-kind").value;
  const req = {
    scenario: scenario(),
    target: { [kind]: $("target-path").value },
    overwrite: $("overwrite").checked,
    protocol: $("protocol").value,
    device: num("device"),
    baud: num("baud"),
    rate_hz: num("rate"),
  };
  if ($("seconds").value !== "") req.seconds = num("seconds");
  const cal = $("calibration").value.trim();
  if (cal) req.calibration = JSON.parse(cal);
  const safe = $("safe-pose").value.trim();
  if (safe && safe !== "neutral") req.safe_pose_deg = safe.split(",").map((s) => Number(s.trim()));
  return req;
}

async function post(url, body) {
  const r = await fetch(url, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  const data = await r.json();
  if (!r.ok) throw new Error(data.error || `HTTP ${r.status}`);
  return data;
}

function showStream(s) {
  $("stream-state").textContent = s.state + (s.safe_pose_sent ? " (safe pose sent)" : "");
  $("stream-frames").textContent = String(s.frames);
  $("stream-rate").textContent = s.rate_hz ? `${fmt(s.achieved_hz, 1)} Hz of ${s.rate_hz} Hz` : "–";
  $("stream-what").textContent = s.gait ? `${s.gait} → ${s.target} (${s.protocol})` : "–";
  const errors = s.errors || [];
  $("stream-errors").hidden = errors.length === 0;
  $("stream-errors").textContent = errors.join("\n");
  const running = s.state === "streaming" || s.state === "stopping";
  $("stream-start").disabled = running;
  document.body.dataset.streamState = s.state;
}

// The answer to this tab's last start or stop (the polled state shows the stream's own errors).
function streamMessage(text) {
  $("stream-message").textContent = text || "";
  $("stream-message").hidden = !text;
}

async function startStream() {
  try {
    streamMessage("");
    showStream(await post("/api/stream/start", streamRequest()));
  } catch (e) { streamMessage(`not started: ${e.message}`); }
}

async function stopStream() {
  try {
    streamMessage("");
    showStream(await post("/api/stream/stop", {}));
  } catch (e) { streamMessage(`stop failed: ${e.message}`); }
}

async function poll() {
  try {
    const r = await fetch("/api/stream");
    if (r.ok) showStream(await r.json());
  } catch (_) { /* the server went away; keep trying */ }
  setTimeout(poll, 500);
}

// ---- Start-up -----------------------------------------------------------------------------
async function init() {
  const info = await (await fetch("/api/info")).json();
  for (const p of info.presets) $("preset").add(new Option(p, p));
  for (const p of info.protocols) $("protocol").add(new Option(p, p));
  $("port-note").textContent = (info.serialport
    ? "Serial ports are built in."
    : "This build has no serial ports (rebuild with --features serialport); capture files work.")
    + ` Capture files are written into ${info.capture_dir} (a plain file name).`;
  if (info.port) { $("target-kind").value = "port"; $("target-path").value = info.port; }
  const s = info.scenario || {};
  const r = s.robot || {}, g = s.gait || {}, sub = s.substrate || {}, sim = s.simulation || {};
  if (r.links) $("links").value = r.links;
  if (r.length_m) $("length").value = r.length_m;
  if (r.width_m) $("width").value = r.width_m;
  if (r.mass_kg) $("mass").value = r.mass_kg;
  if (sim.model) $("model").value = sim.model;
  if (sim.max_cycles) $("max-cycles").value = Math.min(200, sim.max_cycles);
  const kind = { "in-place-rotation": "rotation", "parallel-parking": "parking" }[g.kind] || g.kind;
  if (kind) $("kind").value = kind;
  if (g.amplitude_deg !== undefined) setPair("amplitude", g.amplitude_deg);
  if (g.frequency_hz !== undefined) setPair("frequency", g.frequency_hz);
  if (g.offset_deg !== undefined) setPair("offset", g.offset_deg);
  const links = num("links");
  const lag = g.phase_lag_rad ?? (g.phase_lag ? null : (2 * Math.PI) / links);
  setPair("phase", (lag ?? (2 * Math.PI) / links).toFixed(4));
  if (sub.preset) {
    $("preset").value = sub.preset;
  } else if (sub.tangential && sub.normal) {
    $("substrate-mode").value = "laws";
  }
  $("t-law").value = sub.tangential?.law || "viscous";
  $("n-law").value = sub.normal?.law || "viscous";
  lawFields("t", $("t-law").value, sub.tangential);
  lawFields("n", $("n-law").value, sub.normal);
  for (const id of ["amplitude", "frequency", "phase", "offset"]) pairSlider(id);
  for (const id of ["kind", "preset", "links", "length", "width", "mass", "model", "max-cycles", "view-cycles"]) {
    $(id).addEventListener("input", schedule);
  }
  $("links").addEventListener("change", () => setPair("phase", ((2 * Math.PI) / num("links")).toFixed(4)));
  $("substrate-mode").addEventListener("input", () => {
    $("laws").hidden = $("substrate-mode").value !== "laws";
    $("preset-row").hidden = !$("laws").hidden;
    schedule();
  });
  $("laws").hidden = $("substrate-mode").value !== "laws";
  $("preset-row").hidden = !$("laws").hidden;
  for (const side of ["t", "n"]) {
    $(`${side}-law`).addEventListener("input", () => { lawFields(side, $(`${side}-law`).value); schedule(); });
  }
  $("stream-start").addEventListener("click", startStream);
  $("stream-stop").addEventListener("click", stopStream);
  schedule();
  poll();
  requestAnimationFrame(drawBody);
}

init().catch((e) => { $("error").textContent = `cannot start: ${e.message}`; $("error").hidden = false; });
