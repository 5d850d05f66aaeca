// The piezolab lab: panels built from core's registry, runs in a worker,
// linked plots, compare, tuning, identification, analysis, lessons.

import { loadCore, Engine } from "./engine.js";
import { TimePlots, Decimator, DECIMATE_BUCKETS, xyPlot, barChart, linePlot, COLORS, fmt } from "./plots.js";
import { el, field, showMessage, getPath, setPath, normPath, rangeText } from "./form.js";
import { lessonList, loadLesson, markdown } from "./lessons.js";
import { download, encodeShare, decodeShare, parseReferenceCsv } from "./share.js";
import { setupStage } from "./stage.js";

const $ = (s) => document.querySelector(s);
const t0Core = performance.now();
const core = await loadCore();
const coreMs = performance.now() - t0Core;
const engine = new Engine();
const LAWS = core.laws();
const CHOICES = core.choices();
const clone = (o) => JSON.parse(JSON.stringify(o));
let exp = JSON.parse(core.defaultExperiment());
const fields = new Map(); // normalised path → field element
let valid = null; // core.validate's answer for exp, or null when refused
let current = null; // the run on screen
let anim = null; // the animated run, if any
const kept = []; // runs kept for comparison
let keptSeq = 0;
const plots = new TimePlots($("#plots"));
window.piezolab = { coreMs, version: core.version(), get experiment() { return clone(exp); }, get current() { return current; }, kept, engine };

// ---------------------------------------------------------------- status

function status(text, kind = "info") {
  const s = $("#status");
  s.textContent = text;
  s.dataset.kind = kind;
}

const law = (kind) => LAWS.find((l) => l.kind === kind);

// ---------------------------------------------------------------- panels

function reg(f) {
  fields.set(f.dataset.path, f);
  return f;
}

function onSet(path, rerender = false) {
  return (v) => {
    setPath(exp, path, v);
    // A controller parameter changed while this page drives a run on the
    // stage goes to that run too, live (validated there by the law's
    // ParamSpec; the stage panel says how it was taken).
    const key = path.startsWith("controller.") ? path.slice("controller.".length) : null;
    if (key && !key.includes(".") && typeof v === "number" && stage?.drivingLive()) stage.setParam(key, v);
    changed({ rerender });
  };
}

/** Number fields for a parameter table whose keys come from core's defaults. */
function tableFields(base, defaults, current) {
  const out = [];
  for (const [k, d] of Object.entries(defaults ?? {})) {
    const path = `${base}.${k}`;
    const v = current?.[k];
    const isNum = typeof d === "number";
    out.push(
      reg(
        field({
          path,
          label: k,
          type: isNum ? "number" : typeof d === "boolean" ? "bool" : "json",
          value: v,
          placeholder: isNum ? String(d) : JSON.stringify(d),
          optional: true,
          hint: isNum ? `default ${d}` : undefined,
          onChange: onSet(path),
        }),
      ),
    );
  }
  return out;
}

function renderStage() {
  const s = exp.stage;
  const box = $("#stage-fields");
  box.replaceChildren(
    reg(field({ path: "stage.preset", label: "Preset", type: "select", value: s.preset ?? "ps1h80", options: CHOICES.presets, hint: "ps1h80: the thesis's PS1H80 set-up (Sec. 2.3.1); nominal: the ARX model (2.1) itself", onChange: onSet("stage.preset", true) })),
    reg(field({ path: "stage.hysteresis", label: "Hysteresis", type: "select", value: s.hysteresis ?? "", optional: true, options: [{ value: "", label: "preset's default" }, ...CHOICES.hysteresis], hint: "Prandtl-Ishlinskii (1.2)–(1.5), Bouc-Wen (1.8), Preisach (1.1), Maxwell slip (1.6)–(1.7)", onChange: onSet("stage.hysteresis", true) })),
  );
  const hk = (s.hysteresis ?? "").replace(/-/g, "_");
  if (hk && hk !== "none" && CHOICES[hk]) box.append(el("div", { class: "sub" }, tableFields(`stage.${hk}`, CHOICES[hk], s[hk])));
  box.append(
    reg(field({ path: "stage.creep", label: "Creep", type: "select", value: s.creep === undefined ? "" : String(s.creep), options: [{ value: "", label: "preset's default" }, { value: "true", label: "on" }, { value: "false", label: "off" }], hint: "slow drift under constant input (Sec. 1.2.2)", onChange: (v) => onSet("stage.creep", true)(v === "" ? undefined : v === "true") })),
  );
  if (s.creep === true) box.append(el("div", { class: "sub" }, tableFields("stage.creep_model", CHOICES.creep_model, s.creep_model)));
  box.append(
    reg(field({ path: "stage.noise_um", label: "Sensor noise", unit: "µm RMS", value: s.noise_um, optional: true, placeholder: "preset's", onChange: onSet("stage.noise_um") })),
    reg(field({ path: "stage.u_min_v", label: "u min", unit: "V", value: s.u_min_v, optional: true, placeholder: "preset's", onChange: onSet("stage.u_min_v") })),
    reg(field({ path: "stage.u_max_v", label: "u max", unit: "V", value: s.u_max_v, optional: true, placeholder: "preset's", onChange: onSet("stage.u_max_v") })),
    reg(field({ path: "stage.seed", label: "Seed", type: "int", value: s.seed ?? 0, hint: "every random draw of the run comes from it", onChange: onSet("stage.seed") })),
  );
  if ((s.preset ?? "ps1h80") === "nominal") box.append(reg(field({ path: "stage.model", label: "Plant model {a, b}", type: "json", value: s.model, optional: true, placeholder: '{"a":[0.1993,0.3411],"b":[0.4283,0.2873]} (2.2)', onChange: onSet("stage.model") })));
  // External forces (Sec. 2.6.3, 3.5.6)
  const forces = el("div", { class: "forces" }, el("h3", { text: "External forces" }));
  (s.disturbance ?? []).forEach((d, i) => {
    const p = `stage.disturbance.${i}`;
    const row = el(
      "fieldset",
      { class: "force" },
      el("legend", { text: `${d.kind} #${i + 1}` }),
      reg(field({ path: `${p}.kind`, label: "Kind", type: "select", value: d.kind, options: CHOICES.disturbances.map((x) => x.kind), onChange: onSet(`${p}.kind`, true) })),
      reg(field({ path: `${p}.at_s`, label: "At", unit: "s", value: d.at_s, onChange: onSet(`${p}.at_s`) })),
      reg(field({ path: `${p}.amplitude_um`, label: "Amplitude", unit: "µm", value: d.amplitude_um, onChange: onSet(`${p}.amplitude_um`) })),
      d.kind === "impulse" ? reg(field({ path: `${p}.duration_s`, label: "Width", unit: "s", value: d.duration_s, onChange: onSet(`${p}.duration_s`) })) : null,
      d.kind === "sine" ? reg(field({ path: `${p}.frequency_hz`, label: "Frequency", unit: "Hz", value: d.frequency_hz, onChange: onSet(`${p}.frequency_hz`) })) : null,
      el("button", { type: "button", class: "small", onclick: () => { s.disturbance.splice(i, 1); if (!s.disturbance.length) delete s.disturbance; changed({ rerender: true }); }, text: "Remove" }),
    );
    forces.append(row);
  });
  const kindSel = el("select", { "aria-label": "kind of force to add" }, CHOICES.disturbances.map((d) => el("option", { value: d.kind, text: d.kind })));
  forces.append(
    el("div", { class: "row" }, kindSel, el("button", { type: "button", class: "small", text: "Add force", onclick: () => { s.disturbance = s.disturbance ?? []; s.disturbance.push(clone(CHOICES.disturbances.find((d) => d.kind === kindSel.value))); changed({ rerender: true }); } })),
  );
  box.append(forces);
}

