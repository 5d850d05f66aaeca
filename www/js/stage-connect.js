// "Connect to a stage", the connection: the token, connecting over the
// bridge's WebSocket or a board's WebUSB, the messages each client sends
// (wired to the live run's part, stage-live.js), the stage's facts, the
// queue and the loop's timing.

import { WebSocketStage, WebUsbStage, webUsbAvailable, tokenFromUrl, bridgeUrl } from "./bridge.js";
import { fmt } from "./plots.js";
import { el } from "./form.js";
import { tools } from "./engine.js";
import { stageTuneProgress, stageTuneResult } from "./tuning.js";
import { finishLive, pushLive, showTrip, startLive } from "./stage-live.js";
import { NO_WEBUSB, TOKEN_KEY, say, st } from "./stage-state.js";
import { $, app, status } from "./state.js";

/** The token of the page's address (then out of it, a projector shows it) or of this tab's last one. */
export function restoreToken() {
  const params = new URLSearchParams(location.search);
  let token = tokenFromUrl();
  if (token) {
    // Out of the address bar (a projector shows it), kept for a reload of this tab.
    sessionStorage.setItem(TOKEN_KEY, token);
    params.delete("token");
    const q = params.toString();
    history.replaceState(history.state, "", `${location.pathname}${q ? `?${q}` : ""}${location.hash}`);
  } else token = sessionStorage.getItem(TOKEN_KEY) ?? "";
  $("#bridge-token").value = token;
  $("#bridge-hint").textContent = token
    ? "The token came with this page's address: Connect opens the stage."
    : "A stage is reached through hw-bridge serve: open the address it prints (it carries ?token=…), or paste the token. A copy of the lab served without hw-bridge (static hosting) has no stage; everything else works without one.";
}

