// nereis console: the page only draws; every simulation runs on the server (POST /api/simulate),
// the steady-state cycles of a gait or, with steering on, the closed loop and its path.
const $ = (id) => document.getElementById(id);
const state = {
  result: null, seq: 0, controller: null, timer: null, t0: performance.now(),
  // The start file's scenario: what the page has no field for is sent back as it came.
  base: {},
  // Closed loop: the waypoints [[x, y], ...] (m), the plot's world <-> canvas mapping, a drag.
  waypoints: [], plot: null, drag: null,
};

// Which [gait] keys each kind takes (the scenario schema's rules).
const PHASE_LAG_KINDS = ["forward", "turning", "rotation", "parking", "cpg"];
const OFFSET_KINDS = ["turning", "rotation", "parking", "serpenoid", "cpg"];
const STEERABLE_KINDS = ["forward", "turning", "serpenoid", "cpg"];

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

function clone(x) {
  return x === undefined ? undefined : JSON.parse(JSON.stringify(x));
}

function gaitSpec() {
  const kind = $("kind").value;
  const base = state.base.gait || {};
  const g = { kind, frequency_hz: num("frequency-num") };
  if (kind !== "table") g.amplitude_deg = num("amplitude-num");
  if (PHASE_LAG_KINDS.includes(kind)) g.phase_lag_rad = num("phase-num");
  if (OFFSET_KINDS.includes(kind)) g.offset_deg = num("offset-num");
  if (kind === "serpenoid") {
    g.wavelengths = num("wavelengths");
    g.direction = $("direction").value;
  }
  if (kind === "table") Object.assign(g, JSON.parse($("table").value || "{}"));
  // Keys of the start file's gait the page has no field for (ramp_s, [gait.cpg]).
  if (base.kind === kind) {
    if (base.ramp_s !== undefined) g.ramp_s = base.ramp_s;
    if (kind === "cpg" && base.cpg) g.cpg = clone(base.cpg);
  }
  return g;
}

function waypointsText() {
  return state.waypoints.map(([x, y]) => `${+x.toFixed(4)}, ${+y.toFixed(4)}`).join("\n");
}

// The waypoints box, one "x, y" per line (m); a line that is not two numbers is an error.
function readWaypoints() {
  const points = [];
  for (const [i, line] of $("waypoints").value.split("\n").entries()) {
    if (!line.trim()) continue;
    const xy = line.split(/[,;\s]+/).filter((t) => t).map(Number);
    if (xy.length !== 2 || !xy.every(Number.isFinite)) {
      throw new Error(`waypoint line ${i + 1} "${line.trim()}": expected two numbers x, y (m)`);
    }
    points.push(xy);
  }
  state.waypoints = points;
}

function controlSpec() {
  const kind = $("control-kind").value;
  if (kind === "off") return undefined;
  const c = {
    kind,
    kp: num("kp"), ki: num("ki"), rate_hz: num("control-rate"),
    max_offset_deg: num("max-offset"), max_time_s: num("max-time"),
  };
  // Empty: the turn map is measured (a given sense is checked against it).
  if ($("turn-sense").value) c.turn_sense = $("turn-sense").value;
  if (kind === "waypoints") {
    c.waypoints = state.waypoints;
    c.arrival_radius_m = num("arrival-radius");
  } else {
    c.target_heading_deg = num("target-heading");
  }
  return c;
}

function scenario() {
  const s = clone(state.base) || {};
  delete s.control;
  if (state.perLink) {
    s.robot = { link: clone(state.base.robot.link) };
  } else {
    s.robot = { links: num("links"), length_m: num("length"), width_m: num("width"), mass_kg: num("mass") };
  }
  s.gait = gaitSpec();
  s.simulation = Object.assign(s.simulation || {}, { model: $("model").value, max_cycles: num("max-cycles") });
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
  const c = controlSpec();
  if (c) s.control = c;
  return s;
}

// Shows the fields of the chosen gait kind and steering mode only.
function showFields() {
  const kind = $("kind").value, control = $("control-kind").value;
  const shown = {
    "amplitude-row": kind !== "table",
    "phase-row": PHASE_LAG_KINDS.includes(kind),
    "offset-row": OFFSET_KINDS.includes(kind),
    "serpenoid-row": kind === "serpenoid",
    "table-row": kind === "table",
    "waypoint-fields": control === "waypoints",
    "heading-fields": control === "heading",
    "loop-fields": control !== "off",
  };
  for (const [id, on] of Object.entries(shown)) $(id).hidden = !on;
  const steering = control !== "off";
  $("readouts").hidden = steering;
  $("loop-readouts").hidden = !steering;
  $("joints-box").hidden = steering;
  $("plot-hint").textContent = control === "waypoints"
    ? "Click the plot to add a waypoint; drag one to move it; right-click one to remove it."
    : control === "heading" ? "The closed loop holds the target heading."
    : "Choose steering: waypoints, then click the plot to set them.";
}

