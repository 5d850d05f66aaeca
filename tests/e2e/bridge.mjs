// End-to-end test of the lab on a stage: playwright-core drives the system
// Chromium against `hw-bridge serve --port 0` and its simulated stage.
//
//   node tests/e2e/bridge.mjs     (after the wasm build and cargo build -p piezolab-hw-bridge)
//
// Checks: a copy of the lab served without the bridge (static hosting, no
// /ws) boots and runs as before, and its connect panel says there is no
// stage; opened without its token the lab cannot connect and says why (no
// token; a wrong token is refused with 403); opened with the printed URL it
// takes the token from the address (and out of the address bar). Then, once
// against a scripted hub (scripted-hub.mjs, put behind the pages' WebSocket
// by Playwright, so the UI is checked whatever the bridge serves) and once
// against the bridge's own session hub: the first page connects as the
// controller and shows the backend and the stage's limits; a second page
// connects as an observer; "Run on stage" runs the panels' experiment (PID
// on the standard sine) there; the observer receives the run live; the
// controller's page shows the Summary's metrics, whose digest and metrics
// equal `hw-bridge run --json` of the very text the page loaded, and every
// sample of y arrived; the run is in Compare as a stage run on both pages;
// the loop timing is shown; an e-stop from the observer trips a longer run
// and both pages show the trip with its sample; control passes on by
// release, and cannot be taken while another client has it; a disconnect and the bridge going away each show a clear
// message. Screenshots in tests/e2e/out/.
//
// Until the session hub lands, the bridge's /ws is an echo stand-in: the
// page recognises it and says so, and this test fails there, unless
// PIEZOLAB_E2E_STANDIN=1, which skips only the checks against the bridge's
// own hub.

import { spawn, execFileSync } from "node:child_process";
import { writeFileSync, readFileSync } from "node:fs";
import { join } from "node:path";
import { loadavg } from "node:os";
import assert from "node:assert/strict";
import { launch, paths, staticServer } from "./common.mjs";
import { ScriptedHub } from "./scripted-hub.mjs";

const { www, out, bridge } = paths();
const standinOk = process.env.PIEZOLAB_E2E_STANDIN === "1";

const step = (name) => console.log(`e2e bridge: ${name}`);

/** `hw-bridge serve --port 0`: resolves with its two stdout lines once printed. */
function serve() {
  return new Promise((resolve, reject) => {
    const child = spawn(bridge, ["serve", "--port", "0", "--www", www], { stdio: ["ignore", "pipe", "inherit"] });
    let buf = "";
    const timer = setTimeout(() => reject(new Error("hw-bridge serve printed no URL within 10 s")), 10000);
    child.stdout.on("data", (d) => {
      buf += d;
      const lines = buf.split("\n");
      if (lines.length < 3) return;
      clearTimeout(timer);
      const [page, ws] = lines;
      assert.match(page, /^http:\/\/127\.0\.0\.1:\d+\/\?token=[0-9a-f]{32,}$/, "first line: the page with its token");
      assert.match(ws, /^ws:\/\/127\.0\.0\.1:\d+\/ws$/, "second line: the WebSocket, without the token");
      resolve({ child, url: page, base: page.replace(/\?.*$/, ""), ws });
    });
    child.on("exit", (c) => reject(new Error(`hw-bridge serve exited (${c})`)));
  });
}

const browser = await launch();
const problems = [];

/**
 * A page whose console errors and warnings and failed requests are problems,
 * except those `expected` matches (a refused WebSocket logs one).
 */
async function newPage(expected = null) {
  const page = await browser.newPage({ viewport: { width: 1440, height: 1000 } });
  const note = (what) => { if (!expected?.test(what)) problems.push(what); };
  page.on("console", (m) => { if (m.type() === "error" || m.type() === "warning") { note(`console ${m.type()}: ${m.text()}`); if (process.env.DEBUG_E2E) console.log(m.text()); } });
  page.on("pageerror", (e) => { problems.push(`page error: ${e.message}`); if (process.env.DEBUG_E2E) console.log(`page error: ${e.message}`); });
  page.on("response", (r) => { if (r.status() >= 400) note(`HTTP ${r.status()} ${r.url()}`); });
  return page;
}