export function setState(s) {
  document.body.dataset.bridge = s;
  const on = s === "controller" || s === "observer";
  $("#bridge-offline").hidden = on;
  $("#bridge-online").hidden = !on;
  $("#estop").hidden = !on;
  $("#pso-stage").hidden = !on;
  $("#bridge-connect").disabled = s === "connecting";
  $("#usb-connect").disabled = s === "connecting" || !webUsbAvailable(app.core);
  $("#bridge-connect").textContent = s === "connecting" ? "Connecting…" : "Connect";
  const ctl = s === "controller";
  $("#bridge-run").textContent = ctl ? "Run on stage" : "Queue on stage";
  $("#bridge-run").title = ctl ? "load the panels' experiment on the stage and start the queue" : "queue the panels' experiment: the controlling client starts the queue";
  $("#bridge-stop").disabled = !ctl;
  $("#bridge-take").hidden = ctl;
  $("#bridge-release").hidden = !ctl;
  if (on) showFacts();
}
/** Connects to the bridge that serves this page, with the token of the field. */
export async function connect() {
  const token = $("#bridge-token").value.trim();
  if (!token) {
    say("No token: open the address hw-bridge serve printed (it ends in ?token=…), or paste the token here.", "error");
    $("#bridge-token").focus();
    return;
  }
  setState("connecting");
  st.firstQueue = true;
  say(`Connecting to ${bridgeUrl("").split("?")[0]}…`);
  let c;
  try {
    c = new WebSocketStage(await tools(), { token, name: "lab" });
  } catch (e) {
    setState("offline");
    say(`The lab's full module (the stage link) did not load: ${e.message}`, "error");
    return;
  }
  wire(c);
  try {
    await c.connect();
  } catch (e) {
    setState("offline");
    say(e.code === "unreachable"
      ? `Could not connect to the stage at ${bridgeUrl("").split("?")[0]}: either the bridge refused the token (hw-bridge serve makes a new one each time it starts: use the address it printed last), or no bridge serves this page (a static copy of the lab has no /ws). The browser does not say which. The lab works as before without a stage.`
      : e.message, "error");
    return;
  }
  st.client = c;
  sessionStorage.setItem(TOKEN_KEY, token);
  setState(c.role);
  say(`Connected to ${c.welcome.backend} as ${c.role === "controller" ? "the controlling client" : "an observer"}.`);
  status(`Connected to the stage ${c.welcome.backend}`);
  c.queueStatus().catch((e) => say(e.message, "error"));
}
/** A board over WebUSB: the browser's chooser opens from this click. */
export async function connectUsb() {
  if (!webUsbAvailable(app.core)) {
    say(NO_WEBUSB, "error");
    return;
  }
  setState("connecting");
  st.firstQueue = true;
  say("Choose the board in the browser's list…");
  let c;
  try {
    // The USB road is in the full module: usually loaded already (the
    // pointer over or the focus on the button asks for it); else the
    // click's user activation, a few seconds, outlasts a usual load.
    c = new WebUsbStage(await tools(), { name: "lab" });
  } catch (e) {
    setState("offline");
    say(`The lab's full module (the USB link) did not load: ${e.message}`, "error");
    return;
  }
  wire(c);
  try {
    // connect() asks for the device before its first await: still inside the click.
    await c.connect();
  } catch (e) {
    setState("offline");
    say(`${e.message}. A board shows in the list when it is plugged in and runs the piezolab firmware (hw-bridge/firmware-stm32); on Linux, a udev rule may be needed to let the browser open it.`, "error");
    return;
  }
  st.client = c;
  setState(c.role);
  say(`Connected to the board ${c.welcome.backend} over USB: it runs the law itself, the page loads, starts, stops and watches.`);
  status(`Connected to the board ${c.welcome.backend} over USB`);
  c.queueStatus().catch((e) => say(e.message, "error"));
}
function wire(c) {
  c.on("role", ({ role }) => {
    setState(role);
    say(role === "controller" ? "You control the stage now." : "You observe the stage now: another client may take control.");
  });
  c.on("queue", showQueue);
  c.on("runStarted", startLive);
  c.on("telemetry", pushLive);
  c.on("timing", showTiming);
  c.on("trip", showTrip);
  c.on("summary", finishLive);
  c.on("tuneProgress", (m) => {
    say(`Tuning #${m.run} on the stage: iteration ${m.iteration} of ${m.iterations}, ${m.evaluations} particle runs, best cost ${fmt(m.best_cost)}`);
    stageTuneProgress(m);
  });
  c.on("tuneResult", (m) => {
    say(`Tuning #${m.run} done: best cost ${fmt(m.result.best_cost)} with ${Object.entries(m.result.best ?? {}).map(([k, v]) => `${k} = ${fmt(v, 5)}`).join(", ")}${m.result.stopped ? " (stopped early)" : ""}`);
    stageTuneResult(m);
  });
  c.on("paramSet", (m) => say(`Run #${m.run}: ${m.name} = ${fmt(m.value, 6)}${m.live ? " (live)" : " (the law was rebuilt, its state reset)"}`));
  c.on("error", (e) => say(e.message, "error"));
  c.on("close", (ev) => {
    if (st.client === c) st.client = null;
    setState("offline");
    if (st.live && !st.live.ended) {
      st.live.ended = true;
      st.live.cut = true;
    }
    const usb = ev.transport === "usb";
    const kept = st.live?.received ? ` The ${st.live.received} samples that reached this page are kept: Save received (CSV).` : "";
    const cut = st.live?.cut
      ? usb
        ? ` The live run #${st.live.run} was cut off at sample ${st.live.k}: the board parks the stage itself when its host goes silent (its watchdog), or its output is at the safe value already if it lost power.${kept}`
        : ` The live run #${st.live.run} was cut off at sample ${st.live.k}; the bridge parks the stage when its controlling client goes, and its record on disk is complete.${kept}`
      : "";
    const lost = usb
      ? `The board went away (${ev.reason || "closed"}).${cut} Plug it in and connect again to go on.`
      : `The connection to the stage closed (code ${ev.code}${ev.reason ? `: ${ev.reason}` : ""}): the bridge stopped or restarted, or the network went away.${cut} Connect again to go on.`;
    say(ev.byUser ? `Disconnected from the stage.${cut}` : lost, ev.byUser ? "info" : "error");
    status(ev.byUser ? "Disconnected from the stage" : "The connection to the stage closed", ev.byUser ? "info" : "error");
  });
}
function showFacts() {
  const w = st.client?.welcome;
  if (!w) return;
  const s = w.stage;
  const rows = [
    ["Backend", w.backend],
    ["Role", st.client.role === "controller" ? `controller (client ${w.client}): you drive the stage` : `observer (client ${w.client}): you watch`],
    ["Output u", `${fmt(s.u_min_v)} … ${fmt(s.u_max_v)} V, parks at ${fmt(s.u_safe_v)} V`],
    ["Slew limit", Number.isFinite(s.slew_v_per_s) ? `${fmt(s.slew_v_per_s)} V/s` : "none"],
    ["Travel y", `${fmt(s.y_min_um)} … ${fmt(s.y_max_um)} µm (outside trips the loop)`],
    ["Sample time", s.min_ts_s > 0 ? `≥ ${fmt(s.min_ts_s * 1e3)} ms` : "any (simulated stage)"],
    ["Watchdog", `${w.watchdog_ms} ms`],
  ];
  $("#bridge-facts").replaceChildren(...rows.flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { text: v, "data-key": k.toLowerCase().replace(/\W+/g, "-") })]));
}
function runText(r) {
  const me = r.owner === st.client?.welcome?.client;
  return `#${r.run} ${r.controller_kind} · ${r.samples} samples at ${fmt(r.ts_s * 1e3)} ms · ${me ? "yours" : `client ${r.owner}`}`;
}
function showQueue(q) {
  const me = st.client?.welcome?.client;
  const ctl = st.client?.role === "controller";
  const items = [];
  if (q.running) items.push(el("li", { class: "running", "data-run": q.running.run }, el("strong", { text: "running " }), runText(q.running)));
  for (const r of q.waiting) {
    items.push(
      el("li", { "data-run": r.run }, runText(r), " ",
        r.owner === me || ctl ? el("button", { type: "button", class: "small", text: "Cancel", onclick: () => st.client?.cancel(r.run).catch((e) => say(e.message, "error")) }) : null),
    );
  }
  $("#bridge-queue").replaceChildren(...(items.length ? items : [el("li", { class: "empty", text: "empty: the stage is idle" })]));
  // The first queue after connecting: a run already going is not plotted (its start was missed).
  if (st.firstQueue && q.running) $("#bridge-live").textContent = `run #${q.running.run} was already on the stage when this page connected: its summary comes to Compare at its end, the next run is plotted st.live`;
  st.firstQueue = false;
  // A load whose run id the queue did not name at once: the oldest such text goes to this page's oldest unnamed run.
  for (const r of [...(q.running ? [q.running] : []), ...q.waiting].sort((x, y) => x.run - y.run)) {
    if (r.owner === me && !st.ours.has(r.run) && st.unnamed.length) st.ours.set(r.run, st.unnamed.shift());
  }
}
function showTiming(m) {
  st.timing = m;
  const box = $("#bridge-timing");
  box.replaceChildren(
    `run #${m.run} at ${fmt(m.rate_hz)} Hz · period jitter p50 ${fmt(m.p50_us, 3)} µs · p99 ${fmt(m.p99_us, 3)} µs · p99.9 ${fmt(m.p999_us, 3)} µs · max ${fmt(m.max_us, 3)} µs · `,
    el("span", { class: m.overruns > 0 ? "warn" : "", text: `${m.overruns} overrun${m.overruns === 1 ? "" : "s"}` }),
    ` in ${m.samples} samples`,
  );
  for (const k of ["p50_us", "p99_us", "p999_us", "max_us", "overruns"]) box.dataset[k] = String(m[k]);
}