function renderReference() {
  const r = exp.reference;
  const box = $("#reference-fields");
  box.replaceChildren(
    reg(field({ path: "reference.kind", label: "Kind", type: "select", value: r.kind, options: CHOICES.references.map((x) => x.kind), onChange: (k) => { exp.reference = clone(CHOICES.references.find((x) => x.kind === k)); changed({ rerender: true }); } })),
  );
  for (const [k, v] of Object.entries(r)) {
    if (k === "kind") continue;
    const path = `reference.${k}`;
    const unit = k.endsWith("_um") ? "µm" : k.endsWith("_hz") ? "Hz" : k.endsWith("_s") ? "s" : k.endsWith("_rad") ? "rad" : k.endsWith("_per_s") ? "/s" : undefined;
    if (Array.isArray(v) && k === "values_um") {
      box.append(reg(field({ path, label: `values (${v.length} samples)`, type: "json", value: v.length > 200 ? undefined : v, placeholder: v.length > 200 ? `${v.length} values from a file` : "", onChange: onSet(path, true) })));
    } else if (typeof v === "number") {
      box.append(reg(field({ path, label: k.replace(/_(um|hz|s|rad|um_per_s|hz_per_s)$/, ""), unit: unit ?? (k.endsWith("per_s") ? "per s" : undefined), value: v, onChange: onSet(path) })));
    } else if (Array.isArray(v) && v.every((x) => x && typeof x === "object")) {
      // A list of tables (a multisine's [[reference.component]]): one small
      // fieldset each, with add and remove.
      const list = el("div", { class: "forces" }, el("h3", { text: k }));
      v.forEach((item, i) => {
        const fs = el("fieldset", { class: "force" }, el("legend", { text: `${k} ${i + 1}` }));
        for (const [kk, vv] of Object.entries(item)) {
          const pp = `${path}.${i}.${kk}`;
          const u = kk.endsWith("_um") ? "µm" : kk.endsWith("_hz") ? "Hz" : kk.endsWith("_rad") ? "rad" : undefined;
          fs.append(reg(field({ path: pp, label: kk.replace(/_(um|hz|rad)$/, ""), unit: u, value: vv, onChange: onSet(pp) })));
        }
        fs.append(el("button", { type: "button", class: "small", text: "Remove", disabled: v.length < 2, onclick: () => { v.splice(i, 1); changed({ rerender: true }); } }));
        list.append(fs);
      });
      list.append(el("button", { type: "button", class: "small", text: `Add a ${k}`, onclick: () => { v.push(clone(v[v.length - 1])); changed({ rerender: true }); } }));
      box.append(list);
    } else {
      box.append(reg(field({ path, label: k, type: "json", value: v, onChange: onSet(path, true) })));
    }
  }
  const file = el("input", { type: "file", accept: ".csv,text/csv,text/plain", id: "ref-csv", class: "visually-hidden" });
  file.addEventListener("change", async () => {
    const f = file.files?.[0];
    if (!f) return;
    try {
      const values = parseReferenceCsv(await f.text(), exp.run.sample_time_s);
      exp.reference = { kind: "samples", values_um: values };
      status(`Reference: ${values.length} samples from ${f.name}`);
      changed({ rerender: true });
    } catch (e) {
      status(`${f.name}: ${e.message}`, "error");
    }
  });
  box.append(el("div", { class: "row" }, file, el("label", { for: "ref-csv", class: "button small", tabindex: 0, onkeydown: (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); file.click(); } }, text: "Upload a reference CSV…" }), el("span", { class: "hint", text: "one column, or t_s,y_d_um" })));
}

function paramField(spec, value) {
  const path = `controller.${spec.name}`;
  const k = spec.kind;
  const common = {
    path,
    label: spec.name,
    symbol: spec.symbol !== spec.name ? spec.symbol : undefined,
    unit: spec.unit || undefined,
    hint: `${spec.doc}${rangeText(k) ? ` · ${rangeText(k)}` : ""}${spec.equation ? ` · ${spec.equation}` : ""}`,
    onChange: onSet(path),
  };
  switch (k.type) {
    case "real":
      return field({ ...common, value: value ?? k.default, step: "any" });
    case "int":
      return field({ ...common, type: "int", value: value ?? k.default, min: k.min, max: k.max });
    case "bool":
      return field({ ...common, type: "bool", value: value ?? k.default });
    case "choice":
      return field({ ...common, type: "select", value: value ?? k.default, options: k.options });
    default:
      return field({ ...common, type: "json", value, optional: true, placeholder: "default" });
  }
}

function renderController() {
  const c = exp.controller;
  const l = law(c.kind);
  const box = $("#controller-fields");
  box.replaceChildren(
    reg(
      field({
        path: "controller.kind",
        label: "Law",
        type: "select",
        value: c.kind,
        options: LAWS.map((x) => ({ value: x.kind, label: `${x.title} ${x.equations}${x.refusal ? " — not available yet" : ""}` })),
        onChange: (kind) => { exp.controller = defaultsOf(kind); changed({ rerender: true }); },
      }),
    ),
  );
  if (!l) return;
  box.append(el("p", { class: "eq" }, el("strong", { text: l.title }), ` — thesis ${l.equations}`));
  for (const spec of l.params) box.append(reg(paramField(spec, c[spec.name])));
  if (l.signals.length) box.append(el("p", { class: "hint", text: `Plots its own signals: ${l.signals.join(", ")}` }));
}

/**
 * A law's table as a new choice writes it: `{kind}` alone. The fields show
 * every default; a key is written only when the user sets it, so the file
 * says what was chosen and core applies its defaults (some parameters, such
 * as PID's feedforward_model, may only be given together with another).
 */
function defaultsOf(kind) {
  return { kind };
}

function renderRun() {
  const r = exp.run;
  $("#run-fields").replaceChildren(
    reg(field({ path: "run.duration_s", label: "Duration", unit: "s", value: r.duration_s, onChange: onSet("run.duration_s") })),
    reg(field({ path: "run.sample_time_s", label: "Ts", unit: "s", value: r.sample_time_s, hint: "the thesis's 0.5 ms (2 kHz)", onChange: onSet("run.sample_time_s") })),
    reg(field({ path: "run.steady_state_from_s", label: "Steady state from", unit: "s", value: r.steady_state_from_s, hint: "k_ss of RMSTE (2.95)", onChange: onSet("run.steady_state_from_s") })),
  );
}

function renderAll() {
  fields.clear();
  renderStage();
  renderReference();
  renderController();
  renderRun();
}

// ---------------------------------------------------------------- validation

const fileView = $("#file-text");

let autoTimer = null;

function changed({ rerender = false } = {}) {
  if (rerender) renderAll();
  validateNow();
  // "Run on every change": a 2 s run costs about a millisecond, so the plots
  // follow the panels (not during an animation, nor for a long experiment).
  if (valid && !anim && !stage?.busy() && $("#auto").checked && document.body.dataset.booted && valid.samples <= 200000) {
    clearTimeout(autoTimer);
    autoTimer = setTimeout(runNow, 30);
  }
  try {
    fileView.value = core.toToml(JSON.stringify(exp));
  } catch (e) {
    fileView.value = `# ${e.message}`;
  }
}

