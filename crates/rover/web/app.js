// The rover dashboard: readings and status from /api/ws, drives back to it.
// Our own code; the page loads nothing from anywhere but this server.
"use strict";

const HISTORY = 150;            // samples kept per chart (15 s at 10 Hz)
const SEND_PERIOD_MS = 50;      // drives go out at least every 100 ms
const KEY_SPEED = 60;           // percent for keyboard driving

const $ = (id) => document.getElementById(id);
const series = { accel: [], gyro: [], tof: [], currents: [] };
let ws = null;
let me = null;
let status = null;
let mode = "arcade";
const sticks = {};              // pad id -> {x, y} in -1..1 while held
const keys = new Set();
let wasDriving = false;

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(scheme + "://" + location.host + "/api/ws");
  ws.onopen = () => setLink("connected", true);
  ws.onclose = () => {
    setLink("server lost", false);
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch (e) { return; }
    if (msg.hello) me = msg.hello.client;
    if (msg.error) $("sent").textContent = msg.error;
    if ("reading" in msg) onReading(msg.reading);
    if (msg.status) onStatus(msg.status);
  };
}

function send(obj) {
  if (ws && ws.readyState === WebSocket.OPEN) {
    ws.send(JSON.stringify(obj));
    return true;
  }
  return false;
}

function setLink(text, ok) {
  const el = $("link-state");
  el.textContent = text;
  el.className = "pill " + (ok ? "ok" : "bad");
}

function push(list, value) {
  list.push(value);
  if (list.length > HISTORY) list.shift();
}

const fmt = (v, d) => (v === null || v === undefined ? "-" : Number(v).toFixed(d));

function onReading(r) {
  if (!r) return;
  push(series.accel, r.accel_mps2);
  push(series.gyro, r.gyro_rad_s);
  push(series.tof, [r.tof_m === null ? NaN : r.tof_m]);
  push(series.currents, r.currents_a);
  $("accel-value").textContent = r.accel_mps2.map((v) => fmt(v, 2)).join(" ");
  $("gyro-value").textContent = r.gyro_rad_s.map((v) => fmt(v, 3)).join(" ");
  $("tof-value").textContent = r.tof_m === null ? "off" : fmt(r.tof_m, 3);
  $("currents-value").textContent = r.currents_a.map((v) => fmt(v, 2)).join(" ");
  const fs = status ? Math.max(...status.csa_full_scale_a) : 3.3;
  draw("chart-accel", series.accel, [-20, 20]);
  draw("chart-gyro", series.gyro, [-5, 5]);
  draw("chart-tof", series.tof, [0, 2]);
  draw("chart-currents", series.currents, [-fs, fs]);
}

const COLORS = ["#ff6b6b", "#6bd36b", "#6bb0ff", "#e6c14a"];

