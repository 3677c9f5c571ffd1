// swingboard therapist panel: draws what the server pushes, sends controls, shows the bed's answers.
// Nothing here changes the bed's state on its own: every control waits for the node's answer.
"use strict";
const token = new URLSearchParams(location.search).get("token");
const withToken = (path) => token ? `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(token)}` : path;
const $ = (id) => document.getElementById(id);
const WINDOW_S = 30;          // plot window, s of the bed's clock
const LOST_AFTER_MS = 1000;   // no picture from the panel server for this long: say so
const samples = [];
let lastPicture = 0, serverUp = false, bedUp = false, socket = null;

function fmtTime(seconds) {
  if (seconds === null || seconds === undefined) return "-";
  const s = Math.max(0, Math.round(seconds));
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
}

function setBanner() {
  const banner = $("connection");
  if (!serverUp) {
    banner.className = "banner lost"; banner.textContent = "PANEL SERVER NOT REACHABLE - the values below are not live";
  } else if (!bedUp) {
    banner.className = "banner lost"; banner.textContent = "BED NOT CONNECTED: " + (window.lastReason || "");
  } else {
    banner.className = "banner ok"; banner.textContent = "bed connected" + (window.simulated ? " (simulated bed)" : "");
  }
  const live = serverUp && bedUp;
  document.querySelectorAll("button[data-action], button[data-name]").forEach((b) => {
    if (!b.classList.contains("pending")) b.disabled = !live;
  });
}

function render(p) {
  lastPicture = Date.now(); serverUp = true; bedUp = p.connected; window.lastReason = p.reason;
  const s = p.session;
  $("session-state").textContent = s ? s.state : "-";
  $("session-profile").textContent = s ? s.profile : "-";
  $("session-cycle").textContent = s ? (s.cycles_total ? `${s.cycle} of ${s.cycles_total}` : `${s.cycle}`) : "-";
  $("session-left").textContent = s ? fmtTime(s.remaining) : "-";
  $("session-range").textContent = s ? `+${s.range_flexion_deg.toFixed(1)} / ${s.range_extension_deg.toFixed(1)} deg` : "-";
  $("session-event").textContent = s ? (s.last_event || "-") : "-";
  const f = p.safety, level = $("safety-level");
  // A status the panel could not verify is never shown as a plain OK (docs/panel-and-live-view.md).
  level.className = "level " + (f && bedUp ? (f.verified ? f.level : "unverified") : "unknown");
  level.textContent = f ? f.level + (f.latched ? " (latched)" : "") + (f.verified ? "" : " - not verified") : "-";
  $("safety-auth").textContent = [f ? f.auth : "", p.ignored ? p.ignored.text : ""].filter(Boolean).join("; ");
  $("safety-category").textContent = f && f.level === "STOP" ? f.stop_category : "";
  const causes = $("safety-causes");
  causes.replaceChildren(...(f ? f.causes : []).map((c) => {
    const li = document.createElement("li"); li.textContent = `${c.level}: ${c.text}`; return li;
  }));
  if (p.sample) {
    window.simulated = p.sample.simulated;
    const last = samples[samples.length - 1];
    if (!last || p.sample.t !== last.t) {
      if (last && p.sample.t < last.t) samples.length = 0;   // the bed's clock restarted
      samples.push(p.sample);
    }
    while (samples.length && samples[samples.length - 1].t - samples[0].t > WINDOW_S) samples.shift();
    $("angle-value").textContent = `${p.sample.angle_deg.toFixed(2)} deg` +
      (p.sample.setpoint_deg === null ? "" : ` (setpoint ${p.sample.setpoint_deg.toFixed(2)})`);
    $("speed-value").textContent = `${p.sample.speed.toFixed(3)} m/s`;
  }
  if (p.report) { $("report").hidden = false; $("report-link").href = withToken(p.report); }
  setBanner();
  draw();
}

