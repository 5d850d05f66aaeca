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

import { WebSocketStage, WebUsbStage, webUsbAvailable, tokenFromUrl, bridgeUrl } from "./bridge.js";
import { Decimator, DECIMATE_BUCKETS, fmt } from "./plots.js";
import { el } from "./form.js";

const $ = (s) => document.querySelector(s);

/** The longest run kept whole in the page, samples: longer ones keep only their envelope (the bridge's record has every sample). */
const KEEP_WHOLE = 1_000_000;
/** Where the protocol's first four telemetry columns go (PROTOCOL.md, RunStarted); the rest are the law's signals. */
const BASE = { y_d_um: "y_d", y_um: "y", u_v: "u", e_um: "e" };
/** The token a tab was opened with, kept for reloads once it is out of the address bar. */
const TOKEN_KEY = "piezolab.bridge.token";
/** What a browser without WebUSB says, and where it points. */
const NO_WEBUSB = "This browser has no WebUSB (Firefox and Safari do not offer it), so it cannot reach a board over USB: open the lab in Chrome or Edge, or run hw-bridge serve --backend serial:PATH on this computer with the board in DAQ mode and connect with its token above.";

/**
 * Wires the panel. `ctx` is the lab's side: {core (the first module),
 * tools() (the full module, whose stage link the clients use), status, experiment(),
 * isValid(), stopLocal(), plots, draw(cols, n, t, kind), showRun(r, e), keep(r),
 * labelOf(e), timeOf(n, ts), showTab(name), cancelAutoRun(), tuneProgress(m),
 * tuneResult(m)}. Returns {connected(), tune(text, request), drivingLive(),
 * setParam(name, value), busy(), detach()}:
 * whether a stage run is drawing on the time plots, and a way for a local
 * run to take them back.
 */
