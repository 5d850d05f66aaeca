// "Connect to a stage": the lab's panel for the stage behind `hw-bridge
// serve` (simulated or real). Connect with the page's token; the stage's
// backend and limits, this client's role, the queue; the panels' experiment
// run there with its telemetry plotted live (an envelope redrawn at
// animation rate, every sample kept for Compare up to KEEP_WHOLE; the
// bridge's record on disk has them all); jitter, trips and the e-stop; each
// finished run in Compare beside the local ones. Other clients' runs on the
// same stage are watched the same way. Two roads, one client (bridge.js):
// hw-bridge's WebSocket, or a piezolab board over WebUSB that runs the law
// itself; everything after connecting is shared. Without a connection the
// lab works as before.
//
// The parts: stage-state.js (the panel's state), stage-connect.js (the
// connection, facts, queue, timing), stage-live.js (the live run); this
// module wires the panel's buttons and sends the page's requests.

import { webUsbAvailable } from "./bridge.js";
import { el } from "./form.js";
import { tools } from "./engine.js";
import { connect, connectUsb, restoreToken, setState } from "./stage-connect.js";
import { saveReceived } from "./stage-live.js";
import { NO_WEBUSB, say, st, state } from "./stage-state.js";
import { $, app, clone } from "./state.js";

/** Loads the panels' experiment on the stage (and, for the controller, starts the queue). */
async function runOnStage() {
  if (!st.client?.connected || !app.valid) return;
  // The stage's run takes the plots: a local run on the last change is not wanted now.
  clearTimeout(app.autoTimer);
  const e = clone(app.exp);
  const text = JSON.stringify(e);
  const ctl = st.client.role === "controller";
  say(ctl ? "Loading the experiment on the stage…" : "Queueing the experiment…");
  try {
    const id = await st.client.load(text);
    if (id !== null) st.ours.set(id, { exp: e, text });
    else st.unnamed.push({ exp: e, text });
    if (ctl) {
      await st.client.start();
      say(`Run #${id ?? "?"} queued and the queue started.`);
    } else say(`Run #${id ?? "?"} queued: the controlling client starts the queue.`);
  } catch (err) {
    say(err.code === "refused" ? `The stage refused the experiment: ${err.message}` : err.message, "error");
  }
}
const act = (verb, done) => async () => {
  if (!st.client) return;
  try {
    await st.client[verb]();
    if (done) say(done);
  } catch (err) {
    say(err.message, "error");
  }
};

/**
 * Wires the panel. Returns {connected(), tune(text, request),
 * drivingLive(), setParam(name, value), busy(), detach()}: whether a stage
 * run is drawing on the time plots, and a way for a local run to take them
 * back.
 */
export function setupStage() {
  window.piezolab.stage = {
    get state() { return state(); },
    get welcome() { return st.client?.welcome ?? null; },
    get queue() { return st.client?.queue ?? null; },
    get live() { const l = st.live; return l && { run: l.run, samples: l.n, k: l.k, received: l.received, ended: l.ended }; },
    get timing() { return st.timing; },
    get message() { return $("#bridge-msg").textContent; },
    runs: st.runs,
    trips: st.trips,
    /** The text each run this page queued was loaded from, by run id. */
    get loaded() { return Object.fromEntries([...st.ours].map(([k, v]) => [k, v.text])); },
  };
  restoreToken();
  $("#bridge-connect").addEventListener("click", connect);
  $("#usb-connect").addEventListener("click", connectUsb);
  // The stage link is in the full module: a pointer over a Connect button,
  // or the focus on one, starts loading it before the click.
  for (const b of ["#bridge-connect", "#usb-connect"]) {
    for (const ev of ["pointerenter", "focus"]) $(b).addEventListener(ev, () => tools().catch(() => {}), { once: true });
  }
  $("#bridge-save").addEventListener("click", saveReceived);
  if (!webUsbAvailable(app.core)) {
    $("#usb-connect").disabled = true;
    $("#usb-hint").textContent = NO_WEBUSB;
  } else {
    $("#usb-hint").textContent = "A piezolab board (a NUCLEO-H743ZI2 with the firmware of hw-bridge/firmware-stm32) runs the law itself and talks to this page over WebUSB: nothing to install on this computer.";
  }
  $("#bridge-token").addEventListener("keydown", (ev) => { if (ev.key === "Enter") connect(); });
  $("#bridge-disconnect").addEventListener("click", () => st.client?.disconnect());
  $("#bridge-run").addEventListener("click", runOnStage);
  $("#bridge-stop").addEventListener("click", act("stop", "Stop sent: the output ramps to the safe value and the queue pauses."));
  $("#bridge-take").addEventListener("click", act("takeControl"));
  $("#bridge-release").addEventListener("click", act("release"));
  $("#estop").addEventListener("click", act("estop", "E-stop sent: the loop trips at its next sample."));
  $("#bridge-trips").replaceChildren(el("li", { class: "empty", text: "none" }));
  setState("offline");

  return {
    /** True while connected to a stage (controller or observer). */
    connected: () => st.client !== null && (state() === "controller" || state() === "observer"),
    /** Queues a PSO tuning of `text` on the stage (`request`: core's
     * TuneRequest) and, for the controller, starts the queue. */
    async tune(text, request) {
      const id = await st.client.tune(text, request);
      if (st.client.role === "controller") await st.client.start();
      return id;
    },
    /** True while this page controls the stage and a run of it is live. */
    drivingLive: () => st.client?.role === "controller" && st.live !== null && !st.live.ended,
    /** Changes a parameter of the live run (the answer shows in the panel). */
    setParam(name, value) {
      st.client.setParam(name, value).catch((e) => say(`${name}: ${e.message}`, "error"));
    },
    busy: () => st.live !== null && !st.live.ended && st.live.shown,
    detach: () => { if (st.live) st.live.shown = false; },
  };
}