function plot(canvas, series, unit) {
  const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height, left = 48, bottom = 18;
  ctx.clearRect(0, 0, w, h);
  const values = series.flatMap((s) => samples.map(s.get).filter((v) => v !== null && v !== undefined));
  if (!samples.length || !values.length) return;
  let lo = Math.min(...values), hi = Math.max(...values);
  if (hi - lo < 1e-6) { lo -= 1; hi += 1; }
  const pad = 0.08 * (hi - lo); lo -= pad; hi += pad;
  const t1 = samples[samples.length - 1].t, t0 = t1 - WINDOW_S;
  const x = (t) => left + (w - left - 4) * (t - t0) / WINDOW_S;
  const y = (v) => 4 + (h - bottom - 8) * (hi - v) / (hi - lo);
  ctx.strokeStyle = "#d9e2ec"; ctx.fillStyle = "#52606d"; ctx.font = "11px sans-serif"; ctx.lineWidth = 1;
  for (let i = 0; i <= 4; i++) {
    const v = lo + (hi - lo) * i / 4;
    ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(w, y(v)); ctx.stroke();
    ctx.fillText(v.toFixed(Math.abs(hi - lo) < 1 ? 3 : 1), 2, y(v) + 4);
  }
  ctx.fillText(unit, 2, h - 4); ctx.fillText(`last ${WINDOW_S} s`, w - 60, h - 4);
  for (const s of series) {
    ctx.strokeStyle = s.colour; ctx.lineWidth = 2; ctx.beginPath();
    let started = false;
    for (const sample of samples) {
      const v = s.get(sample);
      if (v === null || v === undefined) { started = false; continue; }
      if (!started) { ctx.moveTo(x(sample.t), y(v)); started = true; } else ctx.lineTo(x(sample.t), y(v));
    }
    ctx.stroke();
  }
}

function draw() {
  plot($("angle-plot"), [{get: (s) => s.setpoint_deg, colour: "#ff7f0e"}, {get: (s) => s.angle_deg, colour: "#1f77b4"}], "deg");
  plot($("speed-plot"), [{get: (s) => s.speed, colour: "#2ca02c"}], "m/s");
}

function showAnswer(result) {
  const a = $("answer");
  a.textContent = result.message; a.className = "answer " + (result.ok ? "done" : "refused");
}

async function post(path, body, button) {
  if (button) { button.classList.add("pending"); button.disabled = true; }
  try {
    const response = await fetch(withToken(path), {method: "POST", headers: {"Content-Type": "application/json"},
                                                   body: JSON.stringify(body)});
    const result = await response.json();
    showAnswer(result);
    return result;
  } catch (error) {
    showAnswer({ok: false, message: `no answer from the panel server (${error})`});
    return {ok: false};
  } finally {
    if (button) { button.classList.remove("pending"); }
    setBanner();
  }
}

async function loadSettings() {
  try {
    const response = await fetch(withToken("api/settings"));
    if (!response.ok) return;
    const data = await response.json();
    for (const [name, info] of Object.entries(data.settings)) {
      const input = $("input-" + name);
      if (!input) continue;
      input.value = info.value;
      if (info.min !== null) { input.min = info.min; input.max = info.max; }
      input.title = `${info.description} [${info.min} .. ${info.max}]`;
    }
    const select = $("input-preset");
    select.replaceChildren(...data.presets.map((name) => { const o = document.createElement("option"); o.textContent = name; return o; }));
  } catch (error) { /* the banner says why */ }
}

document.querySelectorAll("button[data-action]").forEach((b) =>
  b.addEventListener("click", () => post("api/command", {action: b.dataset.action}, b)));
$("estop").addEventListener("click", () => post("api/command", {action: "estop"}, null));
document.querySelectorAll("button[data-name]").forEach((b) => b.addEventListener("click", async () => {
  const result = await post("api/parameter", {name: b.dataset.name, value: $("input-" + b.dataset.name).value}, b);
  if (result.ok) loadSettings();
}));

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  socket = new WebSocket(withToken(`${scheme}://${location.host}${location.pathname.replace(/[^/]*$/, "")}ws`));
  socket.onopen = () => loadSettings();
  socket.onmessage = (event) => render(JSON.parse(event.data));
  socket.onclose = () => { serverUp = false; setBanner(); setTimeout(connect, 1000); };
}
setInterval(() => { if (serverUp && Date.now() - lastPicture > LOST_AFTER_MS) { serverUp = false; setBanner(); } }, 250);
setBanner();
connect();
