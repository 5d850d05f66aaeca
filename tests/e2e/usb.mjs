// End-to-end test of the lab's WebUSB road to a board: playwright-core
// drives the system Chromium against a static copy of www/, whose
// `navigator.usb` is usb-double.js, a stand-in whose device side is the
// board's firmware logic compiled into the page's wasm (BoardSim, the
// simulated stage behind it). So the real transport (web/src/usb.rs and
// WebUsbStage in www/js/bridge.js), the real lab protocol and the real
// firmware logic meet with no board.
//
//   node tests/e2e/usb.mjs     (after the wasm build and cargo build -p piezolab-hw-bridge)
//
// Checks:
// - a browser without WebUSB says so in the connect panel, points to
//   hw-bridge, and its USB button is off;
// - Connect a board over USB asks the browser for a piezolab board (vendor
//   0x1209, a vendor-class interface), connects as the controller and
//   shows the board and its limits;
// - "Run on stage" runs the golden experiment (tests/golden) on the board:
//   its Summary's digest is the golden digest, every metric equals
//   `hw-bridge run --json` of the same text, every sample of y arrived
//   and equals `hw-bridge run --csv`; the board's timing is shown;
// - the board unplugged mid-run: the page says the board went away and
//   that the samples received are kept, saves them as CSV (core's trace
//   CSV, as many rows as arrived), and the board itself, unheard, tripped
//   its watchdog and parked its output at the safe value.
// Screenshots in tests/e2e/out/.

import { execFileSync } from "node:child_process";
import { writeFileSync, readFileSync } from "node:fs";
import { join } from "node:path";
import assert from "node:assert/strict";
import { launch, paths, staticServer } from "./common.mjs";

const { here, root, www, out, bridge } = paths();
const golden = readFileSync(join(root, "tests", "golden", "experiment.toml"), "utf8");
const goldenDigest = readFileSync(join(root, "tests", "golden", "digest.txt"), "utf8")
  .split("\n")
  .map((l) => l.trim())
  .find((l) => l && !l.startsWith("#"));
const double = readFileSync(join(here, "usb-double.js"), "utf8");

const step = (name) => console.log(`e2e usb: ${name}`);
const problems = [];
const browser = await launch();
const { server, url } = await staticServer(www);

async function newPage({ usb }) {
  const page = await browser.newPage({ viewport: { width: 1440, height: 1000 }, acceptDownloads: true });
  page.on("console", (m) => { if (m.type() === "error" || m.type() === "warning") problems.push(`console ${m.type()}: ${m.text()}`); });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("response", (r) => { if (r.status() >= 400) problems.push(`HTTP ${r.status()} ${r.url()}`); });
  if (usb) await page.addInitScript({ content: double });
  else await page.addInitScript(() => Object.defineProperty(Navigator.prototype, "usb", { get: () => undefined, configurable: true }));
  return page;
}

const booted = (page) => page.waitForSelector("body[data-booted='1']", { timeout: 30000 });
const untilState = (page, states, timeout = 15000) => page.waitForFunction((s) => s.includes(window.piezolab.stage.state), states, { timeout });
const message = (page) => page.textContent("#bridge-msg");