/** The field for a path, or its nearest ancestor's. */
function fieldFor(path) {
  let p = normPath(path);
  while (p) {
    if (fields.has(p)) return fields.get(p);
    p = p.includes(".") ? p.slice(0, p.lastIndexOf(".")) : "";
  }
  return null;
}

function validateNow() {
  for (const f of fields.values()) showMessage(f, null);
  for (const s of document.querySelectorAll(".panel-msg")) { s.textContent = ""; s.dataset.kind = ""; }
  try {
    valid = core.validate(JSON.stringify(exp));
    const l = law(exp.controller.kind);
    for (const w of valid.warnings) {
      // A guarantee warning goes to the parameter its code names (ksw-window-empty → k_sw)
      // or its message names as controller.NAME; else to the panel.
      const code = w.code.split("-");
      const p = l?.params.find((s) => code.includes(s.name.replace(/_/g, ""))) ?? l?.params.find((s) => w.message.includes(`controller.${s.name}`));
      const f = p && fields.get(`controller.${p.name}`);
      if (f) showMessage(f, { kind: "warning", text: `⚠ ${w.message}` });
      else panelMsg("controller", `⚠ ${w.message}`, "warning");
    }
    $("#refusal").hidden = true;
    setRunEnabled(true);
    status(`Ready: ${valid.samples} samples at Ts = ${valid.ts * 1e3} ms${valid.warnings.length ? ` · ${valid.warnings.length} guarantee warning(s)` : ""}`);
  } catch (e) {
    valid = null;
    const f = fieldFor(e.path);
    if (f) showMessage(f, { kind: "error", text: e.message });
    else panelMsg(normPath(e.path).split(".")[0] || "run", e.message, "error");
    $("#refusal").hidden = false;
    $("#refusal").textContent = `Refused: ${e.message}`;
    setRunEnabled(false);
    status("The experiment is refused: see the message at the field", "error");
  }
}

function panelMsg(section, text, kind) {
  const s = $(`#${section}-msg`) ?? $("#run-msg");
  s.textContent = text;
  s.dataset.kind = kind;
}

function setRunEnabled(on) {
  for (const b of document.querySelectorAll("[data-needs-valid]")) b.disabled = !on;
}

// ---------------------------------------------------------------- runs

function labelOf(e) {
  const l = law(e.controller.kind);
  const value = (p) => e.controller[p.name] ?? p.kind.default;
  const ps = (l?.params ?? [])
    .filter((p) => typeof value(p) === "number")
    .slice(0, 3)
    .map((p) => `${p.name}=${fmt(value(p), 3)}`);
  return `${e.controller.kind}${ps.length ? ` (${ps.join(", ")})` : ""}`;
}

const timeOf = (n, ts) => {
  const t = new Float64Array(n);
  for (let k = 0; k < n; k++) t[k] = k * ts;
  return t;
};

/** The plot panels of a run: y/y_d, e (with the PPF zone), u, the law's signals. */
function panelsOf(cols, n, hideZero = false) {
  // A finished run leaves out signals that stayed exactly 0 (unused slots,
  // such as the r̂ of a low-order pseudo MPC); an animation keeps its panels.
  const names = Object.keys(cols.signals).filter((k) => !hideZero || cols.signals[k].subarray(0, n).some((v) => v !== 0));
  const zone = names.includes("zone_upper") && names.includes("zone_lower");
  const panels = [
    { id: "y", title: "Position: y and the reference y_d (µm)", unit: "µm", series: [{ label: "y_d", color: "#444", dash: [6, 4] }, { label: "y", color: COLORS[0] }] },
    { id: "e", title: `Tracking error e = y_d − y (µm)${zone ? " with the prescribed performance zone (3.50)–(3.61)" : ""}`, unit: "µm", series: [{ label: "e", color: COLORS[1] }, ...(zone ? [{ label: "zone upper", color: "#777", dash: [4, 3] }, { label: "zone lower", color: "#777", dash: [4, 3] }] : [])] },
    { id: "u", title: "Control input u (V)", unit: "V", series: [{ label: "u", color: COLORS[2] }] },
  ];
  const data = { y: [cols.y_d.subarray(0, n), cols.y.subarray(0, n)], e: [cols.e.subarray(0, n)], u: [cols.u.subarray(0, n)] };
  if (zone) data.e.push(cols.signals.zone_upper.subarray(0, n), cols.signals.zone_lower.subarray(0, n));
  const groups = new Map();
  for (const nm of names) {
    if (zone && (nm === "zone_upper" || nm === "zone_lower")) continue;
    const g = nm.replace(/_?\d+$/, "") || nm;
    if (!groups.has(g)) groups.set(g, []);
    groups.get(g).push(nm);
  }
  for (const [g, members] of groups) {
    const id = `sig_${g}`;
    panels.push({ id, small: true, title: `Controller signal${members.length > 1 ? "s" : ""}: ${members.join(", ")}`, unit: "", series: members.map((m, i) => ({ label: m, color: COLORS[(i + 3) % COLORS.length] })) });
    data[id] = members.map((m) => cols.signals[m].subarray(0, n));
  }
  return { panels, data };
}

function draw(cols, n, t, hideZero = false) {
  const { panels, data } = panelsOf(cols, n, hideZero);
  data.t = t.subarray(0, n);
  plots.set(panels, data);
}

function drawLoop(cols, n) {
  xyPlot($("#loop-plot"), {
    title: "Input–output loop of the stage (compare Fig. 1.2)",
    xLabel: "u (V)",
    yLabel: "y (µm)",
    series: [{ x: cols.u.subarray(0, n), y: cols.y.subarray(0, n), label: "y against u", color: COLORS[0] }],
  });
}

const METRICS = [
  ["rmste_ss_um", "RMSTE ss", "µm", "RMSTE (2.95) from steady_state_from_s on"],
  ["maxte_ss_um", "MAXTE ss", "µm", "max |e| from steady_state_from_s on"],
  ["rmste_um", "RMSTE", "µm", "RMSTE over the whole run"],
  ["maxte_um", "MAXTE", "µm", "max |e| over the whole run"],
  ["itae", "ITAE", "µm·s²", "ITAE (4.25)"],
  ["overshoot_pct", "Overshoot", "%", "overshoot past the final value (step references)"],
  ["settling_time_s", "Settling", "s", "2 % settling time from the step (step references)"],
  ["rise_time_s", "Rise", "s", "10–90 % rise time (step references)"],
  ["peak_time_s", "Peak at", "s", "time from the step to the peak (step references)"],
  ["u_min_v", "u min", "V", "smallest applied u"],
  ["u_max_v", "u max", "V", "largest applied u"],
];