// `data-sim-pending` on the body is "1" from a change until its (debounced) simulation has
// answered, "0" when the page is idle: what a test waits on instead of a fixed time.
function pending(flag) {
  document.body.dataset.simPending = flag ? "1" : "0";
}

function schedule() {
  showFields();
  clearTimeout(state.timer);
  pending(true);
  state.timer = setTimeout(() => { state.timer = null; simulate(); }, 150);
}

async function simulate() {
  if (state.controller) state.controller.abort();
  const controller = new AbortController();
  state.controller = controller;
  $("sim-state").textContent = "simulating…";
  try {
    const body = { scenario: scenario(), view: { cycles: num("view-cycles") || 1, frames_per_cycle: 40 } };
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
  } finally {
    // Idle once the newest request has answered and no change waits for its debounce.
    if (controller === state.controller && state.timer === null) pending(false);
  }
}

function fmt(x, digits) {
  if (!Number.isFinite(x)) return "–";
  const s = x.toFixed(digits);
  return Number(s) === 0 ? (0).toFixed(digits) : s;
}

function show(data) {
  if (data.closed_loop) return showLoop(data);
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

function showLoop(data) {
  state.result = data;
  state.view = null;
  state.seq += 1;
  document.body.dataset.simSeq = String(state.seq);
  document.body.dataset.pathPoints = String(data.path.com_m.length);
  const n = data.waypoints.length;
  $("reached").textContent = data.control === "waypoints"
    ? (data.reached ? `all ${n} waypoint${n === 1 ? "" : "s"}` : "no (time limit)")
    : "holding (time limit)";
  $("loop-time").textContent = `${fmt(data.time_s, 2)} s`;
  $("path-length").textContent = `${fmt(data.path_length_m, 3)} m`;
  const [fx, fy] = data.final_position_m;
  $("final-position").textContent = `(${fmt(fx, 3)}, ${fmt(fy, 3)}) m`;
  $("sim-state").textContent =
    `closed loop (${data.control}), ${data.links} links, ${data.law}, ${data.gait} gait, ${data.model}: ${fmt(data.elapsed_ms, 0)} ms on the server`;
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

// A round step for grid lines about a sixth of the span.
function gridStep(span) {
  const raw = span / 6, p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((k) => k * p).find((k) => k >= raw);
}

// The world frame of the closed loop (m, +x right, +y up, the start at the origin): the
// waypoints, the path and the final body, at least 0.2 m across, with a margin to click in;
// with none of them, -0.1 to 0.5 m along x.
function plotFrame(cv, data) {
  const empty = !data && state.waypoints.length === 0;
  let [x0, x1, y0, y1] = empty ? [-0.1, 0.5, -0.3, 0.3] : [0, 0, 0, 0];
  const take = (x, y) => { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); };
  for (const [x, y] of state.waypoints) take(x, y);
  if (data) {
    for (const [x, y] of data.path.com_m) take(x, y);
    for (let i = 0; i < data.links; i++) take(data.body[3 * i], data.body[3 * i + 1]);
  }
  const span = Math.max(x1 - x0, y1 - y0, 0.2), pad = 0.15 * span;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  x0 = Math.min(x0, cx - span / 2); x1 = Math.max(x1, cx + span / 2);
  y0 = Math.min(y0, cy - span / 2); y1 = Math.max(y1, cy + span / 2);
  x0 -= pad; x1 += pad; y0 -= pad; y1 += pad;
  const left = 10, bottom = 24, top = 24, W = cv.width - 2 * left, H = cv.height - top - bottom;
  const scale = Math.min(W / (x1 - x0), H / (y1 - y0));
  const ox = left + (W - scale * (x1 - x0)) / 2, oy = top + (H - scale * (y1 - y0)) / 2;
  return {
    scale, x0, x1, y0, y1,
    X: (x) => ox + scale * (x - x0),
    Y: (y) => oy + scale * (y1 - y),
    toWorld: (px, py) => [x0 + (px - ox) / scale, y1 - (py - oy) / scale],
  };
}

function drawPath(cv, g) {
  const data = state.result && state.result.closed_loop ? state.result : null;
  // While a waypoint is dragged the frame stays put under the pointer.
  const f = state.drag ? state.plot : plotFrame(cv, data);
  state.plot = f;
  const { X, Y } = f;
  const step = gridStep(Math.max(f.x1 - f.x0, f.y1 - f.y0));
  g.lineWidth = 1; g.strokeStyle = "#eaecf0"; g.fillStyle = "#98a2b3"; g.font = "11px system-ui";
  for (let x = Math.ceil(f.x0 / step) * step; x <= f.x1; x += step) {
    g.beginPath(); g.moveTo(X(x), Y(f.y0)); g.lineTo(X(x), Y(f.y1)); g.stroke();
    g.fillText(`${+x.toFixed(3)}`, X(x) + 2, cv.height - 6);
  }
  for (let y = Math.ceil(f.y0 / step) * step; y <= f.y1; y += step) {
    g.beginPath(); g.moveTo(X(f.x0), Y(y)); g.lineTo(X(f.x1), Y(y)); g.stroke();
    g.fillText(`${+y.toFixed(3)}`, 2, Y(y) - 2);
  }
  // The start (the origin) and the path of the centre of mass.
  g.fillStyle = "#667085";
  g.beginPath(); g.arc(X(0), Y(0), 3, 0, 2 * Math.PI); g.fill();
  if (data) {
    g.strokeStyle = "#1f6feb"; g.lineWidth = 2;
    g.beginPath();
    data.path.com_m.forEach(([x, y], k) => (k ? g.lineTo : g.moveTo).call(g, X(x), Y(y)));
    g.stroke();
    // The body at the end.
    const half = data.link_length_m / 2;
    g.lineCap = "round";
    for (let i = 0; i < data.links; i++) {
      const x = data.body[3 * i], y = data.body[3 * i + 1], th = data.body[3 * i + 2];
      const dx = half * Math.cos(th), dy = half * Math.sin(th);
      g.strokeStyle = i === data.links - 1 ? "#b42318" : "#344054";
      g.lineWidth = Math.max(2, f.scale * data.link_width_m * 0.5);
      g.beginPath(); g.moveTo(X(x - dx), Y(y - dy)); g.lineTo(X(x + dx), Y(y + dy)); g.stroke();
    }
  }
  // The waypoints, numbered, with their arrival circles.
  const radius = num("arrival-radius") || 0;
  state.waypoints.forEach(([x, y], i) => {
    g.strokeStyle = "#d97706"; g.fillStyle = "#d97706"; g.lineWidth = 1.5;
    g.setLineDash([4, 3]);
    g.beginPath(); g.arc(X(x), Y(y), Math.max(4, f.scale * radius), 0, 2 * Math.PI); g.stroke();
    g.setLineDash([]);
    g.beginPath(); g.arc(X(x), Y(y), 5, 0, 2 * Math.PI); g.fill();
    g.fillStyle = "#344054"; g.font = "12px system-ui";
    g.fillText(String(i + 1), X(x) + 7, Y(y) - 7);
  });
  g.fillStyle = "#667085"; g.font = "12px system-ui";
  const what = data
    ? `centre-of-mass path over ${data.time_s.toFixed(1)} s (blue), final body (head red)`
    : "no closed-loop run yet";
  g.fillText(`x, y in m (start at 0, grid ${+step.toPrecision(3)} m): ${what}; waypoints orange`, 10, 16);
}

function drawBody(now) {
  requestAnimationFrame(drawBody);
  const data = state.result;
  const cv = $("body"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  if ($("control-kind").value !== "off") return drawPath(cv, g);
  state.plot = null;
  if (!data || data.closed_loop) return;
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

// ---- Waypoints on the plot -------------------------------------------------------------
// The canvas pixel under a pointer event (the canvas is scaled by CSS).
function canvasPoint(cv, e) {
  const r = cv.getBoundingClientRect();
  return [(e.clientX - r.left) * cv.width / r.width, (e.clientY - r.top) * cv.height / r.height];
}

// The waypoint within 10 pixels of a canvas point, if any.
function nearWaypoint(px, py) {
  const f = state.plot;
  let best = -1, dist = 10;
  state.waypoints.forEach(([x, y], i) => {
    const d = Math.hypot(f.X(x) - px, f.Y(y) - py);
    if (d <= dist) { best = i; dist = d; }
  });
  return best;
}

function setWaypoints(points) {
  state.waypoints = points;
  $("waypoints").value = waypointsText();
  document.body.dataset.waypoints = String(points.length);
}

function plotEvents(cv) {
  cv.addEventListener("pointerdown", (e) => {
    if ($("control-kind").value !== "waypoints" || !state.plot || e.button !== 0) return;
    const [px, py] = canvasPoint(cv, e);
    const i = nearWaypoint(px, py);
    if (i >= 0) {
      state.drag = i;
      cv.setPointerCapture(e.pointerId);
    } else {
      setWaypoints([...state.waypoints, state.plot.toWorld(px, py).map((v) => +v.toFixed(4))]);
      schedule();
    }
  });
  cv.addEventListener("pointermove", (e) => {
    if (state.drag === null) return;
    const [px, py] = canvasPoint(cv, e);
    const points = state.waypoints.slice();
    points[state.drag] = state.plot.toWorld(px, py).map((v) => +v.toFixed(4));
    setWaypoints(points);
  });
  const drop = () => {
    if (state.drag === null) return;
    state.drag = null;
    schedule();
  };
  cv.addEventListener("pointerup", drop);
  cv.addEventListener("pointercancel", drop);
  cv.addEventListener("contextmenu", (e) => {
    if ($("control-kind").value !== "waypoints" || !state.plot) return;
    const [px, py] = canvasPoint(cv, e);
    const i = nearWaypoint(px, py);
    if (i >= 0) {
      e.preventDefault();
      setWaypoints(state.waypoints.filter((_, k) => k !== i));
      schedule();
    }
  });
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
  // The kinds are the server's (the library's one spelling each); the start file's kind was
  // checked by the server, so an unknown one is the page's own fault: say so.
  $("kind").innerHTML = "";
  for (const k of info.gait_kinds) $("kind").add(new Option(k, k));
  if (g.kind && !info.gait_kinds.includes(g.kind)) {
    throw new Error(`the start file's gait kind "${g.kind}" is not one of ${info.gait_kinds.join(", ")}`);
  }
  state.base = clone(s);
  state.perLink = Array.isArray(r.link);
  if (state.perLink) {
    $("links").value = r.link.length;
    for (const id of ["links", "length", "width", "mass"]) $(id).disabled = true;
    $("robot-note").textContent = `${r.link.length} links one by one, from the start file`;
  }
  $("kind").value = g.kind || "forward";
  if (g.amplitude_deg !== undefined) setPair("amplitude", g.amplitude_deg);
  if (g.frequency_hz !== undefined) setPair("frequency", g.frequency_hz);
  if (g.offset_deg !== undefined) setPair("offset", g.offset_deg);
  if (g.wavelengths !== undefined) $("wavelengths").value = g.wavelengths;
  if (g.direction) $("direction").value = g.direction;
  const links = num("links");
  const tableDefault = {
    amplitudes_deg: Array.from({ length: links - 1 }, () => 30),
    phases_rad: Array.from({ length: links - 1 }, (_, i) => +((links - 1 - i) * 2 * Math.PI / links).toFixed(4)),
    offsets_deg: Array.from({ length: links - 1 }, () => 0),
  };
  const table = g.kind === "table"
    ? { amplitudes_deg: g.amplitudes_deg, phases_rad: g.phases_rad, offsets_deg: g.offsets_deg ?? tableDefault.offsets_deg }
    : tableDefault;
  $("table").value = JSON.stringify(table);
  // The server resolves a text phase lag ("2pi/N") of the start file into phase_lag_rad.
  setPair("phase", (g.phase_lag_rad ?? (2 * Math.PI) / links).toFixed(4));
  const c = s.control;
  if (c) {
    $("control-kind").value = c.kind || "heading";
    state.waypoints = clone(c.waypoints || []);
    for (const [id, key] of [["kp", "kp"], ["ki", "ki"], ["control-rate", "rate_hz"], ["max-offset", "max_offset_deg"],
      ["max-time", "max_time_s"], ["arrival-radius", "arrival_radius_m"], ["target-heading", "target_heading_deg"]]) {
      if (c[key] !== undefined) $(id).value = c[key];
    }
    $("turn-sense").value = c.turn_sense || "";
  }
  $("waypoints").value = waypointsText();
  $("max-time").max = info.limits.control_time_s;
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
  document.body.dataset.waypoints = String(state.waypoints.length);
  for (const id of ["kind", "preset", "links", "length", "width", "mass", "model", "max-cycles", "view-cycles"]) {
    $(id).addEventListener("input", schedule);
  }
  $("links").addEventListener("change", () => setPair("phase", ((2 * Math.PI) / num("links")).toFixed(4)));
  for (const id of ["wavelengths", "direction", "table", "control-kind", "kp", "ki", "control-rate", "max-offset",
    "max-time", "arrival-radius", "target-heading", "turn-sense"]) {
    $(id).addEventListener("input", schedule);
  }
  $("waypoints").addEventListener("input", () => {
    try {
      readWaypoints();
      document.body.dataset.waypoints = String(state.waypoints.length);
      schedule();
    } catch (e) { $("error").textContent = e.message; $("error").hidden = false; }
  });
  $("clear-waypoints").addEventListener("click", () => { setWaypoints([]); schedule(); });
  plotEvents($("body"));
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