export function setupStage(ctx) {
  let client = null;
  let live = null; // the run on the stage, as it arrives
  let timing = null;
  const ours = new Map(); // run id → {exp, text} of runs this page queued
  const unnamed = []; // {exp, text} of loads the queue has not named yet
  let firstQueue = true;
  const runs = []; // finished stage runs: {run, summary, trip, observed}
  const trips = [];
  const state = () => document.body.dataset.bridge ?? "offline";

  window.piezolab.stage = {
    get state() { return state(); },
    get welcome() { return client?.welcome ?? null; },
    get queue() { return client?.queue ?? null; },
    get live() { return live && { run: live.run, samples: live.n, k: live.k, received: live.received, ended: live.ended }; },
    get timing() { return timing; },
    get message() { return $("#bridge-msg").textContent; },
    runs,
    trips,
    /** The text each run this page queued was loaded from, by run id. */
    get loaded() { return Object.fromEntries([...ours].map(([k, v]) => [k, v.text])); },
  };

  function say(text, kind = "info") {
    const m = $("#bridge-msg");
    m.textContent = text;
    m.dataset.kind = kind;
  }

  function setState(s) {
    document.body.dataset.bridge = s;
    const on = s === "controller" || s === "observer";
    $("#bridge-offline").hidden = on;
    $("#bridge-online").hidden = !on;
    $("#estop").hidden = !on;
    $("#pso-stage").hidden = !on;
    $("#bridge-connect").disabled = s === "connecting";
    $("#usb-connect").disabled = s === "connecting" || !webUsbAvailable(ctx.core);
    $("#bridge-connect").textContent = s === "connecting" ? "Connecting…" : "Connect";
    const ctl = s === "controller";
    $("#bridge-run").textContent = ctl ? "Run on stage" : "Queue on stage";
    $("#bridge-run").title = ctl ? "load the panels' experiment on the stage and start the queue" : "queue the panels' experiment: the controlling client starts the queue";
    $("#bridge-stop").disabled = !ctl;
    $("#bridge-take").hidden = ctl;
    $("#bridge-release").hidden = !ctl;
    if (on) showFacts();
  }

  // ------------------------------------------------------------ token

  {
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

  // ------------------------------------------------------------ connection

  async function connect() {
    const token = $("#bridge-token").value.trim();
    if (!token) {
      say("No token: open the address hw-bridge serve printed (it ends in ?token=…), or paste the token here.", "error");
      $("#bridge-token").focus();
      return;
    }
    setState("connecting");
    firstQueue = true;
    say(`Connecting to ${bridgeUrl("").split("?")[0]}…`);
    let c;
    try {
      c = new WebSocketStage(await ctx.tools(), { token, name: "lab" });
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
    client = c;
    sessionStorage.setItem(TOKEN_KEY, token);
    setState(c.role);
    say(`Connected to ${c.welcome.backend} as ${c.role === "controller" ? "the controlling client" : "an observer"}.`);
    ctx.status(`Connected to the stage ${c.welcome.backend}`);
    c.queueStatus().catch((e) => say(e.message, "error"));
  }

  /** A board over WebUSB: the browser's chooser opens from this click. */
  async function connectUsb() {
    if (!webUsbAvailable(ctx.core)) {
      say(NO_WEBUSB, "error");
      return;
    }
    setState("connecting");
    firstQueue = true;
    say("Choose the board in the browser's list…");
    let c;
    try {
      // The USB road is in the full module: usually loaded already (the
      // pointer over or the focus on the button asks for it); else the
      // click's user activation, a few seconds, outlasts a usual load.
      c = new WebUsbStage(await ctx.tools(), { name: "lab" });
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
    client = c;
    setState(c.role);
    say(`Connected to the board ${c.welcome.backend} over USB: it runs the law itself, the page loads, starts, stops and watches.`);
    ctx.status(`Connected to the board ${c.welcome.backend} over USB`);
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
      ctx.tuneProgress?.(m);
    });
    c.on("tuneResult", (m) => {
      say(`Tuning #${m.run} done: best cost ${fmt(m.result.best_cost)} with ${Object.entries(m.result.best ?? {}).map(([k, v]) => `${k} = ${fmt(v, 5)}`).join(", ")}${m.result.stopped ? " (stopped early)" : ""}`);
      ctx.tuneResult?.(m);
    });
    c.on("paramSet", (m) => say(`Run #${m.run}: ${m.name} = ${fmt(m.value, 6)}${m.live ? " (live)" : " (the law was rebuilt, its state reset)"}`));
    c.on("error", (e) => say(e.message, "error"));
    c.on("close", (ev) => {
      if (client === c) client = null;
      setState("offline");
      if (live && !live.ended) {
        live.ended = true;
        live.cut = true;
      }
      const usb = ev.transport === "usb";
      const kept = live?.received ? ` The ${live.received} samples that reached this page are kept: Save received (CSV).` : "";
      const cut = live?.cut
        ? usb
          ? ` The live run #${live.run} was cut off at sample ${live.k}: the board parks the stage itself when its host goes silent (its watchdog), or its output is at the safe value already if it lost power.${kept}`
          : ` The live run #${live.run} was cut off at sample ${live.k}; the bridge parks the stage when its controlling client goes, and its record on disk is complete.${kept}`
        : "";
      const lost = usb
        ? `The board went away (${ev.reason || "closed"}).${cut} Plug it in and connect again to go on.`
        : `The connection to the stage closed (code ${ev.code}${ev.reason ? `: ${ev.reason}` : ""}): the bridge stopped or restarted, or the network went away.${cut} Connect again to go on.`;
      say(ev.byUser ? `Disconnected from the stage.${cut}` : lost, ev.byUser ? "info" : "error");
      ctx.status(ev.byUser ? "Disconnected from the stage" : "The connection to the stage closed", ev.byUser ? "info" : "error");
    });
  }

  function showFacts() {
    const w = client?.welcome;
    if (!w) return;
    const s = w.stage;
    const rows = [
      ["Backend", w.backend],
      ["Role", client.role === "controller" ? `controller (client ${w.client}): you drive the stage` : `observer (client ${w.client}): you watch`],
      ["Output u", `${fmt(s.u_min_v)} … ${fmt(s.u_max_v)} V, parks at ${fmt(s.u_safe_v)} V`],
      ["Slew limit", Number.isFinite(s.slew_v_per_s) ? `${fmt(s.slew_v_per_s)} V/s` : "none"],
      ["Travel y", `${fmt(s.y_min_um)} … ${fmt(s.y_max_um)} µm (outside trips the loop)`],
      ["Sample time", s.min_ts_s > 0 ? `≥ ${fmt(s.min_ts_s * 1e3)} ms` : "any (simulated stage)"],
      ["Watchdog", `${w.watchdog_ms} ms`],
    ];
    $("#bridge-facts").replaceChildren(...rows.flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { text: v, "data-key": k.toLowerCase().replace(/\W+/g, "-") })]));
  }

  function runText(r) {
    const me = r.owner === client?.welcome?.client;
    return `#${r.run} ${r.controller_kind} · ${r.samples} samples at ${fmt(r.ts_s * 1e3)} ms · ${me ? "yours" : `client ${r.owner}`}`;
  }

  function showQueue(q) {
    const me = client?.welcome?.client;
    const ctl = client?.role === "controller";
    const items = [];
    if (q.running) items.push(el("li", { class: "running", "data-run": q.running.run }, el("strong", { text: "running " }), runText(q.running)));
    for (const r of q.waiting) {
      items.push(
        el("li", { "data-run": r.run }, runText(r), " ",
          r.owner === me || ctl ? el("button", { type: "button", class: "small", text: "Cancel", onclick: () => client?.cancel(r.run).catch((e) => say(e.message, "error")) }) : null),
      );
    }
    $("#bridge-queue").replaceChildren(...(items.length ? items : [el("li", { class: "empty", text: "empty: the stage is idle" })]));
    // The first queue after connecting: a run already going is not plotted (its start was missed).
    if (firstQueue && q.running) $("#bridge-live").textContent = `run #${q.running.run} was already on the stage when this page connected: its summary comes to Compare at its end, the next run is plotted live`;
    firstQueue = false;
    // A load whose run id the queue did not name at once: the oldest such text goes to this page's oldest unnamed run.
    for (const r of [...(q.running ? [q.running] : []), ...q.waiting].sort((x, y) => x.run - y.run)) {
      if (r.owner === me && !ours.has(r.run) && unnamed.length) ours.set(r.run, unnamed.shift());
    }
  }

  function showTiming(m) {
    timing = m;
    const box = $("#bridge-timing");
    box.replaceChildren(
      `run #${m.run} at ${fmt(m.rate_hz)} Hz · period jitter p50 ${fmt(m.p50_us, 3)} µs · p99 ${fmt(m.p99_us, 3)} µs · p99.9 ${fmt(m.p999_us, 3)} µs · max ${fmt(m.max_us, 3)} µs · `,
      el("span", { class: m.overruns > 0 ? "warn" : "", text: `${m.overruns} overrun${m.overruns === 1 ? "" : "s"}` }),
      ` in ${m.samples} samples`,
    );
    for (const k of ["p50_us", "p99_us", "p999_us", "max_us", "overruns"]) box.dataset[k] = String(m[k]);
  }

  function showTrip(m) {
    const ts = live?.run === m.run ? live.ts : null;
    const at = ts ? ` (t = ${fmt(m.k * ts, 4)} s)` : "";
    const safe = client?.welcome ? ` The output ramps to ${fmt(client.welcome.stage.u_safe_v)} V at the slew limit and the stage parks.` : "";
    const text = `Stage tripped: run #${m.run} at sample ${m.k}${at}: ${m.message} (reason ${m.reason}).${safe}`;
    trips.push({ ...m, text });
    if (live?.run === m.run) live.trip = m;
    const list = $("#bridge-trips");
    list.querySelector(".empty")?.remove();
    const banner = $("#trip");
    banner.replaceChildren(el("strong", { text: "TRIP " }), text, " ", el("button", { type: "button", class: "small", text: "Dismiss", onclick: () => { banner.hidden = true; } }));
    banner.hidden = false;
    list.prepend(el("li", { "data-run": m.run, "data-k": m.k, "data-reason": m.reason, text }));
    while (list.children.length > 10) list.lastChild.remove();
    ctx.status(`Stage run #${m.run} tripped at sample ${m.k}: see the message above the plots`, "error");
  }

  // ------------------------------------------------------------ live run

  function startLive(m) {
    ctx.stopLocal();
    const n = m.samples;
    const ts = m.ts_s;
    const whole = n <= KEEP_WHOLE;
    const signals = m.columns.filter((c) => !(c in BASE));
    const mk = () => new Float64Array(whole ? n : 0);
    const cols = { ts, y_d: mk(), y: mk(), u: mk(), e: mk(), signals: Object.fromEntries(signals.map((s) => [s, mk()])) };
    // Where each telemetry column goes.
    const dst = m.columns.map((c) => (c in BASE ? cols[BASE[c]] : cols.signals[c]));
    const mine = ours.has(m.run) || client?.runs().some((r) => r.run === m.run && r.owner === client.welcome?.client);
    const kind = client?.runs().find((r) => r.run === m.run)?.controller_kind;
    live = {
      run: m.run, kind, n, ts, columns: m.columns, whole, cols, dst, signals,
      dec: n > 2 * DECIMATE_BUCKETS ? new Decimator(n, DECIMATE_BUCKETS, ts, signals) : null,
      t: n > 2 * DECIMATE_BUCKETS ? null : ctx.timeOf(n, ts),
      k: 0, received: 0, dirty: false, ended: false, shown: true, trip: null, mine,
    };
    $("#trip").hidden = true;
    ctx.plots.xRange = [0, (n - 1) * ts];
    ctx.plots.zoomed = false;
    // The metrics on screen are another run's until the Summary comes.
    $("#metrics").replaceChildren(el("p", { class: "hint", text: `The metrics of stage run #${m.run} appear when the stage sends its summary, at the end of the run.` }));
    $("#warnings").hidden = true;
    $("#keep").disabled = true;
    $("#csv").disabled = true;
    $("#results").dataset.state = "stage";
    if (mine) ctx.showTab("plots");
    ctx.status(`Stage run #${m.run} live on ${client?.welcome?.backend ?? "the stage"}: ${n} samples at Ts = ${fmt(ts * 1e3)} ms${mine ? "" : " (queued by another client)"}`);
    requestAnimationFrame(frame);
  }

  function pushLive(m) {
    const l = live;
    if (!l || l.ended || m.run !== l.run) return; // a run joined late: its start (and columns) were not seen
    const c = m.cols;
    if (c !== l.columns.length) return say(`Telemetry of run #${m.run} has ${c} columns, its start named ${l.columns.length}: ignored`, "error");
    const rows = Math.min(m.rows, l.n - m.first_k);
    if (rows <= 0) return;
    const v = m.values;
    // Each column into its array: in place when the run is kept whole, else
    // into this batch's own arrays for the envelope.
    const at = l.whole ? m.first_k : 0;
    const into = l.whole ? l.dst : l.columns.map(() => new Float64Array(rows));
    for (let j = 0; j < c; j++) {
      const d = into[j];
      for (let r = 0, i = j; r < rows; r++, i += c) d[at + r] = v[i];
    }
    if (l.dec) {
      const part = (a) => a.subarray(at, at + rows);
      const col = (name) => part(into[l.columns.indexOf(name)]);
      l.dec.push({ k0: m.first_k, y_d: col("y_d_um"), y: col("y_um"), u: col("u_v"), e: col("e_um"), signals: Object.fromEntries(l.signals.map((s) => [s, col(s)])) });
    }
    l.k = Math.max(l.k, m.first_k + rows);
    l.received += rows;
    $("#bridge-save").hidden = !l.whole;
    l.dirty = true;
  }

  function frame() {
    const l = live;
    if (!l || l.ended) return;
    if (l.dirty && l.shown) {
      l.dirty = false;
      if (l.dec) ctx.draw(l.dec.cols, l.dec.length(), l.dec.t, l.kind);
      else ctx.draw(l.cols, l.k, l.t, l.kind);
    }
    $("#bridge-live").textContent = `run #${l.run}: ${fmt(l.k * l.ts, 4)} s of ${fmt(l.n * l.ts, 4)} s (${l.received} of ${l.n} samples received)${l.trip ? ` · tripped at sample ${l.trip.k}` : ""}`;
    requestAnimationFrame(frame);
  }

  function finishLive(m) {
    const s = m.summary;
    const l = live?.run === m.run ? live : null;
    if (l) l.ended = true;
    // A tuning's particle: a run of its own while the queue runs the tuning.
    // Plotted live, not kept (a swarm would fill Compare); the tuning's
    // result comes as tuneResult.
    const running = client?.queue.running;
    if (running && running.run !== m.run) {
      $("#bridge-live").textContent = `particle run ${m.run} of tuning #${running.run}: RMSTE ${fmt(s.metrics.rmste_ss_um)} µm${s.trips?.length ? ", tripped" : ""}`;
      return;
    }
    const mine = ours.get(m.run);
    const e = mine?.exp ?? null;
    const trip = l?.trip ?? trips.find((t) => t.run === m.run) ?? null;
    const backend = client?.welcome?.backend ?? "the stage";
    // A run that ended before its last sample without a trip was stopped
    // (the Stop button, or another client's): it is not "done".
    const stopped = !trip && l !== null && s.samples < l.n;
    const end = trip ? "tripped" : stopped ? `stopped after ${s.samples} of ${l.n} samples` : "done";
    const label = `stage run ${m.run}: ${e ? ctx.labelOf(e) : s.controller}${trip ? ", tripped" : stopped ? ", stopped" : ""}`;
    // Every sample, when the run was kept whole and none went missing.
    const cols = l?.whole && l.received >= Math.min(l.n, s.samples) ? l.cols : null;
    const r = { summary: s, cols, exp: e, label, short: "stage", stage: { run: m.run, backend, timing, trip } };
    runs.push({ run: m.run, summary: s, trip, observed: !mine });
    // On the time plots only if its live plot is there (not for a run joined
    // late, nor one a local run took the plots from).
    if (l?.shown) ctx.showRun(r, e);
    ctx.keep(r);
    $("#bridge-live").textContent = `run #${m.run} ${end}: ${s.samples} samples, RMSTE ${fmt(s.metrics.rmste_ss_um)} µm, digest ${s.digest}`;
    ctx.status(`Stage run #${m.run} on ${backend} ${end}: ${s.samples} samples · RMSTE ${fmt(s.metrics.rmste_ss_um)} µm · kept in Compare${cols ? "" : " (metrics only: the bridge's record has the samples)"}`);
    if ($("#results").dataset.state === "stage") $("#results").dataset.state = "done";
  }

  // ------------------------------------------------------------ requests

  async function runOnStage() {
    if (!client?.connected || !ctx.isValid()) return;
    // The stage's run takes the plots: a local run on the last change is not wanted now.
    ctx.cancelAutoRun();
    const e = ctx.experiment();
    const text = JSON.stringify(e);
    const ctl = client.role === "controller";
    say(ctl ? "Loading the experiment on the stage…" : "Queueing the experiment…");
    try {
      const id = await client.load(text);
      if (id !== null) ours.set(id, { exp: e, text });
      else unnamed.push({ exp: e, text });
      if (ctl) {
        await client.start();
        say(`Run #${id ?? "?"} queued and the queue started.`);
      } else say(`Run #${id ?? "?"} queued: the controlling client starts the queue.`);
    } catch (err) {
      say(err.code === "refused" ? `The stage refused the experiment: ${err.message}` : err.message, "error");
    }
  }

  const act = (verb, done) => async () => {
    if (!client) return;
    try {
      await client[verb]();
      if (done) say(done);
    } catch (err) {
      say(err.message, "error");
    }
  };

  /** The samples of the last live run that reached the page, as core's trace CSV. */
  async function saveReceived() {
    const l = live;
    if (!l?.whole || !l.received) return;
    const n = l.k;
    const c = l.columns.length;
    const values = new Float64Array(n * c);
    for (let j = 0; j < c; j++) {
      const col = l.dst[j];
      for (let r = 0; r < n; r++) values[r * c + j] = col[r];
    }
    const csv = (await ctx.tools()).telemetryCsv(l.ts, l.columns, values);
    window.piezolab.stage.saved = csv;
    const a = el("a", { href: URL.createObjectURL(new Blob([csv], { type: "text/csv" })), download: `stage-run-${l.run}-received.csv` });
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }

  $("#bridge-connect").addEventListener("click", connect);
  $("#usb-connect").addEventListener("click", connectUsb);
  // The stage link is in the full module: a pointer over a Connect button,
  // or the focus on one, starts loading it before the click.
  for (const b of ["#bridge-connect", "#usb-connect"]) {
    for (const ev of ["pointerenter", "focus"]) $(b).addEventListener(ev, () => ctx.tools().catch(() => {}), { once: true });
  }
  $("#bridge-save").addEventListener("click", saveReceived);
  if (!webUsbAvailable(ctx.core)) {
    $("#usb-connect").disabled = true;
    $("#usb-hint").textContent = NO_WEBUSB;
  } else {
    $("#usb-hint").textContent = "A piezolab board (a NUCLEO-H743ZI2 with the firmware of hw-bridge/firmware-stm32) runs the law itself and talks to this page over WebUSB: nothing to install on this computer.";
  }
  $("#bridge-token").addEventListener("keydown", (ev) => { if (ev.key === "Enter") connect(); });
  $("#bridge-disconnect").addEventListener("click", () => client?.disconnect());
  $("#bridge-run").addEventListener("click", runOnStage);
  $("#bridge-stop").addEventListener("click", act("stop", "Stop sent: the output ramps to the safe value and the queue pauses."));
  $("#bridge-take").addEventListener("click", act("takeControl"));
  $("#bridge-release").addEventListener("click", act("release"));
  $("#estop").addEventListener("click", act("estop", "E-stop sent: the loop trips at its next sample."));
  $("#bridge-trips").replaceChildren(el("li", { class: "empty", text: "none" }));
  setState("offline");

  return {
    /** True while connected to a stage (controller or observer). */
    connected: () => client !== null && (state() === "controller" || state() === "observer"),
    /** Queues a PSO tuning of `text` on the stage (`request`: core's
     * TuneRequest) and, for the controller, starts the queue. */
    async tune(text, request) {
      const id = await client.tune(text, request);
      if (client.role === "controller") await client.start();
      return id;
    },
    /** True while this page controls the stage and a run of it is live. */
    drivingLive: () => client?.role === "controller" && live !== null && !live.ended,
    /** Changes a parameter of the live run (the answer shows in the panel). */
    setParam(name, value) {
      client.setParam(name, value).catch((e) => say(`${name}: ${e.message}`, "error"));
    },
    busy: () => live !== null && !live.ended && live.shown,
    detach: () => { if (live) live.shown = false; },
  };
}