/** One row a run, one column a metric (RMSTE, MAXTE, ITAE, overshoot, settling, ns a step). */
function metricsTable(runs) {
  const head = el(
    "tr",
    {},
    el("th", { scope: "col", text: "Run" }),
    METRICS.map(([, name, unit, title]) => el("th", { scope: "col", title }, name, el("span", { class: "u", text: unit }))),
    el("th", { scope: "col", title: "wall time of the core's run in the worker, per sample" }, "time", el("span", { class: "u", text: "ns/step" })),
    el("th", { scope: "col" }, "samples", el("span", { class: "u", text: "\u00a0" })),
  );
  const rows = runs.map((r) =>
    el(
      "tr",
      {},
      el("th", { scope: "row" }, r.color ? el("span", { class: "swatch", style: `background:${r.color}` }) : null, ` ${r.label}`),
      METRICS.map(([k]) => {
        const v = r.summary.metrics[k];
        return el("td", { "data-key": k, "data-value": v === null ? "null" : String(v), text: fmt(v) });
      }),
      el("td", { "data-key": "ns_per_step", text: r.ms === undefined ? "–" : fmt((r.ms * 1e6) / r.summary.samples, 3) }),
      el("td", { "data-key": "samples", text: String(r.summary.samples) }),
    ),
  );
  return el("div", { class: "table-wrap" }, el("table", { class: "metrics" }, el("thead", {}, head), el("tbody", {}, rows)));
}

/**
 * Shows a finished run: plots, metrics, digest. `r`: {summary, cols, ms?,
 * runId?} from the worker, or a stage run {summary, cols (null when only
 * its metrics are in the page), label, short, stage: {run, backend, timing,
 * trip}}; `e`: its experiment (null for a run another client queued).
 */
function showRun(r, e) {
  const n = r.summary.samples;
  current = { ...r, exp: e ? clone(e) : null, label: r.stage ? r.label : labelOf(e), t: r.cols ? timeOf(n, r.cols.ts) : null };
  plots.xRange = null;
  plots.zoomed = false;
  if (r.cols) draw(r.cols, n, current.t, true);
  if (r.cols && !$("#tab-loop").hidden) drawLoop(r.cols, n);
  const box = $("#metrics");
  const where = r.stage
    ? ` · run #${r.stage.run} on the stage ${r.stage.backend}${r.stage.timing ? `, period jitter p99.9 ${fmt(r.stage.timing.p999_us, 3)} µs, ${r.stage.timing.overruns} overruns` : ""}${r.stage.trip ? ` · tripped at sample ${r.stage.trip.k}` : ""}`
    : r.ms === undefined ? "" : ` · the core ran ${r.summary.samples} samples in ${fmt(r.ms, 3)} ms`;
  box.replaceChildren(metricsTable([current]), el("p", { class: "hint" }, `trace digest `, el("code", { "data-key": "digest", text: r.summary.digest }), where));
  box.dataset.summary = JSON.stringify(r.summary);
  const w = $("#warnings");
  const warnings = r.summary.warnings ?? [];
  w.replaceChildren(...warnings.map((m) => el("li", { text: m })));
  w.hidden = !warnings.length;
  $("#keep").disabled = false;
  // A stage run's complete record is the bridge's (--record-dir), not the worker's.
  $("#csv").disabled = r.runId === undefined;
  $("#csv").title = r.runId === undefined ? "a stage run's complete record is on the bridge's disk (hw-bridge serve --record-dir)" : "";
}

async function runNow() {
  if (!valid) return;
  stopAnim();
  stage?.detach();
  const e = clone(exp);
  status("Running…");
  try {
    const r = await engine.call("run", { text: JSON.stringify(e) });
    // A stage run that started meanwhile keeps the plots (and the page's
    // time: a long draw now would hold up its heartbeat).
    if (stage?.busy()) return;
    showRun(r, e);
    status(`Ran ${r.summary.samples} samples in ${fmt(r.ms, 3)} ms (${fmt((r.ms * 1e6) / r.summary.samples, 3)} ns a step) · RMSTE ${fmt(r.summary.metrics.rmste_ss_um)} µm`);
    $("#results").dataset.state = "done";
  } catch (err) {
    status(err.message, "error");
  }
}

// ---------------------------------------------------------------- animated runs

function stopAnim() {
  if (anim) anim.stopped = true;
  anim = null;
  document.body.classList.remove("animating");
  $("#pause").textContent = "Pause";
}