function draw(id, data, range) {
  const c = $(id);
  const w = c.clientWidth, h = c.clientHeight;
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  const g = c.getContext("2d");
  g.clearRect(0, 0, w, h);
  let [lo, hi] = range;
  for (const row of data) for (const v of row) if (isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  const y = (v) => h - ((v - lo) / (hi - lo || 1)) * h;
  g.strokeStyle = "#333a44";
  g.beginPath(); g.moveTo(0, y(0)); g.lineTo(w, y(0)); g.stroke();
  const n = data.length ? data[0].length : 0;
  for (let k = 0; k < n; k++) {
    g.strokeStyle = COLORS[k % COLORS.length];
    g.beginPath();
    let started = false;
    data.forEach((row, i) => {
      const v = row[k];
      if (!isFinite(v)) { started = false; return; }
      const px = (i / (HISTORY - 1)) * w;
      if (started) g.lineTo(px, y(v)); else { g.moveTo(px, y(v)); started = true; }
    });
    g.stroke();
  }
}

function onStatus(s) {
  status = s;
  s.throttles.forEach((t, i) => {
    const fill = $("throttle-" + (i + 1));
    fill.style.width = Math.abs(t) / 2 + "%";
    fill.style.left = t >= 0 ? "50%" : 50 - Math.abs(t) / 2 + "%";
    fill.className = "fill" + (t < 0 ? " rev" : "");
    $("throttle-" + (i + 1) + "-text").textContent = t;
  });
  const d = $("driver");
  if (s.driver === null) { d.textContent = "nobody drives"; d.className = "pill"; }
  else if (s.driver === me) { d.textContent = "you drive"; d.className = "pill you"; }
  else { d.textContent = "client " + s.driver + " drives"; d.className = "pill bad"; }
  $("take").style.display = s.driver !== null && s.driver !== me ? "" : "none";
  $("release").style.display = s.driver === me ? "" : "none";
  if (!s.link_ok) setLink("board: " + s.link_error, false);
  else if (ws && ws.readyState === WebSocket.OPEN) setLink("connected: " + s.link, true);
  $("csa").textContent = "(full scale ±" + s.csa_full_scale_a.map((v) => fmt(v, 2)).join("/") + " A)";
  const st = s.stats;
  const rows = [
    ["link", s.link],
    ["telemetry", s.telemetry ? "on" : "off"],
    ["commands sent", st.commands_sent],
    ["responses", st.responses],
    ["timeouts", st.timeouts],
    ["retries", st.retries],
    ["BUSY", st.busy],
    ["CRC drops", st.crc_drops],
    ["loss", (st.loss * 100).toFixed(1) + " %"],
    ["latency p50", fmt(st.latency_p50_ms, 2) + " ms"],
    ["latency p99", fmt(st.latency_p99_ms, 2) + " ms"],
    ["drive timeout", s.drive_timeout_ms + " ms"],
  ];
  if (s.ble_role) rows.push(["BLE role", s.ble_role]);
  if (s.leds) rows.push(["LEDs", s.leds.join(" ")]);
  const body = $("stats").tBodies[0];
  body.replaceChildren(...rows.map(([k, v]) => {
    const tr = document.createElement("tr");
    const a = document.createElement("td"); a.textContent = k;
    const b = document.createElement("td"); b.textContent = v;
    tr.append(a, b);
    return tr;
  }));
}

// ---- input: pads and keys -------------------------------------------------

function setupPad(pad) {
  const knob = pad.querySelector(".knob");
  const onlyY = pad.dataset.axes === "y";
  const place = (ev) => {
    const r = pad.getBoundingClientRect();
    let x = ((ev.clientX - r.left) / r.width) * 2 - 1;
    let y = -(((ev.clientY - r.top) / r.height) * 2 - 1);
    if (onlyY) x = 0;
    const len = Math.hypot(x, y);
    if (len > 1) { x /= len; y /= len; }
    sticks[pad.id] = { x, y };
    knob.style.left = 50 + x * 50 + "%";
    knob.style.top = 50 - y * 50 + "%";
  };
  pad.addEventListener("pointerdown", (ev) => { pad.setPointerCapture(ev.pointerId); place(ev); });
  pad.addEventListener("pointermove", (ev) => { if (pad.id in sticks) place(ev); });
  const end = () => {
    delete sticks[pad.id];
    knob.style.left = "50%";
    knob.style.top = "50%";
  };
  pad.addEventListener("pointerup", end);
  pad.addEventListener("pointercancel", end);
}

const KEY_NAMES = { w: "w", a: "a", s: "s", d: "d", arrowup: "up", arrowdown: "down", arrowleft: "left", arrowright: "right" };

window.addEventListener("keydown", (ev) => {
  const k = KEY_NAMES[ev.key.toLowerCase()];
  if (k) { keys.add(k); ev.preventDefault(); }
  if (ev.key === " ") { stop(); ev.preventDefault(); }
});
window.addEventListener("keyup", (ev) => {
  const k = KEY_NAMES[ev.key.toLowerCase()];
  if (k) keys.delete(k);
});
window.addEventListener("blur", () => keys.clear());

// The wanted drive, or null when nothing is held.
function wanted() {
  const on = (k) => (keys.has(k) ? 1 : 0);
  if (mode === "arcade") {
    const s = sticks["stick"];
    if (s) return { forward: s.y * 100, turn: s.x * 100 };
    if (keys.size) {
      const f = on("w") + on("up") - on("s") - on("down");
      const t = on("d") + on("right") - on("a") - on("left");
      return { forward: Math.sign(f) * KEY_SPEED, turn: Math.sign(t) * KEY_SPEED };
    }
    return null;
  }
  const l = sticks["stick-left"], r = sticks["stick-right"];
  if (l || r) return { left: (l ? l.y : 0) * 100, right: (r ? r.y : 0) * 100 };
  if (keys.size) return { left: (on("w") - on("s")) * KEY_SPEED, right: (on("up") - on("down")) * KEY_SPEED };
  return null;
}

function tick() {
  const w = wanted();
  if (w) {
    if (send({ drive: w })) {
      $("sent").textContent = "drive: " + Object.entries(w).map(([k, v]) => k + " " + Math.round(v)).join(", ");
    }
    wasDriving = true;
  } else if (wasDriving) {
    send({ drive: { left: 0, right: 0 } });
    $("sent").textContent = "drive: stopped";
    wasDriving = false;
  }
}

function stop() {
  for (const k of Object.keys(sticks)) delete sticks[k];
  keys.clear();
  wasDriving = false;
  if (!send("stop")) fetch("/api/kill", { method: "POST" });
  $("sent").textContent = "STOP";
}

document.querySelectorAll(".pad").forEach(setupPad);
document.querySelectorAll("input[name=mode]").forEach((el) =>
  el.addEventListener("change", () => {
    mode = el.value;
    $("pads").className = "pads " + mode;
  }));
$("stop").addEventListener("pointerdown", stop);
$("stop").addEventListener("click", stop);
$("take").addEventListener("click", () => send("take"));
$("release").addEventListener("click", () => send("release"));
setInterval(tick, SEND_PERIOD_MS);
connect();
