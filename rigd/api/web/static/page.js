// The operator page: live plots (uPlot) from the daemon's sample stream, controls through /rpc.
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

function addSample(s) {
  data.t.push(s.t);
  for (const k of ["y1", "yr1", "y2", "yr2", "u1", "u2"]) data[k].push(k in s ? s[k] : null);
  while (data.t.length && data.t[0] < s.t - KEEP_S) for (const k in data) data[k].shift();
  $("t").textContent = s.t.toFixed(2);
}

function redraw() {
  levels.setData([data.t, data.y1, data.yr1, data.y2, data.yr2]);
  pumps.setData([data.t, data.u1, data.u2]);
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

async function rpc(method, params) {
  let reply;
  try {
    const r = await fetch("/rpc", { method: "POST", headers: { "Content-Type": "application/json" },
                                    body: JSON.stringify({ method, params: params || {} }) });
    reply = await r.json();
  } catch (e) {
    say(`${method}: ${e}`, true);
    return null;
  }
  if (reply.error) {
    say(`${method}: ${reply.error.message}`, true);
    return null;
  }
  if (method !== "status") say(`${method}: ok at t = ${reply.result.t.toFixed(3)} s`);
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

async function refresh() {
  const s = await rpc("status");
  if (!s) return;
  tanks = s.references.length;
  $("mode").textContent = s.mode;
  $("kind").textContent = s.controller.kind + (s.controller.blending ? " (blending)" : "");
  $("sup").textContent = s.supervisor ? s.supervisor.state : "off";
  $("late").textContent = s.loop.lateness_us.p99.toFixed(0);
  $("gains-now").textContent = Object.entries(s.controller.gains)
    .filter(([, v]) => v !== null).map(([k, v]) => `${k}=${JSON.stringify(v)}`).join(" ");
  const sel = $("switch-kind");
  if (!sel.options.length) {
    for (const k of s.controller.kinds) sel.add(new Option(k, k));
  }
  if (tanks < 2) { $("u2").disabled = true; $("ref-tank").options[1].disabled = true; }
}
setInterval(refresh, 1000);
refresh();

function live() {
  const ws = new WebSocket(`ws://${location.host}/live`);
  ws.onopen = () => { $("link").textContent = "live"; $("link").className = ""; };
  ws.onmessage = (m) => {
    const msg = JSON.parse(m.data);
    if (msg.method === "sample") addSample(msg.params);
    else if (msg.method === "event") event(msg.params);
  };
  ws.onclose = () => {
    $("link").textContent = "disconnected"; $("link").className = "down";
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