async function animate() {
  if (!valid) return;
  stopAnim();
  stage?.detach();
  const e = clone(exp);
  const text = JSON.stringify(e);
  let samples;
  try {
    ({ samples } = await engine.call("sessionStart", { text }));
  } catch (err) {
    return status(err.message, "error");
  }
  const ts = valid.ts;
  const a = { e, n: samples, ts, k: 0, budget: 0, last: null, inflight: false, paused: false, stopped: false, cols: null, t: timeOf(samples, ts), frames: [] };
  anim = a;
  document.body.classList.add("animating");
  $("#metrics").replaceChildren(el("p", { class: "hint", text: "The metrics appear when the animated run ends (or is stopped)." }));
  $("#warnings").hidden = true;
  $("#results").dataset.state = "animating";
  plots.xRange = [0, (samples - 1) * ts];
  plots.zoomed = false;
  const append = (c) => {
    if (!a.cols) {
      const mk = () => new Float64Array(a.n);
      a.cols = { ts, y_d: mk(), y: mk(), u: mk(), e: mk(), signals: Object.fromEntries(Object.keys(c.signals).map((k) => [k, mk()])) };
      a.dec = a.n > 2 * DECIMATE_BUCKETS ? new Decimator(a.n, DECIMATE_BUCKETS, ts, Object.keys(c.signals)) : null;
    }
    const at = c.k0;
    for (const k of ["y_d", "y", "u", "e"]) a.cols[k].set(c[k], at);
    for (const [k, v] of Object.entries(c.signals)) a.cols.signals[k].set(v, at);
    a.k = at + c.y.length;
    a.dec?.push(c);
  };
  // Each frame draws the rows that arrived since the last one, then asks the
  // worker for the next chunk: the worker steps while the page paints.
  const tick = (now) => {
    if (a.stopped) return;
    const dt = a.last === null ? 1000 / 60 : Math.min(now - a.last, 100);
    a.last = now;
    if (a.dirty) {
      a.dirty = false;
      const t0 = performance.now();
      // Long runs draw a min/max envelope kept up to date sample by sample
      // (a few thousand points a series), so a frame costs the same with
      // 100k points on screen as with 1k.
      if (a.dec) draw(a.dec.cols, a.dec.length(), a.dec.t);
      else draw(a.cols, a.k, a.t);
      a.frames.push({ at: now, k: a.k, drawMs: performance.now() - t0 });
      $("#progress-k").textContent = `${fmt(a.k * ts, 3)} s / ${fmt(a.n * ts, 3)} s`;
      if (a.ended) return finishAnim(a);
    }
    if (!a.paused && !a.inflight && !a.ended) {
      a.budget += ((dt / 1000) * Number($("#speed").value)) / ts;
      const n = Math.floor(a.budget);
      if (n > 0) {
        a.budget -= n;
        a.inflight = true;
        engine.call("sessionStep", { n }).then(
          (r) => {
            a.inflight = false;
            if (a.stopped) return;
            append(r.cols);
            a.dirty = true;
            a.ended = !r.running;
          },
          (err) => { a.inflight = false; status(err.message, "error"); stopAnim(); },
        );
      }
    }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
  status(`Animated run at ×${$("#speed").value} real time: H hits the stage, Space pauses`);
}

async function finishAnim(a) {
  if (a !== anim) return;
  a.stopped = true;
  try {
    const r = await engine.call("sessionFinish");
    window.piezolab.lastAnimation = fpsOf(a);
    showRun(r, a.e);
    status(`Animated run done: ${r.summary.samples} samples · ${fmt(window.piezolab.lastAnimation.fps, 3)} frames/s · RMSTE ${fmt(r.summary.metrics.rmste_ss_um)} µm`);
  } catch (err) {
    status(err.message, "error");
  }
  if (anim === a) anim = null;
  document.body.classList.remove("animating");
  $("#results").dataset.state = "done";
}

/** Frames per second of an animation, overall and while ≥ 100k points were on screen. */
function fpsOf(a) {
  const f = a.frames;
  const rate = (fr) => (fr.length > 1 ? ((fr.length - 1) * 1000) / (fr[fr.length - 1].at - fr[0].at) : 0);
  const big = f.filter((x) => x.k >= 100000);
  const drawMax = Math.max(0, ...f.map((x) => x.drawMs));
  return { frames: f.length, fps: rate(f), fps100k: rate(big), frames100k: big.length, drawMsMax: drawMax, drawMsMean100k: big.length ? big.reduce((s, x) => s + x.drawMs, 0) / big.length : null };
}

function togglePause() {
  if (!anim) return;
  anim.paused = !anim.paused;
  $("#pause").textContent = anim.paused ? "Resume" : "Pause";
  status(anim.paused ? "Paused" : "Running");
}

async function hit() {
  if (!anim) return status("Hit works during an animated run", "warning");
  const amp = Number($("#hit-amp").value);
  const dur = Number($("#hit-dur").value);
  const ok = await engine.call("sessionHit", { amplitude_um: amp, duration_s: dur });
  status(ok ? `Hit the stage: ${amp} µm for ${dur} s at t = ${fmt(anim?.k * anim?.ts, 3)} s` : "This stage cannot be hit", ok ? "info" : "warning");
}

// ---------------------------------------------------------------- compare

function keep(r = current) {
  if (!r) return;
  const color = COLORS[keptSeq % COLORS.length];
  keptSeq += 1;
  kept.push({ ...r, color, visible: true, label: `${r.label} #${keptSeq}`, short: `${r.short ?? r.exp.controller.kind} #${keptSeq}` });
  renderCompare();
  status(`Kept ${r.label} for comparison (${kept.length} kept)`);
}

function renderCompare() {
  const list = $("#kept");
  list.replaceChildren(
    ...kept.map((r, i) =>
      el(
        "li",
        {},
        el("span", { class: "swatch", style: `background:${r.color}` }),
        el("label", {}, (() => { const c = el("input", { type: "checkbox" }); c.checked = r.visible; c.addEventListener("change", () => { r.visible = c.checked; renderCompare(); }); return c; })(), ` ${r.label}`),
        r.stage ? el("span", { class: "badge", title: `run #${r.stage.run} on the stage ${r.stage.backend}`, text: "stage run" }) : null,
        el("button", { type: "button", class: "small", text: "Load", title: r.exp ? "load its experiment into the panels" : "another client queued this run: its experiment is not in this page", disabled: !r.exp, onclick: () => { exp = clone(r.exp); changed({ rerender: true }); } }),
        el("button", { type: "button", class: "small", text: "Remove", onclick: () => { kept.splice(i, 1); renderCompare(); } }),
      ),
    ),
  );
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
    compareOverlay.set(
      [
        { id: "y", title: "Position y of each kept run, and y_d (µm)", unit: "µm", series: [{ label: "y_d", color: "#444", dash: [6, 4] }, ...traced.map((r) => ({ label: r.label, color: r.color }))] },
        { id: "e", title: "Tracking error e of each kept run (µm)", unit: "µm", series: traced.map((r) => ({ label: r.label, color: r.color })) },
      ],
      { t: timeOf(n, traced[0].cols.ts), y: [pad(traced[0].cols.y_d), ...traced.map((r) => pad(r.cols.y))], e: traced.map((r) => pad(r.cols.e)) },
    );
  }
  barChart($("#compare-bars"), { yLabel: "RMSTE (2.95), steady state (µm)", bars: vis.map((r) => ({ label: r.short, value: r.summary.metrics.rmste_ss_um, color: r.color })) });
  $("#compare-table").replaceChildren(metricsTable(vis));
}
const compareOverlay = new TimePlots($("#compare-plots"), { syncKey: "compare" });

/** The teacher's scenario: PID against PPF-DSMC on the standard sine, kept side by side. */
async function teacherScenario() {
  const base = JSON.parse(core.defaultExperiment());
  const msgs = [];
  for (const kind of ["pid", "ppf-dsmc"]) {
    const e = clone(base);
    e.controller = defaultsOf(kind);
    try {
      const r = await engine.call("run", { text: JSON.stringify(e) });
      keep({ ...r, exp: e, label: labelOf(e), t: timeOf(r.summary.samples, r.cols.ts) });
    } catch (err) {
      msgs.push(`${kind}: ${err.message}`);
    }
  }
  $("#compare-note").textContent = msgs.join(" · ");
}

/** Every available law at its defaults on the panels' stage and reference, kept (Fig. 5.1). */
async function everyLaw() {
  const msgs = [];
  for (const l of LAWS) {
    if (l.refusal) { msgs.push(`${l.kind}: ${l.refusal}`); continue; }
    const e = clone(exp);
    e.controller = defaultsOf(l.kind);
    try {
      const r = await engine.call("run", { text: JSON.stringify(e) });
      keep({ ...r, exp: e, label: labelOf(e), t: timeOf(r.summary.samples, r.cols.ts) });
    } catch (err) {
      msgs.push(`${l.kind}: ${err.message}`);
    }
  }
  $("#compare-note").textContent = msgs.join(" · ");
}

/** The open-loop input of the sweep panel, V. */
function sweepInput(ts) {
  const peak = Number($("#sw-peak").value);
  const f = Number($("#sw-f").value);
  const cycles = Math.max(1, Math.round(Number($("#sw-n").value)));
  const shrink = $("#sw-shrink").checked;
  const n = Math.min(2_000_000, Math.round(cycles / f / ts));
  const u = new Float64Array(n);
  for (let k = 0; k < n; k++) {
    const t = k * ts;
    const a = shrink ? peak * (1 - Math.floor(t * f) / cycles) : peak;
    u[k] = (a * (1 - Math.cos(2 * Math.PI * f * t))) / 2;
  }
  return u;
}

/** Sweeps the panels' stage, or one copy of it per hysteresis model, and draws y against u. */
async function sweep(everyModel) {
  if (!valid) return status("The experiment is refused: fix it first.", "error");
  const u = sweepInput(valid.ts);
  const kinds = everyModel ? CHOICES.hysteresis : [exp.stage.hysteresis ?? null];
  const texts = kinds.map((h) => {
    const e = clone(exp);
    if (h === null) delete e.stage.hysteresis;
    else e.stage.hysteresis = h;
    return JSON.stringify(e);
  });
  try {
    const ys = await engine.call("sweep", { texts, u });
    xyPlot($("#sweep-plot"), {
      title: `Open-loop u–y of the ${exp.stage.preset ?? "ps1h80"} stage at ${$("#sw-f").value} Hz`,
      xLabel: "u (V)",
      yLabel: "y (µm)",
      height: 420,
      series: ys.map((y, i) => ({ x: u, y, label: kinds[i] ?? "preset's hysteresis", color: COLORS[i % COLORS.length] })),
    });
    status(`Swept ${u.length} samples open loop${everyModel ? ` for ${kinds.length} hysteresis models` : ""}`);
  } catch (err) {
    status(err.message, "error");
  }
}

