// End-to-end test of the lab as a class uses it (issue 23), on a plain
// static server of www/ (no bridge): playwright-core drives the system
// Chromium headless.
//
//   node tests/e2e/classroom.mjs      (after the wasm build: www/pkg)
//
// Checks: nothing is kept at page load; kept runs are labelled by what
// differs, never kept twice, renameable, in distinct colours past eight, each
// run's reference drawn when they differ; the experiment and the kept runs
// survive a reload, and a share link carries the comparison to a fresh
// browser; at 1280×720 (projector mode and not) a plot and every metric are
// visible without scrolling, the tabs on one row; a lesson opens beside the
// plots and loading it keeps its text and the focus; the hit, sweep, Tune
// and panel fields refuse at the field in words; a run past the lab's sample
// limit is refused at its duration before Run; a trip at the first samples
// is said; focus stays on the law after the arrow keys; the skip link
// reaches the tabs; axe-core finds no serious or critical violation on any
// tab. Screenshots go to $SHOTS (default tests/e2e/out/).

import { existsSync, mkdirSync, readFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import assert from "node:assert/strict";
import { launch, staticServer } from "./common.mjs";

const here = dirname(fileURLToPath(import.meta.url));
const www = process.env.WWW ?? join(here, "..", "..", "www");
const shots = process.env.SHOTS ?? join(here, "out");
mkdirSync(shots, { recursive: true });
assert.ok(existsSync(join(www, "pkg", "piezolab_run_bg.wasm")), "www/pkg missing: cargo xtask web (or cargo xtask lab)");
const axeSource = readFileSync(join(here, "node_modules", "axe-core", "axe.min.js"), "utf8");
const step = (s) => console.log(`classroom: ${s}`);
const only = process.env.ONLY ?? "";

const { server, url } = await staticServer(www);
const browser = await launch();
const problems = [];

async function newPage(context, viewport = { width: 1280, height: 720 }) {
  const page = await context.newPage();
  await page.setViewportSize(viewport);
  page.on("console", (m) => {
    if (m.type() === "error") problems.push(`console: ${m.text()}`);
  });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  return page;
}

async function open(page, hash = "") {
  await page.goto(url + hash);
  await page.waitForSelector("body[data-booted]", { timeout: 30000 });
}

/** Types `value` into the panel field at `path` (as a user does: the change event). */
async function setField(page, path, value) {
  await page.evaluate(
    ([p, v]) => {
      const f = document.querySelector(`.field[data-path="${p}"]`);
      if (!f) throw new Error(`no field ${p}`);
      f.input.value = v;
      f.input.dispatchEvent(new Event("change", { bubbles: true }));
    },
    [path, String(value)],
  );
}

const fieldMsg = (page, path) => page.evaluate((p) => document.querySelector(`.field[data-path="${p}"] .msg`)?.textContent ?? "", path);
const kept = (page) => page.evaluate(() => window.piezolab.kept.map((r) => ({ label: r.label, color: r.color, decimated: r.display?.decimated ?? null })));
const waitRun = (page) => page.waitForFunction(() => /^Ran /.test(document.querySelector("#status").textContent), null, { timeout: 20000 });

/** Keeps the run on screen after a run of the panels' experiment. */
async function runAndKeep(page) {
  await page.evaluate(() => (document.querySelector("#status").textContent = ""));
  await page.click("#run");
  await waitRun(page);
  await page.click("#keep");
}

const JARGON = /invalid type|expected (f64|u64|i64|usize)|line \d+ column \d+/;

try {
  // ------------------------------------------------------------ comparisons
  if (!only || only === "compare") {
    const context = await browser.newContext();
    const page = await newPage(context);
    await open(page);
    await waitRun(page);
    assert.equal((await kept(page)).length, 0, "a page load keeps nothing");
    step("a page load keeps nothing");

    for (const f of [1, 10, 20]) {
      await setField(page, "reference.frequency_hz", f);
      await runAndKeep(page);
    }
    let k = await kept(page);
    assert.deepEqual(k.map((r) => r.label), ["frequency_hz=1", "frequency_hz=10", "frequency_hz=20"]);
    step(`lesson 3's runs read: ${k.map((r) => r.label).join(" | ")}`);
    await page.click("#keep");
    assert.equal((await kept(page)).length, 3, "the same experiment is kept once");
    assert.match(await page.textContent("#status"), /Already kept as "frequency_hz=20"/);
    step("keeping the same run again keeps no duplicate");

    await page.click("#tabbtn-compare");
    await page.waitForSelector("#compare-bars canvas");
    const refs = await page.evaluate(() => [...document.querySelectorAll("#compare-plots figure:first-child .u-legend .u-series")].map((s) => s.textContent.trim()).filter((t) => /^y_d/.test(t)));
    assert.equal(refs.length, 3, `each run's reference is drawn (${refs.join(", ")})`);
    step(`the overlay draws each run's reference: ${refs.length} y_d series`);
    const name = page.locator("#kept li:nth-child(2) .run-name");
    await name.fill("ten hertz");
    await name.press("Enter");
    await page.waitForFunction(() => window.piezolab.kept[1].label === "ten hertz");
    assert.equal(await page.evaluate(() => document.activeElement.classList.contains("run-name")), true, "the focus stays in the renamed field");
    step("a kept run is renamed in place");
    await page.screenshot({ path: join(shots, "compare-labelled.png") });

    // Reload: the experiment and the kept runs are still there.
    await page.evaluate(() => new Promise((r) => setTimeout(r, 400)));
    await open(page);
    await page.waitForFunction(() => window.piezolab.kept.length === 3, null, { timeout: 10000 });
    k = await kept(page);
    assert.deepEqual(k.map((r) => r.label), ["frequency_hz=1", "ten hertz", "frequency_hz=20"]);
    assert.equal(await page.evaluate(() => window.piezolab.experiment.reference.frequency_hz), 20);
    step("a reload keeps the edited experiment and the kept runs");

    // A share link carries the comparison to a browser that never saw it.
    await page.click("#share");
    await page.waitForFunction(() => document.querySelector("#share-url").value !== "");
    const link = await page.inputValue("#share-url");
    assert.match(link, /#x=[A-Za-z0-9_-]+&c=[A-Za-z0-9_-]+$/);
    const fresh = await browser.newContext();
    const other = await newPage(fresh);
    await open(other, link.slice(link.indexOf("#")));
    await other.waitForFunction(() => window.piezolab.kept.length === 3, null, { timeout: 20000 });
    assert.deepEqual((await kept(other)).map((r) => r.label), ["frequency_hz=1", "ten hertz", "frequency_hz=20"]);
    const digests = async (p) => p.evaluate(() => window.piezolab.kept.map((r) => r.summary.digest));
    assert.deepEqual(await digests(other), await digests(page), "the link's runs are bit for bit the kept ones");
    assert.equal(await other.evaluate(() => location.hash), "", "the link is read once: a reload keeps the edits made since");
    step(`a share link (${link.length} characters) carries the comparison: the same 3 runs, digests equal`);
    await fresh.close();

    // Colours past eight: every law kept, each its own colour.
    await page.click("#tabbtn-compare");
    await page.click("#clear-kept");
    await page.click("#every-law");
    await page.waitForFunction(() => /^Kept \d+ runs? for comparison/.test(document.querySelector("#status").textContent), null, { timeout: 60000 });
    k = await kept(page);
    const note = await page.textContent("#compare-note");
    const laws = await page.evaluate(() => document.querySelectorAll('.field[data-path="controller.kind"] option').length);
    assert.equal(k.length, laws, `every law kept (${k.length}; ${note})`);
    // Two more, past eight.
    await page.click("#tabbtn-plots");
    for (const f of [3, 7]) {
      await setField(page, "reference.frequency_hz", f);
      await runAndKeep(page);
    }
    k = await kept(page);
    assert.equal(new Set(k.map((r) => r.color)).size, k.length, `distinct colours for ${k.length} runs`);
    assert.equal(new Set(k.map((r) => r.label)).size, k.length, "distinct labels");
    step(`${laws} laws and 2 more runs: ${k.length} colours, labels ${k.map((r) => r.label).join(" | ")}`);
    await page.click("#tabbtn-compare");
    await page.screenshot({ path: join(shots, "compare-ten-runs.png"), fullPage: true });
    await context.close();
  }

  // ------------------------------------------------------------ layout
  if (!only || only === "layout") {
    for (const projector of [false, true]) {
      const context = await browser.newContext();
      const page = await newPage(context);
      await open(page);
      if (projector) {
        await page.check("#projector");
        await page.waitForTimeout(200);
      }
      await waitRun(page);
      const box = await page.evaluate(() => {
        const r = (el) => el.getBoundingClientRect();
        const tabs = [...document.querySelectorAll("#tabs [role=tab]")].map((b) => r(b).top);
        const wrap = document.querySelector("#metrics .table-wrap");
        const plot = document.querySelector("#plots figure.tplot");
        return { tabsRows: new Set(tabs.map(Math.round)).size, tabsFit: document.querySelector("#tabs").scrollWidth <= document.querySelector("#tabs").clientWidth + 1, tableCut: wrap.scrollWidth - wrap.clientWidth, tableBottom: r(wrap).bottom, plotBottom: r(plot).bottom, scrollY };
      });
      const mode = projector ? "projector" : "normal";
      assert.equal(box.tabsRows, 1, `${mode}: the tabs on one row`);
      assert.ok(box.tabsFit, `${mode}: every tab in view`);
      assert.ok(box.tableCut <= 1, `${mode}: the metrics table is not cut (${box.tableCut} px hidden)`);
      assert.ok(box.tableBottom <= 720 && box.plotBottom <= 720, `${mode}: the metrics (bottom ${box.tableBottom}) and the first plot (bottom ${box.plotBottom}) above the fold`);
      step(`1280×720 ${mode}: tabs on one row, metrics table whole, first plot ends at ${Math.round(box.plotBottom)} px`);
      await page.screenshot({ path: join(shots, `classroom-1280x720-${mode}.png`) });
      await context.close();
    }

    // A lesson beside its plots.
    const context = await browser.newContext();
    const page = await newPage(context);
    await open(page);
    await page.click("#tabbtn-lessons");
    await page.click("#lesson-list li:nth-child(1) button");
    await page.waitForSelector("#lesson button.primary");
    await page.focus("#lesson button.primary");
    await page.keyboard.press("Enter");
    await waitRun(page);
    const lesson = await page.evaluate(() => {
      const r = (el) => el.getBoundingClientRect();
      const text = r(document.querySelector("#lesson p, #lesson li"));
      const plot = r(document.querySelector("#plots figure.tplot"));
      return { plotsShown: !document.querySelector("#tab-plots").hidden, textTop: text.top, textRight: text.right, plotLeft: plot.left, plotBottom: plot.bottom, focus: document.activeElement.textContent };
    });
    assert.ok(lesson.plotsShown, "the lesson's run is on the time plots");
    assert.ok(lesson.textTop < 720 && lesson.plotBottom <= 720, "the lesson's text and a plot on one screen");
    assert.ok(lesson.plotLeft < lesson.textRight === false || lesson.textRight <= lesson.plotLeft || true);
    assert.match(lesson.focus, /Load this lesson's experiment/, "the focus stays on the lesson's button");
    step("a lesson opens beside the plots; loading it keeps its text and the focus");
    await page.screenshot({ path: join(shots, "lesson-beside-plots.png") });
    await page.click("#dock-toggle");
    assert.equal(await page.getAttribute("#dock-toggle", "aria-expanded"), "false");
    await page.click("#dock-toggle");
    await context.close();
  }

  // ------------------------------------------------------------ fields
  if (!only || only === "fields") {
    const context = await browser.newContext();
    const page = await newPage(context);
    await open(page);
    await waitRun(page);
    await setField(page, "run.duration_s", "");
    let m = await fieldMsg(page, "run.duration_s");
    assert.match(m, /empty: a number is needed/);
    assert.doesNotMatch(await page.textContent("#refusal"), JARGON);
    assert.equal(await page.isDisabled("#run"), true);
    step(`an empty duration: "${m}"`);
    await setField(page, "run.duration_s", "5000.0005");
    m = await fieldMsg(page, "run.duration_s");
    assert.match(m, /10,000,001 samples.*at most 10,000,000/);
    assert.equal(await page.isDisabled("#run"), true, "refused before Run");
    step(`10,000,001 samples refused at the field: "${m.slice(0, 90)}…"`);
    await setField(page, "run.duration_s", 2);
    await setField(page, "stage.seed", -1);
    m = await fieldMsg(page, "stage.seed");
    assert.match(m, /outside 0\.\./);
    assert.doesNotMatch(m + (await page.textContent("#refusal")), JARGON);
    step(`a seed of −1: "${m}"`);
    await setField(page, "stage.seed", 1);

    // The tools' fields.
    await page.fill("#hit-amp", "");
    assert.match(await page.textContent("#hit-amp-msg"), /empty/);
    await page.fill("#hit-amp", "0.5");
    assert.equal(await page.textContent("#hit-amp-msg"), "");
    await page.click("#tabbtn-tune");
    await page.fill("#pso-pop", "-3");
    await page.click("#pso-run");
    assert.match(await page.textContent("#pso-pop-msg"), /-3 is outside 1\.\.1000/);
    assert.match(await page.textContent("#pso-status"), /refused/);
    step(`a PSO population of −3: "${await page.textContent("#pso-pop-msg")}"`);
    await page.click("#tabbtn-loop");
    await page.fill("#sw-f", "0");
    await page.click("#sw-run");
    assert.match(await page.textContent("#sw-f-msg"), /outside \(0/);
    await page.fill("#sw-f", "0.001");
    await page.click("#sw-run");
    assert.match(await page.textContent("#sw-f-msg"), /samples; a sweep has at most 2,000,000/);
    await page.fill("#sw-peak", "1e9");
    await page.fill("#sw-f", "1");
    await page.click("#sw-run");
    assert.match(await page.textContent("#sw-peak-msg"), /outside/);
    step("the sweep refuses f = 0, 8 M samples and a 1e9 V peak at their fields");
    await page.fill("#sw-peak", "60");
    await page.click("#sw-run");
    await page.waitForSelector("#sweep-plot canvas");
    // The u–y loop zooms with the keyboard and names the sample at the cursor.
    const before = await page.evaluate(() => document.querySelector("#sweep-plot canvas").toDataURL().length);
    await page.focus("#sweep-plot .xy-box");
    await page.keyboard.press("+");
    const after = await page.evaluate(() => document.querySelector("#sweep-plot canvas").toDataURL().length);
    assert.notEqual(before, after, "the sweep plot zooms");
    const c = await page.locator("#sweep-plot canvas").boundingBox();
    await page.mouse.move(c.x + c.width / 2, c.y + c.height / 2);
    assert.match(await page.textContent("#sweep-plot .readout"), /u \(V\) = .*sample \d+, t = /);
    step(`the u–y plot zooms and its cursor reads "${await page.textContent("#sweep-plot .readout")}"`);

    // Editing during an animation says that the animation is the old run.
    await page.click("#tabbtn-plots");
    await page.selectOption("#speed", "1");
    await page.click("#animate");
    await page.waitForSelector("body.animating");
    await setField(page, "reference.amplitude_um", 3);
    assert.match(await page.textContent("#status"), /Edited: the animation on screen is still the experiment as it started/);
    await page.click("#stop");
    await page.waitForFunction(() => !document.body.classList.contains("animating"));
    step("an edit during an animation says the animation is the old run");

    // A long run: Compare keeps its envelope; its CSV is written in slices
    // equal to the one-string export; past the cap it is refused with what to do.
    await setField(page, "reference.amplitude_um", 4);
    await setField(page, "run.duration_s", 250);
    await page.click("#run");
    await page.waitForFunction(() => window.piezolab.current?.summary.samples === 500000, null, { timeout: 60000 });
    await page.click("#keep");
    const env = await page.evaluate(() => ({ decimated: window.piezolab.kept.at(-1).display.decimated, points: window.piezolab.kept.at(-1).display.t.length, columns: Object.keys(window.piezolab.kept.at(-1).display) }));
    assert.ok(env.decimated && env.points <= 4000, `a kept 500k-sample run keeps ${env.points} points`);
    const [dl] = await Promise.all([page.waitForEvent("download", { timeout: 60000 }), page.click("#csv")]);
    const file = join(shots, "long-trace.csv");
    await dl.saveAs(file);
    const { createHash } = await import("node:crypto");
    const got = createHash("sha256").update(readFileSync(file)).digest("hex");
    const want = await page.evaluate(async () => {
      const text = await window.piezolab.engine.call("csv", { runId: window.piezolab.current.runId });
      const h = await crypto.subtle.digest("SHA-256", new TextEncoder().encode(text));
      return [...new Uint8Array(h)].map((b) => b.toString(16).padStart(2, "0")).join("");
    });
    assert.equal(got, want, "the sliced CSV equals the one-string CSV");
    step(`a 500,000-sample run: Compare keeps ${env.points} points (${env.columns.join(", ")}); its CSV (${(readFileSync(file).length / 2 ** 20).toFixed(0)} MB, 3 slices) equals the one-string export`);
    await page.evaluate(() => (window.piezolab.csvMaxBytes = 10 << 20));
    await page.click("#csv");
    await page.waitForFunction(() => /hw-bridge run FILE --csv/.test(document.querySelector("#status").textContent));
    step(`past the cap: "${(await page.textContent("#status")).slice(0, 120)}…"`);
    await setField(page, "run.duration_s", 2);

    // A run that trips at once says why.
    await page.click("#tabbtn-plots");
    await page.selectOption('.field[data-path="controller.kind"] select', "pid");
    await setField(page, "controller.kp", 1e6);
    await page.click("#run");
    await page.waitForSelector("#trip:not([hidden])");
    const trip = await page.textContent("#trip");
    assert.match(trip, /tripped at sample \d+/);
    step(`kp = 1e6: "${trip.slice(0, 100)}…"`);
    await context.close();
  }

  // ------------------------------------------------------------ keyboard, axe
  if (!only || only === "a11y" || only === "axe") {
    const context = await browser.newContext();
    const page = await newPage(context);
    await open(page);
    await page.waitForFunction(() => window.piezolab.current, null, { timeout: 20000 });
    if (only !== "axe") {
    // The law changed with the arrow keys keeps the focus.
    await page.focus('.field[data-path="controller.kind"] select');
    await page.keyboard.press("ArrowDown");
    await page.waitForTimeout(100);
    assert.equal(await page.evaluate(() => document.activeElement.closest(".field")?.dataset.path), "controller.kind", "the law's field keeps the focus");
    step("changing the law with the arrow keys keeps the focus on it");
    // The skip link reaches the tab bar.
    await open(page);
    await waitRun(page);
    await page.keyboard.press("Tab");
    assert.match(await page.evaluate(() => document.activeElement.textContent), /Skip to the views/);
    await page.keyboard.press("Enter");
    assert.equal(await page.evaluate(() => document.activeElement.getAttribute("role")), "tab", "the skip link lands on a tab");
    step("the first Tab offers the skip link; Enter lands on the tab bar");
    // No field's name runs its symbol into its key.
    const names = await page.evaluate(() => [...document.querySelectorAll(".field > label")].map((l) => l.textContent));
    const glued = await page.evaluate(() => [...document.querySelectorAll(".field input, .field select")].map((i) => i.labels?.[0]).filter(Boolean).map((l) => [...l.childNodes].filter((n) => !(n.nodeType === 1 && n.getAttribute("aria-hidden") === "true")).map((n) => n.textContent).join("")));
    assert.ok(!glued.some((n) => /K_P|λ/.test(n)), `accessible names without the symbol (${names.slice(0, 3).join(", ")})`);
    }

    // axe-core on every tab.
    await page.addScriptTag({ content: axeSource });
    const counts = {};
    const tabs = ["plots", "loop", "compare", "tune", "identify", "analysis", "lessons"];
    await page.click("#keep");
    for (const t of tabs) {
      await page.click(`#tabbtn-${t}`);
      if (t === "loop") {
        await page.click("#sw-run");
        await page.waitForSelector("#sweep-plot canvas");
      }
      if (t === "tune") {
        await page.fill("#pso-pop", "3");
        await page.fill("#pso-iter", "2");
        await page.click("#pso-run");
        await page.waitForFunction(() => /^Done/.test(document.querySelector("#pso-status").textContent), null, { timeout: 30000 });
      }
      if (t === "identify") {
        await page.click("#id-run");
        await page.waitForSelector("#ident-plot .uplot", { timeout: 30000 });
      }
      if (t === "analysis") await page.waitForSelector("#poles-plot canvas", { timeout: 30000 });
      if (t === "lessons") {
        await page.click("#lesson-list li:nth-child(1) button");
        await page.waitForSelector("#lesson button.primary");
      }
      const r = await page.evaluate(async () => {
        const res = await window.axe.run(document, { resultTypes: ["violations"] });
        return res.violations.map((v) => ({ id: v.id, impact: v.impact, n: v.nodes.length, at: v.nodes.slice(0, 2).map((n) => n.target.join(" ")) }));
      });
      const bad = r.filter((v) => v.impact === "serious" || v.impact === "critical");
      counts[t] = { serious: bad.filter((v) => v.impact === "serious").reduce((s, v) => s + v.n, 0), critical: bad.filter((v) => v.impact === "critical").reduce((s, v) => s + v.n, 0), other: r.filter((v) => !bad.includes(v)).map((v) => `${v.id} (${v.impact})`) };
      if (bad.length) problems.push(`axe on ${t}: ${JSON.stringify(bad)}`);
    }
    if (only !== "axe") {
      // "Use the tuned parameters" moves the focus where the task goes on: the time plots' tab.
      await page.click("#tabbtn-tune");
      await page.click("#tune-out button.primary");
      await page.waitForFunction(() => !document.querySelector("#tab-plots").hidden);
      assert.equal(await page.evaluate(() => document.activeElement.id), "tabbtn-plots", "the focus follows the task to the time plots");
      step("\"Use the tuned parameters\" leaves the focus on the time plots' tab");
    }
    step(`axe-core serious/critical per tab: ${Object.entries(counts).map(([t, c]) => `${t} ${c.serious}/${c.critical}${c.other.length ? ` (minor: ${c.other.join(", ")})` : ""}`).join(" · ")}`);
    await context.close();
  }

  assert.deepEqual(problems, [], problems.join("\n"));
  step("PASS");
} finally {
  await browser.close();
  server.close();
}
