// Tuning: PSO (Sec. 4.4.3) of the panels' controller in the worker, or on
// the connected stage (every particle a real run there).

import { el } from "./form.js";
import { fmt, linePlot } from "./plots.js";
import { changed } from "./panels.js";
import { runNow } from "./runs.js";
import { showTab } from "./tabs.js";
import { readInputs } from "./toolfields.js";
import { $, app } from "./state.js";

/** This section's own state: the tuning running in the worker, and the one this page queued on the stage ({hist, objective, run}). */
const tuning = { job: null, onStage: null };

/** The swarm's settings from the Tune fields, or null when one is refused (said at its field). */
function options() {
  const v = readInputs(["#pso-pop", "#pso-iter", "#pso-seed"]);
  if (!v) {
    $("#pso-status").textContent = "The tuning is refused: see the message at its field.";
    return null;
  }
  return { population: v["#pso-pop"], iterations: v["#pso-iter"], objective: $("#pso-obj").value, seed: v["#pso-seed"] };
}

const bestText = (best) => Object.entries(best).map(([k, v]) => `${k} = ${fmt(v, 5)}`).join(", ");

/** "[name] ∈ (lo, hi]" of the ranges the swarm searches. */
const rangesText = (ranges) => ranges.map((r) => `${r.name} ∈ ${r.min.type === "open" ? "(" : "["}${r.min.value}, ${r.max.value}${r.max.type === "open" ? ")" : "]"}`).join(", ");

const costPlot = (hist, objective, label) => linePlot($("#pso-plot"), { xLabel: "iteration", yLabel: `best ${objective}`, series: [{ label, points: true }] }, [hist.map((_, i) => i), hist]);

/** Queues the swarm on the connected stage. */
export async function tuneOnStage() {
  if (!app.valid) return $("#tune-out").replaceChildren(el("p", { class: "error", text: "The experiment is refused: fix it first." }));
  const opts = options();
  if (!opts) return;
  tuning.onStage = { hist: [], objective: opts.objective };
  $("#pso-progress").value = 0;
  $("#tune-out").replaceChildren();
  $("#pso-status").textContent = "Queued on the stage…";
  try {
    const id = await app.stage.tune(JSON.stringify(app.exp), opts);
    tuning.onStage.run = id;
    $("#pso-status").textContent = `Tuning #${id} queued on the stage: every particle is a real run there.`;
  } catch (err) {
    tuning.onStage = null;
    $("#pso-status").textContent = err.message;
  }
}

const ours = (m) => tuning.onStage && (tuning.onStage.run == null || tuning.onStage.run === m.run);

/** The stage's tuneProgress message. */
export function stageTuneProgress(m) {
  if (!ours(m)) return;
  const t = tuning.onStage;
  t.hist.push(m.best_cost);
  $("#pso-progress").value = m.iteration / Math.max(1, m.iterations);
  $("#pso-status").textContent = `On the stage: iteration ${m.iteration} of ${m.iterations} · ${m.evaluations} particle runs · best ${t.objective} ${fmt(m.best_cost)}`;
  costPlot(t.hist, t.objective, "global best cost on the stage (Fig. 4.7)");
}

/** The stage's tuneResult message. */
export function stageTuneResult(m) {
  if (!ours(m)) return;
  const r = m.result;
  tuning.onStage = null;
  $("#pso-progress").value = 1;
  $("#pso-status").textContent = `${r.stopped ? "Stopped" : "Done"} on the stage after ${r.evaluations} particle runs: best ${r.objective} ${fmt(r.best_cost)} with ${bestText(r.best)}`;
  const use = (ev) => {
    const button = ev.currentTarget;
    app.exp = r.file;
    changed({ rerender: true });
    button.focus();
  };
  $("#tune-out").replaceChildren(el("button", { type: "button", class: "primary", text: "Use the tuned parameters", onclick: use }));
}

/** Runs the swarm in the worker, with progress and a convergence plot. */
export async function tune() {
  const box = $("#tune-out");
  if (!app.valid) return box.replaceChildren(el("p", { class: "error", text: "The experiment is refused: fix it first." }));
  const opts = options();
  if (!opts) return;
  const hist = [];
  const bar = $("#pso-progress");
  bar.value = 0;
  box.replaceChildren();
  $("#pso-cancel").disabled = false;
  $("#pso-run").disabled = true;
  const plot = () => costPlot(hist, opts.objective, "global best cost (Fig. 4.7)");
  const t0 = performance.now();
  // Iterations can arrive far faster than frames: the page draws the last
  // one once a frame, so the main thread (and the Cancel button) stays free.
  let latest = null;
  let frame = 0;
  const draw = () => {
    frame = 0;
    const p = latest;
    if (!p || !tuning.job) return;
    bar.value = p.iteration / Math.max(1, p.iterations);
    $("#pso-status").textContent = `Iteration ${p.iteration} of ${p.iterations} · ${p.evaluations} closed-loop runs · best ${opts.objective} ${fmt(p.best_cost)}`;
    plot();
  };
  const job = app.engine.call("tune", { text: JSON.stringify(app.exp), options: opts }, (p) => {
    if (p.iteration === null) {
      $("#pso-ranges").textContent = `Searching ${rangesText(p.ranges)}`;
      return;
    }
    hist.push(p.best_cost);
    latest = p;
    if (!frame) frame = requestAnimationFrame(draw);
  });
  tuning.job = job;
  try {
    const r = await job;
    const secs = (performance.now() - t0) / 1000;
    hist.length = 0;
    hist.push(...r.pso.history);
    plot();
    bar.value = r.pso.stopped ? bar.value : 1;
    $("#pso-status").textContent = `${r.pso.stopped ? "Cancelled" : "Done"} after ${r.pso.evaluations} runs in ${fmt(secs, 3)} s: best ${r.objective} ${fmt(r.best_cost)} with ${bestText(r.best)}`;
    // The task goes on at the time plots: the focus moves to their tab.
    const use = () => {
      app.exp = JSON.parse(r.file);
      changed({ rerender: true });
      runNow();
      showTab("plots");
      $("#tabbtn-plots").focus();
    };
    box.replaceChildren(el("button", { type: "button", class: "primary", text: "Use the tuned parameters and run", onclick: use }));
  } catch (err) {
    $("#pso-status").textContent = err.message;
  } finally {
    if (frame) cancelAnimationFrame(frame);
    $("#pso-cancel").disabled = true;
    $("#pso-run").disabled = false;
    tuning.job = null;
  }
}

/** Cancels the tuning running in the worker, at its next iteration. */
export function cancelTune() {
  if (tuning.job) app.engine.cancel(tuning.job.id);
}