// ---------------------------------------------------------------- tabs

const TABS = ["plots", "loop", "compare", "tune", "identify", "analysis", "lessons"];

function showTab(name) {
  for (const t of TABS) {
    const b = $(`#tabbtn-${t}`);
    const on = t === name;
    b.setAttribute("aria-selected", String(on));
    b.tabIndex = on ? 0 : -1;
    $(`#tab-${t}`).hidden = !on;
  }
  if (name === "loop" && current?.cols) drawLoop(current.cols, current.summary.samples);
  if (name === "compare") renderCompare();
  if (name === "analysis") analyze();
  if (name === "plots") plots.resize();
}

function setupTabs() {
  const bar = $("#tabs");
  bar.addEventListener("click", (ev) => {
    const b = ev.target.closest("[role=tab]");
    if (b) showTab(b.id.replace("tabbtn-", ""));
  });
  bar.addEventListener("keydown", (ev) => {
    const i = TABS.findIndex((t) => $(`#tabbtn-${t}`).getAttribute("aria-selected") === "true");
    let j = null;
    if (ev.key === "ArrowRight") j = (i + 1) % TABS.length;
    if (ev.key === "ArrowLeft") j = (i + TABS.length - 1) % TABS.length;
    if (ev.key === "Home") j = 0;
    if (ev.key === "End") j = TABS.length - 1;
    if (j === null) return;
    ev.preventDefault();
    showTab(TABS[j]);
    $(`#tabbtn-${TABS[j]}`).focus();
  });
}

// ---------------------------------------------------------------- tuning, identification, analysis

let features = { tune: false, identify: false, analyze: false };

function unavailable(box, what) {
  box.replaceChildren(el("p", { class: "unavailable", text: `${what} is not available in this build yet: the lab shows it as soon as the core's API is in the wasm build.` }));
}

let tuneJob = null;
// The PSO tab on the connected stage: the same swarm settings, queued on
// the bridge, every particle a real run there (progress and result come as
// the stage's tuneProgress / tuneResult).
let stageTune = null; // {hist, objective} of the tuning this page queued
async function tuneOnStage() {
  if (!valid) return $("#tune-out").replaceChildren(el("p", { class: "error", text: "The experiment is refused: fix it first." }));
  const opts = { population: Number($("#pso-pop").value), iterations: Number($("#pso-iter").value), objective: $("#pso-obj").value, seed: Number($("#pso-seed").value) };
  stageTune = { hist: [], objective: opts.objective };
  $("#pso-progress").value = 0;
  $("#tune-out").replaceChildren();
  $("#pso-status").textContent = "Queued on the stage…";
  try {
    const id = await stage.tune(JSON.stringify(exp), opts);
    stageTune.run = id;
    $("#pso-status").textContent = `Tuning #${id} queued on the stage: every particle is a real run there.`;
  } catch (err) {
    stageTune = null;
    $("#pso-status").textContent = err.message;
  }
}

function stageTuneProgress(m) {
  if (!stageTune || (stageTune.run != null && stageTune.run !== m.run)) return;
  stageTune.hist.push(m.best_cost);
  $("#pso-progress").value = m.iteration / Math.max(1, m.iterations);
  $("#pso-status").textContent = `On the stage: iteration ${m.iteration} of ${m.iterations} · ${m.evaluations} particle runs · best ${stageTune.objective} ${fmt(m.best_cost)}`;
  const h = stageTune.hist;
  linePlot($("#pso-plot"), { xLabel: "iteration", yLabel: `best ${stageTune.objective}`, series: [{ label: "global best cost on the stage (Fig. 4.7)", points: true }] }, [h.map((_, i) => i), h]);
}

function stageTuneResult(m) {
  if (!stageTune || (stageTune.run != null && stageTune.run !== m.run)) return;
  const r = m.result;
  stageTune = null;
  $("#pso-progress").value = 1;
  $("#pso-status").textContent = `${r.stopped ? "Stopped" : "Done"} on the stage after ${r.evaluations} particle runs: best ${r.objective} ${fmt(r.best_cost)} with ${Object.entries(r.best).map(([k, v]) => `${k} = ${fmt(v, 5)}`).join(", ")}`;
  $("#tune-out").replaceChildren(el("button", { type: "button", class: "primary", text: "Use the tuned parameters", onclick: () => { exp = r.file; changed({ rerender: true }); } }));
}

async function tune() {
  const box = $("#tune-out");
  if (!features.tune) return unavailable(box, "PSO tuning (Sec. 4.4.3)");
  if (!valid) return box.replaceChildren(el("p", { class: "error", text: "The experiment is refused: fix it first." }));
  const opts = { population: Number($("#pso-pop").value), iterations: Number($("#pso-iter").value), objective: $("#pso-obj").value, seed: Number($("#pso-seed").value) };
  const hist = [];
  const bar = $("#pso-progress");
  bar.value = 0;
  box.replaceChildren();
  $("#pso-cancel").disabled = false;
  $("#pso-run").disabled = true;
  const plot = () => linePlot($("#pso-plot"), { xLabel: "iteration", yLabel: `best ${opts.objective}`, series: [{ label: "global best cost (Fig. 4.7)", points: true }] }, [hist.map((_, i) => i), hist]);
  const t0 = performance.now();
  const job = engine.call("tune", { text: JSON.stringify(exp), options: opts }, (p) => {
    if (p.iteration === null) {
      $("#pso-ranges").textContent = `Searching ${p.ranges.map((r) => `${r.name} ∈ ${r.min.type === "open" ? "(" : "["}${r.min.value}, ${r.max.value}${r.max.type === "open" ? ")" : "]"}`).join(", ")}`;
      return;
    }
    hist.push(p.best_cost);
    bar.value = p.iteration / Math.max(1, p.iterations);
    $("#pso-status").textContent = `Iteration ${p.iteration} of ${p.iterations} · ${p.evaluations} closed-loop runs · best ${opts.objective} ${fmt(p.best_cost)}`;
    plot();
  });
  tuneJob = job;
  try {
    const r = await job;
    const secs = (performance.now() - t0) / 1000;
    hist.length = 0;
    hist.push(...r.pso.history);
    plot();
    bar.value = r.pso.stopped ? bar.value : 1;
    $("#pso-status").textContent = `${r.pso.stopped ? "Cancelled" : "Done"} after ${r.pso.evaluations} runs in ${fmt(secs, 3)} s: best ${r.objective} ${fmt(r.best_cost)} with ${Object.entries(r.best).map(([k, v]) => `${k} = ${fmt(v, 5)}`).join(", ")}`;
    box.replaceChildren(el("button", { type: "button", class: "primary", text: "Use the tuned parameters and run", onclick: () => { exp = JSON.parse(r.file); changed({ rerender: true }); runNow(); showTab("plots"); } }));
  } catch (err) {
    $("#pso-status").textContent = err.message;
  } finally {
    $("#pso-cancel").disabled = true;
    $("#pso-run").disabled = false;
    tuneJob = null;
  }
}

