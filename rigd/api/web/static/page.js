// The operator page: plots (uPlot) from the daemon's recent samples, then its live stream;
// controls through /rpc.
"use strict";
const $ = (id) => document.getElementById(id);
const KEEP_S = 120; // seconds of history in the plots
const data = { t: [], y1: [], yr1: [], y2: [], yr2: [], u1: [], u2: [] };
let tanks = 2;

function plot(el, title, series, unit) {
  return new uPlot({
    title, width: Math.min(900, window.innerWidth - 40), height: 260,
    scales: { x: { time: false } },
    axes: [{ label: "rig time [s]" }, { label: unit }],
    series: [{ label: "t" }, ...series],
  }, [[]].concat(series.map(() => [])), $(el));
}
const levels = plot("levels", "levels and references", [
  { label: "y1", stroke: "#1f77b4" }, { label: "yr1", stroke: "#1f77b4", dash: [6, 4] },
  { label: "y2", stroke: "#d62728" }, { label: "yr2", stroke: "#d62728", dash: [6, 4] },
], "cm");
const pumps = plot("pumps", "pump commands", [
  { label: "u1", stroke: "#1f77b4" }, { label: "u2", stroke: "#d62728" },
], "V");

const FIELDS = ["y1", "yr1", "y2", "yr2", "u1", "u2"];

function addSample(s) {
  if (data.t.length && s.t < data.t[data.t.length - 1]) clearData();  // a new run's time
  data.t.push(s.t);
  for (const k of FIELDS) data[k].push(k in s ? s[k] : null);
  while (data.t.length && data.t[0] < s.t - KEEP_S) for (const k in data) data[k].shift();
  $("t").textContent = s.t.toFixed(2);
}

function clearData() {
  for (const k in data) data[k].length = 0;
}

let pending = null;  // samples streamed while the recent ones are on their way

async function loadRecent() {  // the plots start from the daemon's last KEEP_S seconds
  pending = [];
  const r = await rpc("recent", { seconds: KEEP_S });
  const held = pending;
  pending = null;
  clearData();
  if (r) {
    for (let i = 0; i < r.columns.t.length; i++) {
      const s = { t: r.columns.t[i] };
      for (const k of FIELDS) if (r.columns[k]) s[k] = r.columns[k][i];
      addSample(s);
    }
  }
  for (const s of held) if (!data.t.length || s.t > data.t[data.t.length - 1]) addSample(s);
  redraw();
}

function showLatest(u) {  // the legend shows the newest values where no cursor points
  if (u.cursor.idx == null && data.t.length) u.setLegend({ idx: data.t.length - 1 });
}

function redraw() {
  levels.setData([data.t, data.y1, data.yr1, data.y2, data.yr2]);
  pumps.setData([data.t, data.u1, data.u2]);
  showLatest(levels);
  showLatest(pumps);
}
setInterval(redraw, 250);

// rigd.console.shown's rule: a control or format character (bidi overrides too) is shown as
// its escape, never obeyed; the text goes in as textContent, never as HTML
const shown = (text) => String(text).replace(/[\p{Cc}\p{Cf}\p{Zl}\p{Zp}]/gu,
  (c) => "\\u" + c.codePointAt(0).toString(16).padStart(4, "0"));

function say(text, err) {
  const m = $("msg");
  m.textContent = shown(text);
  m.className = err ? "err" : "";
}

function event(e) {
  const li = document.createElement("li");
  li.textContent = shown(`[${e.t.toFixed(2)} s] ${e.code}: ${e.message}`);
  const list = $("events");
  list.prepend(li);
  while (list.children.length > 200) list.lastChild.remove();
}

function link(text, cls) {
  $("link").textContent = shown(text);
  $("link").className = cls;
}

async function rpc(method, params) {
  let reply;
  try {
    const r = await fetch("/rpc", { method: "POST", headers: { "Content-Type": "application/json" },
                                    body: JSON.stringify({ method, params: params || {} }) });
    reply = await r.json();
  } catch (e) {
    link("no page server: the daemon that served this page has stopped?", "none");
    say(`${method}: ${e}`, true);
    return null;
  }
  if (reply.error) {
    if (reply.error.code === -32099) link(`no daemon running (${reply.error.message})`, "none");
    say(`${method}: ${reply.error.message}`, true);
    return null;
  }
  if (method !== "status" && method !== "recent") {
    const extra = reply.result.ramp ? `; ${reply.result.ramp}` : "";
    say(`${method}: ok at t = ${reply.result.t.toFixed(3)} s${extra}`);
  }
  return reply.result;
}