const booted = (page) => page.waitForSelector("body[data-booted='1']", { timeout: 30000 });
const bridgeState = (page) => page.evaluate(() => window.piezolab.stage.state);
const message = (page) => page.textContent("#bridge-msg");
/** Waits until the page's stage state is one of `states`. */
const untilState = (page, states, timeout = 15000) => page.waitForFunction((s) => s.includes(window.piezolab.stage.state), states, { timeout });
const refusedSocket = /WebSocket connection to .*\/ws\?token=.* failed|\/ws\?token=/;

/** The metrics the page shows for its current run (as lab.mjs reads them). */
async function pageMetrics(page) {
  return page.evaluate(() => {
    const m = {};
    for (const td of document.querySelectorAll("#metrics td[data-value]")) m[td.dataset.key] = td.dataset.value === "null" ? null : Number(td.dataset.value);
    return { metrics: m, digest: document.querySelector("#metrics code[data-key=digest]")?.textContent, samples: Number(document.querySelector("#metrics td[data-key=samples]")?.textContent) };
  });
}

const fieldInput = (path) => `[data-path="${path}"] :is(input, select, textarea)`;

async function setField(page, path, value) {
  await page.fill(fieldInput(path), String(value));
  await page.locator(fieldInput(path)).blur();
}

/**
 * The stage checks, on two pages opened with the token (`a` will control,
 * `b` observe): connect, run, live observer, Summary = hw-bridge run --json,
 * Compare, timing, e-stop, control, disconnect, and `goAway()` (the bridge
 * stopping). `hub`: the scripted hub, whose log shows the heartbeats.
 */
