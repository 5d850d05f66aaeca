// The piezolab lab: boots the core, fills the shared state (state.js) and
// wires the page. The sections: panels.js (fields from core's specs,
// validation), runs.js (instant and animated runs, their plots and
// metrics), compare.js (with comparison.js, what it computes, and store.js,
// what survives a reload), tuning.js (PSO), sweep.js, identify.js,
// analysis.js, lesson-view.js, files.js (open, save, share, export),
// toolfields.js (the tools' checked fields), tabs.js; stage.js is the
// "Connect to a stage" panel.

import { loadCore, Engine } from "./engine.js";
import { TimePlots } from "./plots.js";
import { decodeCompare, decodeShare } from "./share.js";
import { setupStage } from "./stage.js";
import { $, app, clone, status } from "./state.js";
import { changed, showFile } from "./panels.js";
import { animate, finishAnim, hit, runNow, showRun, togglePause } from "./runs.js";
import { clearKept, everyLaw, keep, keepExperiments, renderCompare, restoreKept, teacherScenario } from "./compare.js";
import { cancelTune, tune, tuneOnStage } from "./tuning.js";
import { sweep } from "./sweep.js";
import { identify, identifyCsv } from "./identify.js";
import { analyze } from "./analysis.js";
import { setupLessons } from "./lesson-view.js";
import { applyFileText, exportCsv, openFile, saveAs, share } from "./files.js";
import { bindToolFields } from "./toolfields.js";
import { forgetExperiment, loadExperiment, loadKept } from "./store.js";
import { setupLayout, setupTabs } from "./tabs.js";

/** A panic in the core (the page's copy or the worker's): on the console and the status line. */
function panicked(line) {
  console.error(line);
  status(line, "error");
}

const t0Core = performance.now();
const core = await loadCore(panicked);
const coreMs = performance.now() - t0Core;

app.core = core;
app.engine = new Engine({ onPanic: panicked });
app.laws = core.laws();
app.choices = core.choices();
app.fieldSpecs = core.fieldSpecs();
app.signals = core.signalSpecs();
app.metricSpecs = core.metricSpecs();
app.analysisSpecs = core.analysisSpecs();
app.exp = JSON.parse(core.defaultExperiment());
app.plots = new TimePlots($("#plots"));
app.compareOverlay = new TimePlots($("#compare-plots"), { syncKey: "compare" });
window.piezolab = {
  coreMs,
  version: core.version(),
  get experiment() {
    return clone(app.exp);
  },
  get current() {
    return app.current;
  },
  kept: app.kept,
  engine: app.engine,
  teacherScenario,
  /** The largest trace CSV the page writes (a test lowers it to see the refusal). */
  set csvMaxBytes(v) {
    app.csvMaxBytes = v;
  },
};

// ---------------------------------------------------------------- keyboard

function setupKeys() {
  addEventListener("keydown", (ev) => {
    if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
    if (ev.target.closest?.("input, textarea, select, [contenteditable]")) return;
    const k = ev.key.toLowerCase();
    if (k === "r") runNow();
    else if (k === "a") animate();
    else if (k === " " || k === "p") {
      if (!app.anim) return;
      togglePause();
    } else if (k === "h") hit();
    else if (k === "k") keep();
    else if (k === "?") $("#help").showModal();
    else return;
    ev.preventDefault();
  });
}

// ---------------------------------------------------------------- boot

function wire() {
  const on = (sel, ev, f) => $(sel).addEventListener(ev, f);
  const onFile = (sel, f) =>
    on(sel, "change", (ev) => {
      const file = ev.target.files?.[0];
      if (file) f(file);
      ev.target.value = "";
    });
  on("#run", "click", runNow);
  on("#animate", "click", animate);
  on("#pause", "click", togglePause);
  on("#stop", "click", () => app.anim && finishAnim(app.anim));
  on("#hit", "click", hit);
  on("#keep", "click", () => keep());
  on("#csv", "click", exportCsv);
  onFile("#open", openFile);
  on("#save-toml", "click", () => saveAs("toml"));
  on("#save-json", "click", () => saveAs("json"));
  on("#share", "click", share);
  on("#apply-file", "click", applyFileText);
  // The file box is filled when it opens (TOML is the full module's).
  $("#file-text").closest("details").addEventListener("toggle", (ev) => ev.target.open && showFile());
  on("#projector", "change", (ev) => {
    document.body.classList.toggle("projector", ev.target.checked);
    localStorage.setItem("piezolab.projector", ev.target.checked ? "1" : "");
    if (app.current) showRun(app.current, app.current.exp);
    renderCompare();
  });
  on("#help-btn", "click", () => $("#help").showModal());
  on("#teacher", "click", teacherScenario);
  on("#every-law", "click", everyLaw);
  on("#sw-run", "click", () => sweep(false));
  on("#sw-models", "click", () => sweep(true));
  on("#clear-kept", "click", clearKept);
  on("#reset-exp", "click", () => {
    forgetExperiment();
    app.exp = JSON.parse(core.defaultExperiment());
    changed({ rerender: true });
    status("The panels hold the default experiment again");
  });
  on("#reset-zoom", "click", () => app.plots.resetZoom());
  on("#pso-run", "click", tune);
  on("#pso-stage", "click", tuneOnStage);
  on("#pso-cancel", "click", cancelTune);
  on("#id-run", "click", identify);
  on("#an-run", "click", analyze);
  onFile("#id-csv", identifyCsv);
  setupTabs();
  setupLayout();
  setupKeys();
  bindToolFields();
}

async function boot() {
  if (localStorage.getItem("piezolab.projector")) {
    document.body.classList.add("projector");
    $("#projector").checked = true;
  }
  wire();
  app.stage = setupStage();

  // The experiment: a share link's, else the one this browser left on the
  // panels (store.js), else core's default.
  let shareProblem = null;
  let shared = null;
  let comparison = null;
  try {
    shared = await decodeShare(location.hash);
    if (shared) app.exp = JSON.parse(core.toJson(shared));
    const c = await decodeCompare(location.hash);
    if (c) comparison = JSON.parse(c);
  } catch (e) {
    shareProblem = `The share link could not be read: ${e.message}`;
    status(shareProblem, "error");
  }
  // Read once: the link's experiment and comparison are now this browser's
  // (saved as they change), so a reload keeps the edits made since.
  if (location.hash) history.replaceState(history.state, "", `${location.pathname}${location.search}`);
  if (!shared) {
    const saved = loadExperiment();
    try {
      if (saved) app.exp = JSON.parse(core.toJson(saved));
    } catch {
      // An experiment this version no longer reads: the default, said below.
      shareProblem = "The experiment saved by an earlier visit could not be read: the panels hold the default one";
    }
  }
  changed({ rerender: true });
  $("#version").textContent = `core ${core.version()}`;
  document.body.dataset.ready = "1";
  window.piezolab.readyMs = performance.now();
  await runNow();
  // The kept runs: a share link's comparison (run again here), else the
  // ones this browser kept. Nothing is kept that nobody asked for.
  if (comparison) await keepExperiments(comparison);
  else restoreKept(await loadKept());
  setupLessons();
  // A refused share link stays said after the first run's status.
  if (shareProblem) status(shareProblem, "error");
  document.body.dataset.booted = "1";
}

boot();