try {
  // ---------------------------------------------------------------- no WebUSB
  {
    const p = await newPage({ usb: false });
    await p.goto(url);
    await booted(p);
    assert.equal(await p.isDisabled("#usb-connect"), true, "no WebUSB: the USB button is off");
    const hint = await p.textContent("#usb-hint");
    assert.match(hint, /no WebUSB/);
    assert.match(hint, /Chrome or Edge/);
    assert.match(hint, /hw-bridge serve/);
    await p.locator("#bridge").screenshot({ path: join(out, "usb-none.png") });
    step(`a browser without WebUSB says so: "${hint.slice(0, 90)}…"`);
    await p.close();
  }

  // ---------------------------------------------------------------- the double
  const p = await newPage({ usb: true });
  // The golden experiment in the panels, through a share link.
  await p.goto(url);
  await booted(p);
  const hash = await p.evaluate(async (toml) => {
    const { tools } = await import("./js/engine.js");
    const { encodeShare } = await import("./js/share.js");
    return encodeShare((await tools()).toJson(toml));
  }, golden);
  await p.goto(`${url}#${hash}`);
  await p.reload();
  await booted(p);
  assert.equal(await p.isDisabled("#usb-connect"), false);
  await p.click("#usb-connect");
  await untilState(p, ["controller", "observer"]);
  assert.equal(await p.evaluate(() => window.piezolab.stage.state), "controller", "the page controls the board");
  const filters = await p.evaluate(() => window.__usbDouble.requests.at(-1).filters);
  assert.deepEqual(filters, [{ vendorId: 0x1209, classCode: 0xff }], "the page asks for piezolab boards only");
  const backend = await p.textContent('#bridge-facts dd[data-key="backend"]');
  assert.equal(backend, "board-sim:ps1h80");
  assert.match(await p.textContent('#bridge-facts dd[data-key="travel-y"]'), /µm/);
  assert.match(await message(p), /over USB/);
  await p.locator("#bridge").screenshot({ path: join(out, "usb-connected.png") });
  step(`connected over the WebUSB double: ${await p.textContent("#bridge-facts")}`);

  // The golden run on the board.
  await p.click("#bridge-run");
  await p.waitForFunction(() => window.piezolab.stage.runs.length > 0, null, { timeout: 60000 });
  const run = await p.evaluate(() => window.piezolab.stage.runs.at(-1));
  assert.equal(run.trip, null, `the run did not trip: ${JSON.stringify(run.summary.trips)}`);
  assert.equal(run.summary.digest, goldenDigest, "the board's digest is the golden digest");
  const text = await p.evaluate((id) => window.piezolab.stage.loaded[id], run.run);
  const file = join(out, "usb-run.json");
  writeFileSync(file, text);
  const want = JSON.parse(execFileSync(bridge, ["run", file, "--json"], { encoding: "utf8" }));
  assert.equal(want.digest, goldenDigest);
  for (const [k, v] of Object.entries(want.metrics)) assert.equal(run.summary.metrics[k], v, `${k}: board ${run.summary.metrics[k]} vs hw-bridge run ${v}`);
  const csv = join(out, "usb-run.csv");
  execFileSync(bridge, ["run", file, "--csv", csv]);
  const y = readFileSync(csv, "utf8").trim().split("\n").slice(1).map((l) => Number(l.split(",")[2]));
  const pageY = await p.evaluate(() => Array.from(window.piezolab.current.cols.y));
  assert.equal(pageY.length, y.length);
  assert.ok(pageY.every((v, i) => Object.is(v, y[i])), "every sample of y over USB equals the trace");
  assert.match(await p.textContent("#bridge-timing"), /p99\.9 .* µs .*overrun/);
  await p.screenshot({ path: join(out, "usb-summary.png") });
  step(`the golden run on the board: digest ${run.summary.digest} (golden), every metric and all ${y.length} samples of y equal hw-bridge run; timing: ${await p.textContent("#bridge-timing")}`);

  // Unplugged mid-run.
  await p.fill('[data-path="run.duration_s"] input', "20");
  await p.locator('[data-path="run.duration_s"] input').blur();
  // The panels take the change (validated) before the run goes.
  await p.waitForFunction(() => window.piezolab.experiment.run.duration_s === 20 && !document.querySelector("#bridge-run").disabled, null, { timeout: 10000 });
  await p.click("#bridge-run");
  await p.waitForFunction(() => { const l = window.piezolab.stage.live; return l && !l.ended && l.received > 400; }, null, { timeout: 30000 }).catch(async (e) => {
    throw new Error(`${e.message}: the live run ${JSON.stringify(await p.evaluate(() => window.piezolab.stage.live))}, the panel says "${await message(p)}", the board ${JSON.stringify(await p.evaluate(() => window.__usbDouble.board))}`);
  });
  const before = await p.evaluate(() => window.piezolab.stage.live);
  await p.evaluate(() => window.__usbDouble.unplug(1000));
  await untilState(p, ["offline"]);
  const msg = await message(p);
  assert.match(msg, /board went away/);
  assert.match(msg, /unplugged/);
  assert.match(msg, /cut off at sample/);
  assert.match(msg, /samples that reached this page are kept/);
  const board = await p.evaluate(() => window.__usbDouble.board);
  assert.equal(board.mode, "idle", "the board, unheard, ended the run");
  assert.equal(board.outputV, 0, "and parked its output at the safe value");
  assert.equal(await p.isVisible("#bridge-save"), true);
  const [download] = await Promise.all([p.waitForEvent("download"), p.click("#bridge-save")]);
  const saved = await p.evaluate(() => window.piezolab.stage.saved);
  const live = await p.evaluate(() => window.piezolab.stage.live);
  const rows = saved.trim().split("\n");
  assert.match(rows[0], /^t_s,y_d_um,y_um,u_v,e_um/);
  assert.equal(rows.length - 1, live.k, "the CSV has every sample that arrived");
  assert.ok(live.k >= before.received);
  await download.saveAs(join(out, "usb-received.csv"));
  await p.screenshot({ path: join(out, "usb-unplugged.png") });
  step(`unplugged at sample ${live.k}: "${msg.slice(0, 120)}…"; ${rows.length - 1} samples saved; the board parked (mode ${board.mode}, u = ${board.outputV} V)`);

  assert.deepEqual(problems, [], "no console errors, page errors or failed requests");
  step("all checks passed");
} finally {
  await browser.close();
  server.close();
}