async function stageChecks(name, a, b, goAway, hub) {
  const say = (m) => step(`${name}: ${m}`);
  const shot = (m) => join(out, `stage-${name.replace(/\W+/g, "-")}-${m}.png`);
  if (!(await a.evaluate(() => document.body.dataset.booted))) {
    await a.goto(url);
    await booted(a);
  }
  if (!(await b.evaluate(() => document.body.dataset.booted))) {
    await b.goto(url);
    await booted(b);
  }
  // Count the heartbeats the page sends (the same module instance the lab uses).
  await a.evaluate(async () => {
    const { WebSocketStage } = await import("./js/bridge.js");
    const beat = WebSocketStage.prototype.heartbeat;
    window.heartbeats = [];
    WebSocketStage.prototype.heartbeat = function () {
      if (this.connected && this.role === "controller") window.heartbeats.push(performance.now());
      return beat.call(this);
    };
  });
  await a.click("#bridge-connect");
  await untilState(a, ["controller", "observer"]);
  assert.equal(await bridgeState(a), "controller", "the first client controls the stage");
  const backend = await a.textContent('#bridge-facts dd[data-key="backend"]');
  assert.match(backend, /sim/);
  assert.match(await a.textContent('#bridge-facts dd[data-key="travel-y"]'), /µm/);
  assert.ok(await a.isVisible("#estop"), "the e-stop shows while connected");
  await a.locator("#bridge").screenshot({ path: shot("connected") });
  say(`connected as the controller: ${await a.textContent("#bridge-facts")}`);

  await b.click("#bridge-connect");
  await untilState(b, ["controller", "observer"]);
  assert.equal(await bridgeState(b), "observer", "the second client observes");
  assert.ok(await b.isVisible("#estop"), "an observer may press the e-stop too");
  assert.equal(await b.textContent("#bridge-run"), "Queue on stage");
  say("a second page connects as an observer");

  // A local run kept on each page (a page load keeps none), to sit beside
  // the stage's in Compare.
  for (const p of [a, b]) {
    await p.waitForFunction(() => window.piezolab.current);
    await p.click("#keep");
  }

  // The panels' experiment: PID on the standard sine.
  assert.equal(await a.inputValue(fieldInput("controller.kind")), "pid");
  const runsBefore = await a.evaluate(() => window.piezolab.stage.runs.length);
  await a.click("#bridge-run");
  await b.waitForFunction(() => { const l = window.piezolab.stage.live; return l && l.k > 0 && !l.ended; }, null, { timeout: 20000 });
  const seen = await b.evaluate(() => window.piezolab.stage.live);
  await b.waitForTimeout(300);
  await b.screenshot({ path: shot("observer-live") });
  say(`the observer receives the run live (sample ${seen.k} of ${seen.samples} when first looked at)`);
  await a.waitForFunction((n) => window.piezolab.stage.runs.length > n, runsBefore, { timeout: 60000 });
  const run = await a.evaluate(() => window.piezolab.stage.runs.at(-1));
  assert.equal(run.trip, null, "the run did not trip: the heartbeat fed the watchdog");
  const text = await a.evaluate((id) => window.piezolab.stage.loaded[id], run.run);
  assert.ok(text, "the page kept the text it loaded");
  const file = join(out, `stage-run-${name.replace(/\W+/g, "-")}.json`);
  writeFileSync(file, text);
  const want = JSON.parse(execFileSync(bridge, ["run", file, "--json"], { encoding: "utf8" }));
  const got = await pageMetrics(a);
  assert.equal(run.summary.digest, want.digest, "the Summary's digest vs hw-bridge run --json");
  assert.equal(got.digest, want.digest, "the digest on the page vs hw-bridge run --json");
  assert.equal(got.samples, want.samples);
  for (const [k, v] of Object.entries(want.metrics)) assert.equal(got.metrics[k], v, `${k}: page ${got.metrics[k]} vs hw-bridge run ${v}`);
  // Every sample arrived in the page: the kept run's y is the trace's, bit for bit.
  const csv = join(out, `stage-run-${name.replace(/\W+/g, "-")}.csv`);
  execFileSync(bridge, ["run", file, "--csv", csv]);
  const y = readFileSync(csv, "utf8").trim().split("\n").slice(1).map((l) => Number(l.split(",")[2]));
  const pageY = await a.evaluate(() => Array.from(window.piezolab.current.cols.y));
  assert.equal(pageY.length, y.length);
  assert.ok(pageY.every((v, i) => Object.is(v, y[i])), "every telemetry sample of y equals the trace");
  await a.screenshot({ path: shot("summary") });
  say(`the page shows the Summary: digest ${got.digest}, every metric and all ${y.length} samples of y equal hw-bridge run (RMSTE ${want.metrics.rmste_ss_um} µm)`);
  const beats = await a.evaluate(() => window.heartbeats);
  const gap = Math.max(...beats.slice(1).map((t, i) => t - beats[i]));
  say(`the controller sent ${beats.length} heartbeats, at most ${gap.toFixed(0)} ms apart (every ${100} ms asked; load average ${loadavg()[0].toFixed(2)})`);
  if (hub) {
    const got = hub.log.filter((m) => m.kind === 0x09 && m.client === 1).map((m) => m.at);
    say(`the scripted hub received them at most ${Math.max(...got.slice(1).map((t, i) => t - got[i]))} ms apart (through Playwright's routed socket)`);
  }

  const timing = await a.evaluate(() => window.piezolab.stage.timing);
  assert.ok(timing && Number.isFinite(timing.p999_us), "the loop timing arrived");
  assert.match(await a.textContent("#bridge-timing"), /p99\.9 .* µs .*overrun/);
  say(`loop timing: ${await a.textContent("#bridge-timing")}`);

  // In Compare beside the local runs, labelled as a stage run, on both pages.
  for (const [p, who] of [[a, "controller"], [b, "observer"]]) {
    await p.waitForFunction((d) => window.piezolab.kept.some((r) => r.stage && r.summary.digest === d), want.digest, { timeout: 10000 });
    assert.ok(await p.evaluate(() => window.piezolab.kept.some((r) => !r.stage)), `${who}: local runs are kept beside it`);
  }
  await a.click("#tabbtn-compare");
  assert.ok((await a.locator("#kept .badge", { hasText: "stage run" }).count()) >= 1);
  await a.screenshot({ path: shot("compare") });
  await a.click("#tabbtn-plots");
  const observed = await b.evaluate((id) => window.piezolab.stage.runs.find((r) => r.run === id), run.run);
  assert.equal(observed?.summary.digest, want.digest, "the observer has the same run");
  assert.equal(observed.observed, true);
  say("the stage run is in Compare as a stage run on both pages");

  // An e-stop from the observer trips a longer run; both pages show it.
  const tripsBefore = await a.evaluate(() => window.piezolab.stage.trips.length);
  await setField(a, "run.duration_s", 20);
  // The local run of the change first (a page drawing 40000 points on a
  // loaded machine is slow, and the stage's watchdog is 500 ms).
  await a.waitForFunction(() => window.piezolab.current?.summary.samples === 40000 && !window.piezolab.current.stage);
  await a.click("#bridge-run");
  await b.waitForFunction(() => { const l = window.piezolab.stage.live; return l && l.samples === 40000 && l.k > 1000 && !l.ended; }, null, { timeout: 20000 });
  if (!hub) {
    // A controller parameter changed in the panel during the run goes to
    // the run live: PID keeps its state (ParamSet live), every page hears.
    await setField(a, "controller.kp", 0.12);
    for (const p of [a, b]) {
      await p.waitForFunction(() => /kp = 0\.12 \(live\)/.test(document.querySelector("#bridge-msg").textContent), null, { timeout: 10000 });
    }
    say(`a parameter changed during the run: "${await message(a)}"`);
  }
  await b.click("#estop");
  for (const p of [a, b]) {
    await p.waitForFunction((n) => window.piezolab.stage.trips.length > n, tripsBefore, { timeout: 10000 });
    assert.ok(await p.isVisible("#trip"), "the trip is shown prominently");
    assert.match(await p.textContent("#trip"), /^TRIP Stage tripped: run #\d+ at sample \d+ \(t = [\d.]+ s\): /);
  }
  const trip = await a.evaluate(() => window.piezolab.stage.trips.at(-1));
  assert.match(trip.message, /stop/i, "the trip is the e-stop's");
  await a.screenshot({ path: shot("trip") });
  say(`an e-stop from the observer trips the run: ${trip.text}`);
  const all = await a.evaluate(() => window.heartbeats);
  say(`heartbeats over both runs: ${all.length}, at most ${Math.max(...all.slice(1).map((t, i) => t - all[i])).toFixed(0)} ms apart`);
  await setField(a, "run.duration_s", 2);

  // The PSO tab on the stage (the bridge's hub): a tuning queued from the
  // page runs every particle on the stage and its result comes back.
  if (!hub) {
    await setField(a, "run.steady_state_from_s", 0.05);
    await setField(a, "run.duration_s", 0.1);
    // The local run of the change (200 samples) is quick; the stage's run
    // before must have ended.
    await a.waitForFunction(() => { const l = window.piezolab.stage.live; return !l || l.ended; });
    await a.click("#tabbtn-tune");
    assert.ok(await a.isVisible("#pso-stage"), "Tune on the stage shows while connected");
    await a.fill("#pso-pop", "2");
    await a.fill("#pso-iter", "1");
    await a.click("#pso-stage");
    await a.waitForFunction(() => /on the stage after 4 particle runs/.test(document.querySelector("#pso-status").textContent), null, { timeout: 30000 })
      .catch(async (e) => { throw new Error(`no tuning result on the stage: the PSO tab says "${await a.textContent("#pso-status")}", the stage panel "${await message(a)}" (${e.message})`); });
    const tuned = await a.textContent("#pso-status");
    assert.match(tuned, /^Done on the stage after 4 particle runs: best itae /);
    assert.ok(await a.isVisible("#tune-out button"), "the tuned parameters can be used");
    await a.screenshot({ path: shot("tune") });
    say(`the PSO tab on the stage: ${tuned}`);
    await a.click("#tabbtn-plots");
    await setField(a, "run.duration_s", 2);
    await setField(a, "run.steady_state_from_s", 1);
  }

  // Control passes on by release, to the next client in line; taking it
  // while another client has it is refused.
  await a.click("#bridge-release");
  await untilState(a, ["observer"]);
  await untilState(b, ["controller"]);
  await a.click("#bridge-take");
  await a.waitForFunction(() => /another client controls the stage/.test(document.querySelector("#bridge-msg").textContent));
  const busy = await message(a);
  await b.click("#bridge-release");
  await untilState(b, ["observer"]);
  await untilState(a, ["controller"]);
  say(`control passes on by release, both ways; taking it from another client: "${busy}"`);

  // A disconnect, then the bridge going away.
  await b.click("#bridge-disconnect");
  await untilState(b, ["offline"]);
  assert.match(await message(b), /^Disconnected from the stage/);
  assert.ok(await b.isHidden("#estop"));
  await goAway();
  await untilState(a, ["offline"]);
  assert.match(await message(a), /The connection to the stage closed/);
  assert.ok(await a.isHidden("#estop"));
  await a.locator("#bridge").screenshot({ path: shot("closed") });
  say(`the bridge went away: "${await message(a)}"`);
}

const { child, url, base } = await serve();
step(`serving at ${base} (the token is on the first line)`);
const stat = await staticServer(www);
let pass = false;

try {
  // ---------------------------------------------------------- static hosting
  {
    const page = await newPage(refusedSocket);
    await page.goto(stat.url);
    await booted(page);
    assert.ok((await page.evaluate(() => window.piezolab.current?.summary.samples)) > 0, "a static copy runs locally as before");
    assert.match(await page.textContent("#bridge-hint"), /static hosting/);
    await page.fill("#bridge-token", "0123456789abcdef");
    await page.click("#bridge-connect");
    await page.waitForFunction(() => /Could not connect/.test(document.querySelector("#bridge-msg").textContent), null, { timeout: 15000 });
    assert.equal(await bridgeState(page), "offline");
    assert.ok(await page.isHidden("#estop"), "no e-stop without a stage");
    await page.click("#run");
    await page.waitForFunction(() => /^Ran /.test(document.querySelector("#status").textContent));
    step(`static hosting: the lab runs; connecting says "${(await message(page)).slice(0, 90)}…"`);
    await page.close();
  }

  // ---------------------------------------------------------- no token, wrong token
  {
    const page = await newPage(refusedSocket);
    await page.goto(base);
    await booted(page);
    assert.equal(await page.inputValue("#bridge-token"), "", "no token in the address: the field is empty");
    await page.click("#bridge-connect");
    assert.match(await message(page), /^No token: open the address hw-bridge serve printed/);
    assert.equal(await bridgeState(page), "offline");
    await page.fill("#bridge-token", "f".repeat(64));
    await page.click("#bridge-connect");
    await page.waitForFunction(() => /Could not connect/.test(document.querySelector("#bridge-msg").textContent), null, { timeout: 15000 });
    assert.match(await message(page), /refused the token/);
    assert.equal(await bridgeState(page), "offline");
    await page.locator("#bridge").screenshot({ path: join(out, "stage-refused.png") });
    step("without the token the page cannot connect, and says so; a wrong token is refused");
    await page.close();
  }

  // ---------------------------------------------------------- a scripted hub
  // The stage UI end to end against the scripted hub (scripted-hub.mjs),
  // which Playwright puts behind the pages' WebSocket: this runs whether or
  // not the bridge's own hub has landed.
  {
    // Its watchdog is looser than the bridge's 500 ms: a routed socket's
    // frames pass through this process and the browser's debugging channel,
    // which on a loaded machine delays them by a few hundred ms more than a
    // real socket (the bridge's hub is checked at its own 500 ms below).
    const hub = new ScriptedHub({ bridge, dir: out, watchdogMs: 2000 });
    const route = async (p) => { await p.routeWebSocket(/\/ws\?token=/, (ws) => hub.attach(ws)); return p; };
    const a = await route(await newPage());
    const b = await route(await newPage());
    await stageChecks("scripted hub", a, b, () => hub.shutdown(), hub);
    await a.close();
    await b.close();
  }

  // ---------------------------------------------------------- the bridge's hub
  const a = await newPage();
  await a.goto(url);
  await booted(a);
  assert.ok(!a.url().includes("token="), `the token left the address bar: ${a.url()}`);
  assert.equal((await a.inputValue("#bridge-token")).length, 64, "the token came from the address");
  await a.click("#bridge-connect");
  await a.waitForFunction(() => ["controller", "observer"].includes(window.piezolab.stage.state) || /echoed|not in the lab protocol/.test(document.querySelector("#bridge-msg").textContent), null, { timeout: 15000 });
  if ((await bridgeState(a)) === "offline") {
    const msg = await message(a);
    await a.locator("#bridge").screenshot({ path: join(out, "stage-standin.png") });
    assert.match(msg, /echoed the lab's Hello back/, "a bridge with the echo stand-in is recognised");
    if (!standinOk) throw new Error(`the bridge's /ws is the echo stand-in, not the session hub: the stage checks cannot run against it (the page says: ${msg}). PIEZOLAB_E2E_STANDIN=1 runs the other checks only.`);
    step(`the bridge's /ws is the echo stand-in, and the page says so: "${msg}"`);
    step("PIEZOLAB_E2E_STANDIN=1: the checks against the bridge's own hub are skipped");
  } else {
    await a.click("#bridge-disconnect");
    await untilState(a, ["offline"]);
    const b = await newPage();
    await b.goto(url);
    await booted(b);
    await stageChecks("the bridge's hub", a, b, () => child.kill("SIGTERM"), null);
  }
  assert.deepEqual(problems, [], "no console errors or warnings, no failed requests");
  pass = true;
  step("PASS");
} finally {
  await browser.close();
  child.kill();
  stat.server.close();
  if (!pass) process.exitCode = 1;
}