function value(text) {  // a number, or a JSON signal spec
  const v = text.trim();
  if (v === "") return v;
  const n = Number(v);
  if (!Number.isNaN(n)) return n;
  try { return JSON.parse(v); } catch (e) { return v; }
}

function assignments(text) {
  const out = {};
  for (const part of text.split(/\s+/).filter(Boolean)) {
    const i = part.indexOf("=");
    if (i < 1) throw new Error(`${part}: expected KEY=VALUE`);
    out[part.slice(0, i)] = value(part.slice(i + 1));
  }
  return out;
}

function phaseWords(p) {  // rigd.ctl.phase_words
  if (p.name === "open_loop") {
    return p.until_s !== null ? `open loop until ${p.until_s} s, then ${p.law}`
      : `open loop (${p.law} once closed)`;
  }
  if (p.name === "closed_loop") return `closed loop, ${p.law}`;
  return `${p.name} (${p.law} on ${p.name === "manual" ? "auto" : "resume"})`;
}

function runLine(r) {  // rigd.run_meta.line: the [run] fields that are set, as text
  const head = ["operator", "rig", "purpose", "tags"].filter((k) => r[k] && r[k].length)
    .map((k) => `${k} ${Array.isArray(r[k]) ? r[k].join(",") : r[k]}`).join(", ");
  const parts = [head, r.note ? `note ${r.note}` : ""].filter(Boolean);
  return parts.length ? "run: " + parts.join("; ") : "";
}

async function refresh() {
  const s = await rpc("status");
  if (!s) return;
  tanks = s.references.length;
  const c = s.controller;
  $("phase").textContent = phaseWords(s.phase);
  $("mode").textContent = s.mode;
  $("kind").textContent = c.kind + (c.blending ? " (blending)" : "")
    + (c.active ? "" : " (not acting)");
  $("sup").textContent = s.supervisor ? s.supervisor.state : "off";
  $("late").textContent = s.loop.lateness_us.p99.toFixed(0);
  $("run").textContent = $("run").title = shown(runLine(s.run || {}));
  const gains = Object.entries(c.gains).filter(([, v]) => v !== null && typeof v !== "object")
    .map(([k, v]) => `${k}=${JSON.stringify(v)}`);
  $("gains-law").textContent = c.kind;
  $("gains-now").textContent = Object.entries(c.gains).filter(([, v]) => v !== null)
    .map(([k, v]) => `${k}=${JSON.stringify(v)}`).join(" ");
  $("gains").placeholder = gains.slice(0, 2).join(" ");
  const sel = $("switch-kind");
  if (!sel.options.length) {
    for (const k of c.kinds) sel.add(new Option(k, k));
  }
  if ($("link").className === "none") link("connecting", "");
  if (tanks < 2) { $("u2").disabled = true; $("ref-tank").options[1].disabled = true; }
}
setInterval(refresh, 1000);
refresh();

function live() {
  const ws = new WebSocket(`ws://${location.host}/live`);
  ws.onopen = () => loadRecent();
  ws.onmessage = (m) => {
    const msg = JSON.parse(m.data);
    if (msg.method === "sample") {
      if ($("link").textContent !== "live") link("live", "");
      if (pending) pending.push(msg.params);
      else addSample(msg.params);
    }
    else if (msg.method === "event") event(msg.params);
  };
  ws.onclose = () => {
    if ($("link").className !== "none") link("disconnected", "down");
    refresh();  // says whether a daemon runs
    setTimeout(live, 2000);
  };
}
live();

$("ref-set").onclick = () => {
  const p = { tank: Number($("ref-tank").value), signal: value($("ref-value").value) };
  const rate = $("ref-rate").value.trim();
  if (rate) p.rate_cm_s = Number(rate);
  rpc("set_reference", p);
};
$("gains-set").onclick = () => {
  let gains;
  try { gains = assignments($("gains").value); } catch (e) { say(e.message, true); return; }
  rpc("set_gains", { gains, reset: $("gains-reset").checked });
};
$("switch").onclick = () => rpc("switch_controller", { kind: $("switch-kind").value });
$("manual").onclick = () => rpc("manual", { u: [value($("u1").value), value($("u2").value)]
                                              .slice(0, tanks) });
$("auto").onclick = () => rpc("auto");
$("hold").onclick = () => rpc("hold");
$("resume").onclick = () => rpc("resume");
$("stop").onclick = () => rpc("stop", { reason: "operator page" });
$("mark").onclick = () => rpc("mark", { note: $("note").value });