async function identify() {
  const box = $("#ident-out");
  if (!features.identify) return unavailable(box, "Identification (Sec. 2.3.2)");
  box.replaceChildren(el("p", { text: "Identifying…" }));
  try {
    const r = await engine.call("identify", { text: JSON.stringify(exp), n: Number($("#id-n").value), m: Number($("#id-m").value), low_v: 0, high_v: Number($("#id-amp").value), duration_s: Number($("#id-dur").value), seed: exp.stage.seed ?? 1 });
    showIdent(r, `the ${exp.stage.preset ?? "ps1h80"} stage of the panels`);
  } catch (err) {
    box.replaceChildren(el("p", { class: "error", text: err.message }));
  }
}

function showIdent(r, source) {
  const box = $("#ident-out");
  const poly = (c, v) => c.map((x, i) => `${x < 0 ? "−" : "+"} ${fmt(Math.abs(x), 5)} ${v}${i + 1 > 1 ? `_{k−${i}}` : "_k"}`).join(" ");
  box.replaceChildren(
    el("p", {}, el("strong", { text: `Identified from ${source}: ` }), `y_{k+1} = ${poly(r.model.a.map((x) => -x), "y")} ${poly(r.model.b, "u")}`),
    el("p", { class: "mono", text: `a = [${r.model.a.map((x) => fmt(x, 5)).join(", ")}]   b = [${r.model.b.map((x) => fmt(x, 5)).join(", ")}]   (thesis (2.2): a = [0.1993, 0.3411], b = [0.4283, 0.2873])` }),
    el("p", { text: `Fit of the simulated output ${fmt(r.fit_pct, 4)} % · one-step fit ${fmt(r.one_step_fit_pct, 4)} % · residual ${fmt(r.residual_rms_um * 1000, 3)} nm RMS · static gain ${fmt(r.static_gain_um_per_v, 4)} µm/V · ${r.samples} equations` }),
    el("div", { class: "buttons" }, el("button", { type: "button", text: "Use this model in the controller", onclick: () => { exp.controller.model = r.model; changed({ rerender: true }); status("The controller now uses the identified model"); } })),
    el("div", { id: "ident-plot" }),
  );
  const n = r.y.length;
  const t = timeOf(n, r.sample_time_s);
  linePlot($("#ident-plot"), { xLabel: "t (s)", yLabel: "y (µm)", series: [{ label: "measured y", color: COLORS[0] }, { label: "model output (Fig. 2.4)", color: COLORS[1], dash: [6, 3] }, { label: "u (V)", color: "#999" }] }, [t, r.y, r.y_model, r.u]);
}

async function identifyCsv(file) {
  const box = $("#ident-out");
  if (!features.identify) return unavailable(box, "Identification (Sec. 2.3.2)");
  try {
    showIdent(await engine.call("identifyCsv", { csv: await file.text(), n: Number($("#id-n").value), m: Number($("#id-m").value) }), file.name);
  } catch (err) {
    box.replaceChildren(el("p", { class: "error", text: `${file.name}: ${err.message}` }));
  }
}

/** A small definition list of an object's numbers, booleans and short texts. */
function facts(title, o) {
  if (!o) return null;
  const rows = [];
  for (const [k, v] of Object.entries(o)) {
    if (typeof v === "number" || typeof v === "boolean" || typeof v === "string" || v === null) rows.push(el("dt", { text: k }), el("dd", { text: typeof v === "number" ? fmt(v, 5) : String(v) }));
    else if (Array.isArray(v) && v.length <= 4 && v.every((x) => typeof x === "number" || x === null)) rows.push(el("dt", { text: k }), el("dd", { text: `[${v.map((x) => fmt(x, 4)).join(", ")}]` }));
  }
  return el("section", { class: "facts" }, el("h3", { text: title }), el("dl", {}, rows));
}

async function analyze() {
  const box = $("#analysis-out");
  if (!features.analyze) return unavailable(box, "Closed-loop analysis (poles, Bode of W_c)");
  if (!valid) return box.replaceChildren(el("p", { class: "error", text: "The experiment is refused: fix it first." }));
  try {
    const a = await engine.call("analyze", { text: JSON.stringify(exp), epsilon_um: Number($("#an-eps").value) || 0 });
    const cl = a.closed_loop;
    const ed = a.error_dynamics;
    const poles = cl?.poles ?? ed?.poles ?? [];
    const verdict = cl ? (cl.stable ? "stable" : "NOT stable") : ed ? (ed.stable ? "error dynamics stable" : "error dynamics NOT stable") : "";
    box.replaceChildren(
      el("p", {}, el("strong", { text: `${a.controller} on the model ${a.model_source}: ` }), `a = [${a.model.a.map((x) => fmt(x, 5)).join(", ")}], b = [${a.model.b.map((x) => fmt(x, 5)).join(", ")}] · ${verdict}${cl ? ` · spectral radius ${fmt(cl.spectral_radius, 4)} · tracking bandwidth ${cl.bandwidth_hz === null ? "beyond Nyquist" : `${fmt(cl.bandwidth_hz, 4)} Hz`}` : ""}`),
      cl?.equation ? el("p", { class: "hint", text: cl.equation }) : ed?.equation ? el("p", { class: "hint", text: ed.equation }) : "",
      el("div", { class: "analysis-grid" }, el("div", { id: "poles-plot" }), el("div", {}, el("div", { id: "bode-mag" }), el("div", { id: "bode-phase" }))),
      el("div", { id: "impulse-plot" }),
      el("div", { class: "facts-row" }, facts("Theorem 3.1 (DSMC)", a.dsmc), facts("Theorem 3.3 (PPF-DSMC)", a.ppf_dsmc)),
      (a.dsmc || a.ppf_dsmc) && current?.exp?.controller.kind === a.controller
        ? el("p", {}, el("strong", { text: "Measured on the last run: " }), `MAXTE from steady_state_from_s on = ${fmt(current.summary.metrics.maxte_ss_um)} µm (on ${current.summary.stage}; the bounds above are for the nominal model with |p̃| ≤ ε)`)
        : "",
      a.notes.length ? el("ul", { class: "hint" }, a.notes.map((n) => el("li", { text: n }))) : "",
    );
    xyPlot($("#poles-plot"), {
      title: `Closed-loop poles (×), plant zeros (●): ${verdict}`,
      xLabel: "Re z", yLabel: "Im z", equal: true, xr: [-1.3, 1.3], yr: [-1.3, 1.3], height: 340,
      series: [
        { x: poles.map((p) => p.re), y: poles.map((p) => p.im), label: "poles", dots: "x", color: COLORS[1] },
        { x: a.plant_zeros.map((p) => p.re), y: a.plant_zeros.map((p) => p.im), label: "plant zeros", dots: "o", color: COLORS[0] },
      ],
      decorate: (g, X, Y) => { g.strokeStyle = "#888"; g.lineWidth = 1.5; g.beginPath(); g.ellipse(X(0), Y(0), X(1) - X(0), Y(0) - Y(1), 0, 0, 2 * Math.PI); g.stroke(); },
    });
    if (cl) {
      const f = cl.frequency;
      linePlot($("#bode-mag"), { xLabel: "f (Hz)", yLabel: "magnitude (dB)", log: true, height: 170, series: [{ label: "|W_c| (2.49)" }, { label: "|W_pin| (2.50)", dash: [5, 3] }, { label: "|W_pout| (2.51)", dash: [2, 2] }] }, [f.hz, f.wc.magnitude_db, f.wpin.magnitude_db, f.wpout.magnitude_db]);
      linePlot($("#bode-phase"), { xLabel: "f (Hz)", yLabel: "phase (°)", log: true, height: 150, series: [{ label: "∠W_c" }] }, [f.hz, f.wc.phase_deg]);
    } else {
      $("#bode-mag").replaceChildren(el("p", { class: "hint", text: "No linear closed loop to draw a Bode plot of for this law (see the notes)." }));
    }
    if (ed?.impulse?.length) linePlot($("#impulse-plot"), { xLabel: "sample k", yLabel: "e_k", height: 170, series: [{ label: "impulse response of the error dynamics (Fig. 4.16)", points: true }] }, [ed.impulse.map((_, k) => k), ed.impulse]);
  } catch (err) {
    box.replaceChildren(el("p", { class: "error", text: err.message }));
  }
}

