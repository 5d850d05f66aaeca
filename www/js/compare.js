// Compare: runs kept side by side (overlay, RMSTE bars, metrics table), the
// teacher's scenario and every law on the panels' experiment. A kept run is
// labelled by what differs from the other kept runs (comparison.js), can be
// renamed, is kept once, and keeps only a display copy of its columns; the
// kept runs survive a reload (store.js).

import { barChart, figuresTable } from "./plots.js";
import { el } from "./form.js";
import { alignTables, diffLabels, displayCopy, freeColor, referenceGroups, runKey, runLabels } from "./comparison.js";
import { changed, defaultsOf } from "./panels.js";
import { labelOf, metricsTable } from "./runs.js";
import { saveKept } from "./store.js";
import { $, app, clone, law, status } from "./state.js";

let saveTimer = null;
/** Saves the kept runs a moment after the last change (a burst of keeps is one write). */
function persist() {
  clearTimeout(saveTimer);
  saveTimer = setTimeout(() => {
    saveKept(app.kept.map(({ id, exp, summary, ms, stage, name, color, visible, display }) => ({ id, exp, summary, ms, stage, name, color, visible, display }))).then((ok) => {
      if (!ok) $("#compare-note").textContent = "The browser refused to store the kept runs: they last until a reload.";
    });
  }, 200);
}

/** Gives every kept run its label from what differs between them (or its name). */
function relabel() {
  const labels = runLabels(app.kept, law, (r) => (r.exp ? labelOf(r.exp) : r.summary.controller));
  app.kept.forEach((r, i) => {
    r.label = labels[i];
    r.short = labels[i];
  });
}

/**
 * Keeps a run (the one on screen by default) for comparison, unless the
 * same experiment is kept already: its summary and a display copy of its
 * position, reference and error (not every column: a kept run of millions
 * of samples costs a few thousand points). `quiet`: no status line.
 */
export function keep(r = app.current, { quiet = false, name } = {}) {
  if (!r) return null;
  const key = runKey(r);
  const twin = app.kept.find((k) => runKey(k) === key);
  if (twin) {
    if (!quiet) status(`Already kept as "${twin.label}": the same experiment gives the same run`, "warning");
    return twin;
  }
  app.keptSeq += 1;
  const color = freeColor(app.kept.map((k) => k.color));
  const display = r.cols ? displayCopy(r.cols, r.summary.samples) : null;
  const k = { id: app.keptSeq, exp: r.exp ? clone(r.exp) : null, summary: r.summary, ms: r.ms, stage: r.stage, name, color, visible: true, display };
  app.kept.push(k);
  relabel();
  persist();
  renderCompare();
  if (!quiet) status(`Kept "${k.label}" for comparison (${app.kept.length} kept)`);
  return k;
}

/** Takes back runs saved by an earlier visit (store.js), as they were kept. */
export function restoreKept(saved) {
  for (const k of saved) {
    if (!k?.summary) continue;
    app.keptSeq = Math.max(app.keptSeq, k.id ?? 0) + 1;
    app.kept.push({ ...k, id: app.keptSeq });
  }
  relabel();
  renderCompare();
}

/** Forgets every kept run. */
export function clearKept() {
  app.kept.length = 0;
  persist();
  renderCompare();
}

function keptItem(r, i) {
  const c = el("input", { type: "checkbox", "aria-label": `show ${r.label}` });
  c.checked = r.visible;
  c.addEventListener("change", () => {
    r.visible = c.checked;
    persist();
    renderCompare();
  });
  const name = el("input", { type: "text", class: "run-name", value: r.label, "aria-label": `name of kept run ${i + 1}`, title: "rename this run (empty: the automatic name)" });
  // A rename updates the names in place: rebuilding the list would take
  // the focus from where the user tabbed to.
  name.addEventListener("change", () => {
    r.name = name.value.trim() || undefined;
    relabel();
    persist();
    document.querySelectorAll("#kept .run-name").forEach((x, j) => {
      if (x !== document.activeElement || j === i) x.value = app.kept[j]?.label ?? x.value;
    });
    renderViews();
  });
  const load = () => {
    app.exp = clone(r.exp);
    changed({ rerender: true });
    status(`Loaded the experiment of "${r.label}" into the panels`);
  };
  const remove = () => {
    app.kept.splice(i, 1);
    relabel();
    persist();
    renderCompare();
    ($(`#kept li:nth-child(${Math.min(i + 1, app.kept.length)}) button`) ?? $("#tabbtn-compare")).focus();
  };
  return el(
    "li",
    {},
    c,
    el("span", { class: "swatch", style: `background:${r.color}`, "aria-hidden": "true" }),
    name,
    r.stage ? el("span", { class: "badge", title: `run #${r.stage.run} on the stage ${r.stage.backend}`, text: "stage run" }) : null,
    r.display?.decimated ? el("span", { class: "hint", title: "a long run: Compare draws its min/max envelope", text: "envelope" }) : null,
    el("button", {
      type: "button",
      class: "small",
      text: "Load",
      "aria-label": `load the experiment of ${r.label}`,
      title: r.exp ? "load its experiment into the panels" : "another client queued this run: its experiment is not in this page",
      disabled: !r.exp,
      onclick: load,
    }),
    el("button", { type: "button", class: "small", text: "Remove", "aria-label": `remove ${r.label}`, onclick: remove }),
  );
}

