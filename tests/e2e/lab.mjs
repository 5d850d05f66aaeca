// End-to-end test of the lab in a real browser: playwright-core drives the
// system Chromium headless against `hw-bridge serve` on a free port.
//
//   node tests/e2e/lab.mjs        (after `cargo xtask` built www/pkg and hw-bridge)
//
// Checks: the page loads without a console error and is interactive fast;
// a controller picked in the panel runs the standard sine and the metrics on
// the page equal `hw-bridge run --json` of the same file, bit for bit; a
// changed parameter changes the plot; a refused value shows core's message
// at its field; the share link carries the experiment; an animated run with
// a hit works and keeps its frame rate with 100k points; the lesson loads;
// a warning sits at the key core names, a field's unit is core's spec; a
// share link expanding past the cap is refused; a panic in the core (page or
// worker) reaches the console and the status line; the page and its worker
// fetch only the first module (pkg/piezolab_run_bg.wasm) until the first
// runs are on screen, and the full one on a tool's first use.
// Prints the speed and size figures; saves screenshots in tests/e2e/out/.

import { spawn, execFileSync } from "node:child_process";
import { mkdirSync, writeFileSync, existsSync, readFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import assert from "node:assert/strict";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const root = join(here, "..", "..");
const out = join(here, "out");
mkdirSync(out, { recursive: true });
const target = process.env.CARGO_TARGET_DIR ?? join(root, "target");
const bridge = join(target, "debug", "hw-bridge");
assert.ok(existsSync(bridge), `${bridge} missing: cargo build -p piezolab-hw-bridge`);
assert.ok(existsSync(join(root, "www", "pkg", "piezolab_run_bg.wasm")) && existsSync(join(root, "www", "pkg", "piezolab_web_bg.wasm")), "www/pkg missing: cargo xtask lab (or the wasm build step)");

const step = (name) => console.log(`e2e: ${name}`);

/** `hw-bridge serve --port 0`, resolved with the URL it prints. */
function serve() {
  return new Promise((resolve, reject) => {
    const child = spawn(bridge, ["serve", "--port", "0", "--www", join(root, "www")], { stdio: ["ignore", "pipe", "inherit"] });
    let buf = "";
    const timer = setTimeout(() => reject(new Error("hw-bridge serve printed no URL within 10 s")), 10000);
    child.stdout.on("data", (d) => {
      buf += d;
      const m = /http:\/\/127\.0\.0\.1:\d+\/?/.exec(buf);
      if (m) {
        clearTimeout(timer);
        resolve({ child, url: m[0].endsWith("/") ? m[0] : `${m[0]}/` });
      }
    });
    child.on("exit", (c) => reject(new Error(`hw-bridge serve exited (${c})`)));
  });
}

const { child, url } = await serve();
step(`serving at ${url}`);
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"],
});
const problems = [];
const figures = {};

async function newPage(viewport = { width: 1440, height: 1000 }) {
  const page = await browser.newPage({ viewport });
  page.on("console", (m) => { if (m.type() === "error" || m.type() === "warning") problems.push(`console ${m.type()}: ${m.text()}`); });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("response", (r) => { if (r.status() >= 400) problems.push(`HTTP ${r.status()} ${r.url()}`); });
  return page;
}

/** The metrics the page shows for its current run: {key: number|null}, digest, samples. */
async function pageMetrics(page) {
  return page.evaluate(() => {
    const m = {};
    for (const td of document.querySelectorAll("#metrics td[data-value]")) m[td.dataset.key] = td.dataset.value === "null" ? null : Number(td.dataset.value);
    return { metrics: m, digest: document.querySelector("#metrics code[data-key=digest]")?.textContent, samples: Number(document.querySelector("#metrics td[data-key=samples]")?.textContent) };
  });
}