// ---------------------------------------------------------------- lessons

async function setupLessons() {
  const list = $("#lesson-list");
  try {
    const lessons = await lessonList();
    list.replaceChildren(...lessons.map((l) => el("li", {}, el("button", { type: "button", class: "link", text: l.title, onclick: () => openLesson(l) }))));
  } catch (e) {
    list.replaceChildren(el("li", { text: e.message }));
  }
}

async function openLesson(l) {
  const box = $("#lesson");
  try {
    const { experiment, body } = await loadLesson(l.file);
    box.innerHTML = markdown(body);
    if (experiment) {
      const json = core.toJson(experiment);
      box.prepend(
        el("div", { class: "row" }, el("button", { type: "button", class: "primary", text: "Load this lesson's experiment and run it", onclick: () => { exp = JSON.parse(json); changed({ rerender: true }); runNow(); showTab("plots"); } })),
      );
    }
    box.focus({ preventScroll: true });
  } catch (e) {
    box.replaceChildren(el("p", { class: "error", text: `${l.file}: ${e.message}` }));
  }
}

// ---------------------------------------------------------------- files, share

async function openFile(f) {
  try {
    exp = JSON.parse(core.toJson(await f.text()));
    changed({ rerender: true });
    status(`Opened ${f.name}`);
  } catch (e) {
    status(`${f.name}: ${e.message}`, "error");
  }
}

function applyFileText() {
  try {
    exp = JSON.parse(core.toJson(fileView.value));
    changed({ rerender: true });
    status("Applied the edited experiment file");
  } catch (e) {
    status(`Experiment file: ${e.message}`, "error");
  }
}

async function share() {
  const h = await encodeShare(JSON.stringify(exp));
  const url = `${location.origin}${location.pathname}#${h}`;
  history.replaceState(null, "", `#${h}`);
  $("#share-url").value = url;
  $("#share-box").hidden = false;
  $("#share-url").select();
  try {
    await navigator.clipboard.writeText(url);
    status("Share link copied: it carries the whole experiment");
  } catch {
    status("Share link ready below: copy it (it carries the whole experiment)");
  }
}

async function exportCsv() {
  if (current?.runId === undefined) return;
  const csv = await engine.call("csv", { runId: current.runId });
  download(`${current.exp.controller.kind}-trace.csv`, csv, "text/csv");
}

// ---------------------------------------------------------------- keyboard

function setupKeys() {
  addEventListener("keydown", (ev) => {
    if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const t = ev.target;
    if (t.closest?.("input, textarea, select, [contenteditable]")) return;
    const k = ev.key.toLowerCase();
    if (k === "r") runNow();
    else if (k === "a") animate();
    else if (k === " " || k === "p") { if (!anim) return; togglePause(); }
    else if (k === "h") hit();
    else if (k === "k") keep();
    else if (k === "?") $("#help").showModal();
    else return;
    ev.preventDefault();
  });
}

// ---------------------------------------------------------------- boot

function wire() {
  $("#run").addEventListener("click", runNow);
  $("#animate").addEventListener("click", animate);
  $("#pause").addEventListener("click", togglePause);
  $("#stop").addEventListener("click", () => { if (anim) finishAnim(anim); });
  $("#hit").addEventListener("click", hit);
  $("#keep").addEventListener("click", () => keep());
  $("#csv").addEventListener("click", exportCsv);
  $("#open").addEventListener("change", (ev) => { const f = ev.target.files?.[0]; if (f) openFile(f); ev.target.value = ""; });
  $("#save-toml").addEventListener("click", () => download("experiment.toml", core.toToml(JSON.stringify(exp)), "application/toml"));
  $("#save-json").addEventListener("click", () => download("experiment.json", core.toJson(JSON.stringify(exp)), "application/json"));
  $("#share").addEventListener("click", share);
  $("#apply-file").addEventListener("click", applyFileText);
  $("#projector").addEventListener("change", (ev) => {
    document.body.classList.toggle("projector", ev.target.checked);
    localStorage.setItem("piezolab.projector", ev.target.checked ? "1" : "");
    if (current) showRun(current, current.exp);
    renderCompare();
  });
  $("#help-btn").addEventListener("click", () => $("#help").showModal());
  $("#teacher").addEventListener("click", teacherScenario);
  $("#every-law").addEventListener("click", everyLaw);
  $("#sw-run").addEventListener("click", () => sweep(false));
  $("#sw-models").addEventListener("click", () => sweep(true));
  $("#clear-kept").addEventListener("click", () => { kept.length = 0; renderCompare(); });
  $("#reset-zoom").addEventListener("click", () => plots.resetZoom());
  $("#pso-run").addEventListener("click", tune);
  $("#pso-stage").addEventListener("click", tuneOnStage);
  $("#pso-cancel").addEventListener("click", () => tuneJob && engine.cancel(tuneJob.id));
  $("#id-run").addEventListener("click", identify);
  $("#an-run").addEventListener("click", analyze);
  $("#id-csv").addEventListener("change", (ev) => { const f = ev.target.files?.[0]; if (f) identifyCsv(f); ev.target.value = ""; });
  setupTabs();
  setupKeys();
}

/** The "Connect to a stage" panel (stage.js): set up in boot. */
let stage = null;

async function boot() {
  if (localStorage.getItem("piezolab.projector")) {
    document.body.classList.add("projector");
    $("#projector").checked = true;
  }
  wire();
  stage = setupStage({
    core,
    status,
    experiment: () => clone(exp),
    isValid: () => valid !== null,
    stopLocal: stopAnim,
    plots,
    draw: (cols, n, t) => draw(cols, n, t),
    showRun,
    keep,
    labelOf,
    timeOf,
    showTab,
    cancelAutoRun: () => clearTimeout(autoTimer),
    tuneProgress: stageTuneProgress,
    tuneResult: stageTuneResult,
  });
  try {
    const shared = await decodeShare(location.hash);
    if (shared) exp = JSON.parse(core.toJson(shared));
  } catch (e) {
    status(`The share link could not be read: ${e.message}`, "error");
  }
  changed({ rerender: true });
  $("#version").textContent = `core ${core.version()}`;
  document.body.dataset.ready = "1";
  window.piezolab.readyMs = performance.now();
  features = await engine.call("features");
  if (!features.tune) unavailable($("#tune-out"), "PSO tuning (Sec. 4.4.3)");
  if (!features.identify) unavailable($("#ident-out"), "Identification (Sec. 2.3.2)");
  if (!features.analyze) unavailable($("#analysis-out"), "Closed-loop analysis (poles, Bode of W_c)");
  await runNow();
  await teacherScenario();
  setupLessons();
  document.body.dataset.booted = "1";
}

boot();