/**
 * The overlay's panels and data: the position of every visible run, the
 * reference once when every run has the same one, else each run's own
 * (dashed, in its colour), and the errors.
 */
function overlay(traced) {
  const groups = referenceGroups(traced);
  const oneRef = groups.length === 1;
  // Each reference is named by what differs between the references alone.
  const refNames = oneRef ? ["y_d"] : diffLabels(groups.map((g) => ({ exp: { reference: traced[g[0]].exp?.reference, run: traced[g[0]].exp?.run } })), law, () => "", 2);
  const refs = groups.map((g, j) => ({
    label: oneRef ? "y_d" : `y_d (${refNames[j] || traced[g[0]].label}${g.length > 1 ? `: ${g.length} runs` : ""})`,
    color: oneRef ? "#444" : traced[g[0]].color,
    dash: [6, 4],
    spanGaps: true,
  }));
  const each = traced.map((r) => ({ label: r.label, color: r.color, spanGaps: true }));
  const tables = [...groups.map((g) => ({ t: traced[g[0]].display.t, cols: [traced[g[0]].display.y_d] })), ...traced.map((r) => ({ t: r.display.t, cols: [r.display.y, r.display.e] }))];
  const { t, cols } = alignTables(tables);
  const ny = groups.length;
  const ys = traced.map((_, i) => cols[ny + 2 * i]);
  const es = traced.map((_, i) => cols[ny + 2 * i + 1]);
  return {
    panels: [
      { id: "y", title: `Position y of each kept run, and ${oneRef ? "the reference y_d" : "each run's reference y_d"} (µm)`, unit: "µm", series: [...refs, ...each] },
      { id: "e", title: "Tracking error e of each kept run (µm)", unit: "µm", series: each },
    ],
    data: { t, y: [...cols.slice(0, ny), ...ys], e: es },
  };
}

/** Redraws the Compare tab. */
export function renderCompare() {
  $("#kept").replaceChildren(...app.kept.map(keptItem));
  $("#compare-empty").hidden = app.kept.length > 0;
  renderViews();
}

/** Redraws the overlay, the bars and the table of the visible kept runs. */
function renderViews() {
  const vis = app.kept.filter((r) => r.visible);
  $("#compare-table").replaceChildren(vis.length ? metricsTable(vis, "Metrics of the kept runs") : "");
  if (!vis.length || $("#tab-compare").hidden) return;
  // A stage run too long to keep whole in the page is in the bars and the table only.
  const traced = vis.filter((r) => r.display);
  if (traced.length) {
    const { panels, data } = overlay(traced);
    app.compareOverlay.set(panels, data);
  } else {
    app.compareOverlay.set([], { t: new Float64Array(0) });
  }
  const bars = vis.map((r) => ({ label: r.short, value: r.summary.metrics.rmste_ss_um, color: r.color }));
  barChart($("#compare-bars"), { yLabel: "RMSTE (2.95), steady state (µm)", bars });
  $("#compare-bars").append(figuresTable("The bars as a table", ["run", "RMSTE steady state (µm)"], bars.map((b) => [b.label, b.value])));
}

/** Runs each law on a copy of `base` at its defaults and keeps it; the refusals in the note. */
async function keepEach(base, kinds) {
  const msgs = [];
  let n = 0;
  for (const kind of kinds) {
    const e = clone(base);
    e.controller = defaultsOf(kind);
    try {
      const r = await app.engine.call("run", { text: JSON.stringify(e) });
      keep({ ...r, exp: e }, { quiet: true });
      n += 1;
    } catch (err) {
      msgs.push(`${kind}: ${err.message}`);
    }
  }
  status(`Kept ${n} run${n === 1 ? "" : "s"} for comparison (${app.kept.length} kept)`);
  return msgs;
}

/** Runs experiments (a share link's comparison) and keeps them under their names; the refusals in the note. */
export async function keepExperiments(list) {
  const msgs = [];
  for (const { exp, name } of list) {
    try {
      const r = await app.engine.call("run", { text: JSON.stringify(exp) });
      keep({ ...r, exp }, { quiet: true, name });
    } catch (err) {
      msgs.push(`${name ?? exp?.controller?.kind}: ${err.message}`);
    }
  }
  $("#compare-note").textContent = msgs.join(" · ");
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
