// Compare: runs kept side by side (overlay, RMSTE bars, metrics table), the
// teacher's scenario and every law on the panels' experiment.

import { COLORS, barChart } from "./plots.js";
import { el } from "./form.js";
import { timeOf } from "./measures.js";
import { changed, defaultsOf } from "./panels.js";
import { labelOf, metricsTable } from "./runs.js";
import { $, app, clone, status } from "./state.js";

/** Keeps a run (the one on screen by default) for comparison. */
export function keep(r = app.current) {
  if (!r) return;
  const color = COLORS[app.keptSeq % COLORS.length];
  app.keptSeq += 1;
  const n = app.keptSeq;
  app.kept.push({ ...r, color, visible: true, label: `${r.label} #${n}`, short: `${r.short ?? r.exp.controller.kind} #${n}` });
  renderCompare();
  status(`Kept ${r.label} for comparison (${app.kept.length} kept)`);
}

function keptItem(r, i) {
  const c = el("input", { type: "checkbox" });
  c.checked = r.visible;
  c.addEventListener("change", () => {
    r.visible = c.checked;
    renderCompare();
  });
  const load = () => {
    app.exp = clone(r.exp);
    changed({ rerender: true });
  };
  const remove = () => {
    app.kept.splice(i, 1);
    renderCompare();
  };
  return el(
    "li",
    {},
    el("span", { class: "swatch", style: `background:${r.color}` }),
    el("label", {}, c, ` ${r.label}`),
    r.stage ? el("span", { class: "badge", title: `run #${r.stage.run} on the stage ${r.stage.backend}`, text: "stage run" }) : null,
    el("button", {
      type: "button",
      class: "small",
      text: "Load",
      title: r.exp ? "load its experiment into the panels" : "another client queued this run: its experiment is not in this page",
      disabled: !r.exp,
      onclick: load,
    }),
    el("button", { type: "button", class: "small", text: "Remove", onclick: remove }),
  );
}

/** Redraws the Compare tab. */
export function renderCompare() {
  const kept = app.kept;
  $("#kept").replaceChildren(...kept.map(keptItem));
  $("#compare-empty").hidden = kept.length > 0;
  const vis = kept.filter((r) => r.visible);
  if (!vis.length || $("#tab-compare").hidden) {
    $("#compare-table").replaceChildren(vis.length ? metricsTable(vis) : "");
    return;
  }
  // Overlay: align every run on the longest time axis (same Ts assumed; shorter runs end early).
  // A stage run too long to keep whole in the page is in the bars and the table only.
  const traced = vis.filter((r) => r.cols);
  const n = Math.max(0, ...traced.map((r) => r.summary.samples));
  const pad = (a) => (a.length === n ? a : Array.from({ length: n }, (_, k) => (k < a.length ? a[k] : null)));
  if (traced.length) {
    const each = traced.map((r) => ({ label: r.label, color: r.color }));
    app.compareOverlay.set(
      [
        { id: "y", title: "Position y of each kept run, and y_d (µm)", unit: "µm", series: [{ label: "y_d", color: "#444", dash: [6, 4] }, ...each] },
        { id: "e", title: "Tracking error e of each kept run (µm)", unit: "µm", series: each },
      ],
      { t: timeOf(n, traced[0].cols.ts), y: [pad(traced[0].cols.y_d), ...traced.map((r) => pad(r.cols.y))], e: traced.map((r) => pad(r.cols.e)) },
    );
  }
  barChart($("#compare-bars"), { yLabel: "RMSTE (2.95), steady state (µm)", bars: vis.map((r) => ({ label: r.short, value: r.summary.metrics.rmste_ss_um, color: r.color })) });
  $("#compare-table").replaceChildren(metricsTable(vis));
}

/** Runs each law on a copy of `base` at its defaults and keeps it; the refusals in the note. */
async function keepEach(base, kinds) {
  const msgs = [];
  for (const kind of kinds) {
    const e = clone(base);
    e.controller = defaultsOf(kind);
    try {
      const r = await app.engine.call("run", { text: JSON.stringify(e) });
      keep({ ...r, exp: e, label: labelOf(e), t: timeOf(r.summary.samples, r.cols.ts) });
    } catch (err) {
      msgs.push(`${kind}: ${err.message}`);
    }
  }
  return msgs;
}

/** The teacher's scenario: PID against PPF-DSMC on the standard sine, kept side by side. */
export async function teacherScenario() {
  const msgs = await keepEach(JSON.parse(app.core.defaultExperiment()), ["pid", "ppf-dsmc"]);
  $("#compare-note").textContent = msgs.join(" · ");
}

/** Every law at its defaults on the panels' stage and reference, kept (Fig. 5.1). */
export async function everyLaw() {
  const msgs = await keepEach(app.exp, app.laws.map((l) => l.kind));
  $("#compare-note").textContent = msgs.join(" · ");
}