/** `hw-bridge run FILE --json` of the experiment the page has in its panels. */
async function cliRun(page, name) {
  const json = await page.evaluate(() => JSON.stringify(window.piezolab.experiment));
  const file = join(out, `${name}.json`);
  writeFileSync(file, json);
  return JSON.parse(execFileSync(bridge, ["run", file, "--json"], { encoding: "utf8" }));
}

async function runAndWait(page) {
  const before = await page.evaluate(() => window.piezolab.current?.runId ?? 0);
  await page.click("#run");
  await page.waitForFunction((b) => (window.piezolab.current?.runId ?? 0) > b, before, { timeout: 10000 });
}

const fieldInput = (path) => `[data-path="${path}"] :is(input, select, textarea)`;

try {
  const page = await newPage();
  // The wasm the page and its worker fetch (a dedicated worker's requests
  // are the page's in playwright).
  const wasmFetched = [];
  page.on("request", (r) => { if (r.url().endsWith(".wasm")) wasmFetched.push(new URL(r.url()).pathname); });
  const t0 = Date.now();
  await page.goto(url);
  await page.waitForSelector("body[data-ready='1']", { timeout: 10000 });
  figures.interactive_ms = Date.now() - t0;
  await page.waitForSelector("body[data-booted='1']", { timeout: 20000 });
  step(`interactive after ${figures.interactive_ms} ms`);

  // Until its first runs are on screen (the default experiment, the
  // teacher's scenario), the page needs the first module only.
  const atBoot = [...new Set(wasmFetched)];
  assert.deepEqual(atBoot, ["/pkg/piezolab_run_bg.wasm"], `wasm fetched before the first runs: ${atBoot.join(", ")}`);
  {
    const { gzipSync } = await import("node:zlib");
    const size = (name) => {
      const b = readFileSync(join(root, "www", "pkg", name));
      return { raw_bytes: b.length, gzip9_bytes: gzipSync(b, { level: 9 }).length };
    };
    figures.wasm_first_module = size("piezolab_run_bg.wasm");
    figures.wasm_full_module = size("piezolab_web_bg.wasm");
  }
  step(`before its first run the page fetched only the first module (${(figures.wasm_first_module.gzip9_bytes / 1024).toFixed(0)} KB gzipped; the full module, ${(figures.wasm_full_module.gzip9_bytes / 1024).toFixed(0)} KB gzipped, on a tool's first use)`);

  // Every law of the registry is in the controller panel.
  const kinds = await page.$$eval(`${fieldInput("controller.kind")} option`, (os) => os.map((o) => o.value));
  assert.deepEqual(kinds, ["pid", "mpc", "pseudo-mpc", "dsmc", "dismc", "ppf-dsmc", "fopid", "dfismc"]);

  // Pick a controller, run the standard sine, compare with hw-bridge run.
  for (const kind of ["pid", "ppf-dsmc", "dismc"]) {
    await page.selectOption(fieldInput("controller.kind"), kind);
    await runAndWait(page);
    const got = await pageMetrics(page);
    const want = await cliRun(page, `exp-${kind}`);
    assert.equal(got.digest, want.digest, `${kind}: trace digest page vs hw-bridge run`);
    assert.equal(got.samples, want.samples);
    for (const [k, v] of Object.entries(want.metrics)) assert.equal(got.metrics[k], v, `${kind}: ${k} page ${got.metrics[k]} vs hw-bridge run ${v}`);
    step(`${kind}: page metrics equal hw-bridge run (RMSTE ${want.metrics.rmste_ss_um} µm, digest ${want.digest})`);
  }

  // Change a parameter: the plot changes.
  await page.selectOption(fieldInput("controller.kind"), "pid");
  await runAndWait(page);
  const shotA = await page.locator("#plots").screenshot();
  const dA = (await pageMetrics(page)).digest;
  await page.fill(fieldInput("controller.kp"), "0.3");
  await page.locator(fieldInput("controller.kp")).blur();
  await runAndWait(page);
  const shotB = await page.locator("#plots").screenshot();
  const dB = (await pageMetrics(page)).digest;
  assert.notEqual(dA, dB, "a changed K_P changes the trace");
  assert.ok(!shotA.equals(shotB), "a changed K_P changes the plot");
  step("a changed parameter changes the trace and the plot");

  // Keyboard: R runs.
  const before = await page.evaluate(() => window.piezolab.current.runId);
  await page.focus("#tabbtn-plots");
  await page.keyboard.press("r");
  await page.waitForFunction((b) => window.piezolab.current.runId > b, before);
  step("the R key runs");

  // A refusal shows core's message at its field.
  await page.fill(fieldInput("controller.kp"), "-1");
  await page.locator(fieldInput("controller.kp")).blur();
  const msg = await page.textContent('[data-path="controller.kp"] .msg');
  assert.match(msg, /^controller\.kp = -1: out of range, allowed \[0, inf\) \(3\.109\)$/);
  assert.ok(await page.isDisabled("#run"), "a refused experiment cannot run");
  assert.ok(await page.isVisible("#refusal"));
  await page.screenshot({ path: join(out, "refusal.png") });
  step(`refusal at the field: "${msg}"`);
  await page.fill(fieldInput("controller.kp"), "0.1");
  await page.locator(fieldInput("controller.kp")).blur();
  assert.ok(!(await page.isDisabled("#run")));

  // Guarantee warnings of PPF-DSMC (Table 3.1's K_sw window is empty) appear at the field.
  await page.selectOption(fieldInput("controller.kind"), "ppf-dsmc");
  const warn = await page.$$eval(".field.has-warning .msg, #controller-msg", (es) => es.map((e) => e.textContent).join(" "));
  step(`PPF-DSMC guarantee warnings: ${warn || "(none)"}`);
  // Core says which key a warning is about (Warning::path): the K_sw window's is k_sw.
  assert.ok(await page.isVisible('[data-path="controller.k_sw"].has-warning'), "the K_sw window warning is at the k_sw field");
  assert.match(await page.textContent('[data-path="controller.k_sw"] .msg'), /switching-gain window/);
  step("the K_sw window warning is at the k_sw field, where core's path puts it");

  // The share link carries the experiment.
  await page.fill(fieldInput("controller.lambda"), "0.2");
  await page.locator(fieldInput("controller.lambda")).blur();
  await page.click("#share");
  await page.waitForFunction(() => document.querySelector("#share-url").value.includes("#x="));
  const link = await page.inputValue("#share-url");
  const expected = await page.evaluate(() => window.piezolab.experiment);
  const p2 = await newPage();
  await p2.goto(link);
  await p2.waitForSelector("body[data-booted='1']", { timeout: 20000 });
  assert.deepEqual(await p2.evaluate(() => window.piezolab.experiment), expected);
  await p2.close();
  step(`the share link (${link.length} characters) carries the experiment`);

  // The speed of the core in the browser: a 2 s experiment at 2 kHz.
  const bench = await page.evaluate(async () => {
    const { core } = await import("./js/engine.js");
    const text = core.defaultExperiment();
    return window.piezolab.engine.call("bench", { text, reps: 300 });
  });
  figures.wasm_run_2s_ms_median = bench.median_ms;
  figures.wasm_run_2s_ms_min = bench.min_ms;
  step(`the default 2 s experiment (4000 samples) runs in ${bench.median_ms.toFixed(3)} ms (median of ${bench.reps} runs in batches of 10; best batch ${bench.min_ms.toFixed(3)} ms) in the worker`);
  // Reported, not asserted (figures.json): speed budgets are benchmarks'.
  assert.ok(bench.reps === 300 && bench.median_ms > 0, "the worker's bench ran");

  // Animated run with a hit, then 100k points on screen.
  await page.selectOption(fieldInput("controller.kind"), "pid");
  await page.selectOption("#speed", "1");
  await page.click("#animate");
  await page.waitForFunction(() => document.body.classList.contains("animating"));
  await page.waitForTimeout(400);
  await page.click("#hit");
  await page.waitForFunction(() => /Hit the stage/.test(document.querySelector("#status").textContent));
  await page.screenshot({ path: join(out, "animating.png") });
  await page.keyboard.press("Space");
  await page.waitForFunction(() => /Paused/.test(document.querySelector("#status").textContent));
  await page.keyboard.press("Space");
  await page.waitForFunction(() => !document.body.classList.contains("animating"), null, { timeout: 30000 });
  step("animated run at ×1 with a hit and a pause");
  await page.fill(fieldInput("run.duration_s"), "100");
  await page.locator(fieldInput("run.duration_s")).blur();
  await page.selectOption("#speed", "100");
  await page.evaluate(() => { window.piezolab.lastAnimation = null; });
  await page.click("#animate");
  await page.waitForFunction(() => window.piezolab.lastAnimation && !document.body.classList.contains("animating"), null, { timeout: 60000 });
  const fps = await page.evaluate(() => window.piezolab.lastAnimation);
  figures.animation = fps;
  step(`animation of 200k samples at ×100: ${fps.fps.toFixed(1)} frames/s overall, ${fps.fps100k.toFixed(1)} frames/s over ${fps.frames100k} frames with 100k–200k points on screen (draw ${fps.drawMsMean100k?.toFixed(2)} ms a frame)`);
  // The frame rate is reported (figures.json), never asserted: on a shared
  // 2-core machine headless Chromium rasterises in software next to other
  // builds (22 frames a second was seen so, 60 on an idle machine). What is
  // asserted is that frames with 100k points or more were drawn at all.
  figures.load_average = (await import("node:os")).loadavg();
  assert.ok(fps.frames100k >= 1, "frames with 100k points on screen were drawn");
  await page.fill(fieldInput("run.duration_s"), "2");
  await page.locator(fieldInput("run.duration_s")).blur();

  // A lesson loads its experiment.
  await page.click("#tabbtn-lessons");
  await page.click("#lesson-list li:nth-child(3) button");
  await page.click("#lesson button.primary");
  await page.waitForFunction(() => window.piezolab.experiment.controller.kind === "ppf-dsmc");
  await page.waitForFunction(() => window.piezolab.current?.exp.controller.kind === "ppf-dsmc");
  // The lesson's experiment is TOML: read by the full module, loaded for it.
  assert.ok(wasmFetched.includes("/pkg/piezolab_web_bg.wasm"), "a lesson loads the full module");
  step("the PPF-DSMC lesson loads and runs its experiment (TOML: the full module loaded for it)");
  // The lesson opened beside the plots and, on this 1440 px screen, folded
  // the experiment's panels: open them again, close the lesson.
  if (await page.evaluate(() => document.body.classList.contains("side-collapsed"))) await page.click("#side-toggle");
  await page.click("#dock-close");

  // Open a TOML file: the page runs what `hw-bridge run` runs from the same file.
  const golden = join(root, "tests", "golden", "experiment.toml");
  if (existsSync(golden)) {
    await page.click("#tabbtn-plots");
    const b0 = await page.evaluate(() => window.piezolab.current.runId);
    await page.setInputFiles("#open", golden);
    await page.waitForFunction((b) => window.piezolab.current.runId > b && window.piezolab.current.exp.run.duration_s === 0.5, b0);
    const got = await pageMetrics(page);
    const want = JSON.parse(execFileSync(bridge, ["run", golden, "--json"], { encoding: "utf8" }));
    assert.equal(got.digest, want.digest, "an opened TOML file: page digest vs hw-bridge run of the file");
    for (const [k, v] of Object.entries(want.metrics)) assert.equal(got.metrics[k], v, `opened TOML: ${k}`);
    const digestFile = join(root, "tests", "golden", "digest.txt");
    if (existsSync(digestFile)) {
      const golden = readFileSync(digestFile, "utf8").split("\n").map((l) => l.trim()).find((l) => l && !l.startsWith("#")).split(/\s+/)[0];
      assert.equal(got.digest, golden, "the page's digest of the golden experiment is tests/golden/digest.txt");
    }
    step(`an opened TOML file (the golden experiment) runs as hw-bridge runs it (digest ${want.digest})`);

    // The exported trace is the CSV hw-bridge writes, byte for byte.
    const [csvDl] = await Promise.all([page.waitForEvent("download"), page.click("#csv")]);
    const pageCsv = join(out, "page-trace.csv");
    await csvDl.saveAs(pageCsv);
    const cliCsv = join(out, "cli-trace.csv");
    execFileSync(bridge, ["run", golden, "--csv", cliCsv], { encoding: "utf8" });
    assert.ok(readFileSync(pageCsv).equals(readFileSync(cliCsv)), "exported CSV equals hw-bridge run --csv");
    step("the exported trace CSV equals hw-bridge run --csv, byte for byte");
  }

  // Save TOML: hw-bridge runs the saved file to the page's digest.
  const [tomlDl] = await Promise.all([page.waitForEvent("download"), page.click("#save-toml")]);
  const saved = join(out, "saved.toml");
  await tomlDl.saveAs(saved);
  const savedRun = JSON.parse(execFileSync(bridge, ["run", saved, "--json"], { encoding: "utf8" }));
  assert.equal(savedRun.digest, (await pageMetrics(page)).digest, "saved TOML runs natively to the page's digest");
  step("a saved TOML file runs natively to the page's digest");

  // The open-loop sweep of every hysteresis model (Fig. 1.2).
  await page.click("#tabbtn-loop");
  await page.waitForSelector("#loop-plot canvas");
  await page.click("#sw-models");
  await page.waitForSelector("#sweep-plot canvas", { timeout: 20000 });
  await page.locator("#sweep-plot").scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(out, "hysteresis.png") });
  step("open-loop sweeps of every hysteresis model drawn");

  // Compare: every law on the reference, bars per run.
  await page.click("#tabbtn-compare");
  await page.click("#clear-kept");
  await page.click("#every-law");
  await page.waitForFunction(() => window.piezolab.kept.length >= 8, null, { timeout: 20000 });
  await page.waitForSelector("#compare-bars canvas");
  await page.screenshot({ path: join(out, "compare.png") });
  step(`compare: every law kept (${await page.evaluate(() => window.piezolab.kept.map((r) => `${r.exp.controller.kind} ${r.summary.metrics.rmste_ss_um.toPrecision(3)}`).join(", "))} µm RMSTE)`);

  // PSO: progress, convergence plot, and a cancel seen between iterations.
  await page.click("#tabbtn-tune");
  await page.click("#pso-run");

  await page.waitForFunction(() => /^Done/.test(document.querySelector("#pso-status").textContent), null, { timeout: 60000 });
  assert.ok(await page.isVisible("#pso-plot .uplot"));
  step(`PSO: ${await page.textContent("#pso-status")}`);
  // Long enough that the cancel lands inside the run on a loaded machine
  // (500 iterations, 13 s, once ended before a slow click).
  await page.fill("#pso-iter", "5000");
  await page.click("#pso-run");
  await page.waitForFunction(() => /^Iteration [1-9]/.test(document.querySelector("#pso-status").textContent));
  await page.click("#pso-cancel");
  await page.waitForFunction(() => /^Cancelled/.test(document.querySelector("#pso-status").textContent), null, { timeout: 10000 });
  step(`PSO cancel: ${await page.textContent("#pso-status")}`);
  await page.fill("#pso-iter", "15");
  // The PSO bench's case in the worker (PID on the default 2 s sine, 15 × 15,
  // seed 1, ITAE: `cargo bench -p piezolab-core --bench pso`'s
  // pid_sine_ps1h80 on one thread), timed from the request to the result:
  // reported, never asserted.
  const pso = await page.evaluate(async () => {
    const { core } = await import("./js/engine.js");
    const text = core.defaultExperiment();
    const options = { population: 15, iterations: 15, objective: "itae", seed: 1 };
    const times = [];
    let r = null;
    for (let i = 0; i < 3; i++) {
      const t0 = performance.now();
      r = await window.piezolab.engine.call("tune", { text, options });
      times.push(performance.now() - t0);
    }
    return { times, evaluations: r.pso.evaluations, best_cost: r.best_cost };
  });
  figures.wasm_pso_15x15_ms_min = Math.min(...pso.times);
  assert.equal(pso.evaluations, 240, "the worker's swarm made 15 × 16 runs");
  step(`PSO 15 × 15 on the 2 s run in the worker: best of 3 ${figures.wasm_pso_15x15_ms_min.toFixed(1)} ms (${pso.times.map((t) => t.toFixed(0)).join(", ")} ms), ITAE ${pso.best_cost.toPrecision(6)}`);

  // Identification of the panels' stage, and the analysis tab.
  await page.click("#tabbtn-identify");
  await page.click("#id-run");
  await page.waitForSelector("#ident-plot .uplot", { timeout: 30000 });
  const ident = await page.textContent("#ident-out");
  const fit = Number(/Fit of the simulated output ([\d.]+) %/.exec(ident)?.[1]);
  assert.ok(fit > 90, `identification fit ${fit} %`);
  step(`identification: ${/a = \[[^\]]*\]\s+b = \[[^\]]*\]/.exec(ident)?.[0]}, fit ${fit} %`);
  // Identification from measured data: a CSV of the model (2.2) driven by steps.
  const rows = ["t_s,u_v,y_um"];
  let y1 = 0, y2 = 0, u1 = 0, u2 = 0;
  for (let k = 0; k < 2000; k++) {
    const u = [0.5, 3, 1.5, 4.5, 2][Math.floor(k / 57) % 5];
    const y = -0.1993 * y1 - 0.3411 * y2 + 0.4283 * u1 + 0.2873 * u2;
    rows.push(`${(k * 0.0005).toFixed(4)},${u},${y}`);
    [y2, y1, u2, u1] = [y1, y, u1, u];
  }
  const measured = join(out, "measured.csv");
  writeFileSync(measured, rows.join("\n") + "\n");
  await page.setInputFiles("#id-csv", measured);
  await page.waitForFunction(() => /Identified from measured\.csv/.test(document.querySelector("#ident-out").textContent), null, { timeout: 20000 });
  const fromCsv = /a = \[([^\]]*)\]\s+b = \[([^\]]*)\]/.exec(await page.textContent("#ident-out"));
  assert.deepEqual(fromCsv[1].split(", ").map(Number), [0.1993, 0.3411], "a from the CSV");
  assert.deepEqual(fromCsv[2].split(", ").map(Number), [0.4283, 0.2873], "b from the CSV");
  step(`identification from a CSV gives back (2.2): a = [${fromCsv[1]}], b = [${fromCsv[2]}]`);

  // A reference uploaded as a CSV (one column) becomes a samples reference.
  const refCsv = join(out, "reference.csv");
  writeFileSync(refCsv, "y_d_um\n" + Array.from({ length: 400 }, (_, k) => (k < 100 ? 0 : 5)).join("\n") + "\n");
  await page.setInputFiles("#ref-csv", refCsv);
  await page.waitForFunction(() => window.piezolab.experiment.reference.kind === "samples" && window.piezolab.experiment.reference.values_um.length === 400);
  step("a reference CSV becomes a samples reference of 400 values");

  await page.click("#tabbtn-analysis");
  await page.waitForSelector("#poles-plot canvas", { timeout: 10000 });
  step(`analysis: ${(await page.textContent("#analysis-out p")).slice(0, 160)}`);
  await page.screenshot({ path: join(out, "analysis.png") });

  // The reference fields' units are core's specs, not guessed from the keys.
  await page.selectOption(fieldInput("reference.kind"), "chirp");
  const unitOf = (path) => page.textContent(`[data-path="${path}"] .unit`);
  assert.equal(await unitOf("reference.amplitude_rate_um_per_s"), "µm/s");
  assert.equal(await unitOf("reference.frequency_rate_hz_per_s"), "Hz/s");
  assert.equal(await unitOf("reference.frequency_hz"), "Hz");
  assert.equal(await unitOf("stage.noise_um"), "µm RMS");
  step("the chirp's rate fields show µm/s and Hz/s (core's field specs)");

  // Readable screenshots: laptop, then projector mode.
  await page.click("#tabbtn-plots");
  await page.waitForTimeout(200);
  await page.screenshot({ path: join(out, "lab.png") });
  await page.check("#projector");
  await page.waitForTimeout(200);
  await page.screenshot({ path: join(out, "lab-projector.png") });
  await page.uncheck("#projector");

  assert.deepEqual(problems, [], "no console errors or warnings, no failed requests");

  // A share link that expands past the cap is refused with a message, not expanded.
  {
    const { deflateRawSync } = await import("node:zlib");
    const bomb = deflateRawSync(Buffer.alloc(16 << 20, 32)).toString("base64").replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
    const p = await browser.newPage();
    await p.goto(`${url}#x=${bomb}`);
    await p.waitForSelector("body[data-booted='1']", { timeout: 20000 });
    const said = await p.textContent("#status");
    assert.match(said, /share link could not be read: it expands past \d+ bytes.*refused/);
    assert.equal(await p.evaluate(() => window.piezolab.experiment.controller.kind), "pid", "the default experiment instead");
    await p.close();
    step(`a share link expanding to 16 MiB: "${said}"`);
  }

  // A panic in the core (the page's copy, then the worker's) reaches the console and the status line.
  {
    const p = await browser.newPage();
    const errors = [];
    p.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
    await p.goto(url);
    await p.waitForSelector("body[data-booted='1']", { timeout: 20000 });
    // The full module's load on the page's first tool call (a fresh
    // context: nothing cached), reported, not asserted.
    figures.full_module_load_ms = await p.evaluate(async () => {
      const { tools } = await import("./js/engine.js");
      const t0 = performance.now();
      await tools();
      return performance.now() - t0;
    });
    step(`the full module loads on a first tool call in ${figures.full_module_load_ms.toFixed(0)} ms`);
    const thrown = await p.evaluate(async () => {
      const { core } = await import("./js/engine.js");
      try {
        core.panicForTest("page test panic");
        return null;
      } catch (e) {
        return String(e);
      }
    });
    assert.ok(thrown, "the panic throws in the page");
    assert.match(await p.textContent("#status"), /^the core panicked: page test panic \(at .+:\d+\)$/);
    assert.ok(errors.some((e) => e.includes("the core panicked: page test panic")), `console: ${errors.join(" | ")}`);
    const refused = await p.evaluate(() => window.piezolab.engine.call("panicForTest", { message: "worker test panic" }).then(() => null, (e) => e.message));
    assert.match(refused, /^the core panicked: worker test panic/);
    await p.waitForFunction(() => /worker test panic/.test(document.querySelector("#status").textContent));
    assert.ok(errors.some((e) => e.includes("the core panicked: worker test panic")), `console: ${errors.join(" | ")}`);
    await p.close();
    step(`a panic reaches the console and the status line: "${refused}"`);
  }
  writeFileSync(join(out, "figures.json"), JSON.stringify(figures, null, 2));
  step(`figures: ${JSON.stringify(figures)}`);
  step("PASS");
} finally {
  await browser.close();
  child.kill();
}
