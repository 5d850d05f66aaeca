// The panels: stage, reference, controller and run fields built from core's
// specs (`fieldSpecs()`, the laws' `params`), every edit validated by core,
// its refusals and warnings at the field they name.

import { el, field, showMessage, setPath } from "./form.js";
import { tools, toolsAsked } from "./engine.js";
import { checkValue, fieldDefault, fieldOptions, messageTarget, plainMessage, referenceSpecs } from "./specs.js";
import { $, app, clone, law, status } from "./state.js";
import { runNow } from "./runs.js";
import { saveExperiment } from "./store.js";

// In this module, not share.js: share.js stays free of the wasm so that
// its unit tests run before the wasm build.
/**
 * Reads a reference CSV by core's reader (the rules of `hw-bridge run`; in
 * the full module): one column, or `t_s,y_d_um` stepping by the run's
 * sample time `ts` (s). Throws core's refusal (`path` "reference.file"),
 * naming `name` and the line.
 */
async function parseReferenceCsv(text, ts, name = "") {
  return Array.from((await tools()).referenceCsv(text, ts, name));
}

function reg(f) {
  app.fields.set(f.dataset.path, f);
  return f;
}

/** Sets `path` of the experiment to the field's value, revalidates (and re-renders). */
function onSet(path, rerender = false) {
  return (v) => {
    setPath(app.exp, path, v);
    // A controller parameter changed while this page drives a run on the
    // stage goes to that run too, live (validated there by the law's
    // ParamSpec; the stage panel says how it was taken).
    const key = path.startsWith("controller.") ? path.slice("controller.".length) : null;
    if (key && !key.includes(".") && typeof v === "number" && app.stage?.drivingLive()) app.stage.setParam(key, v);
    changed({ rerender });
  };
}

/** The field of a spec (a law's ParamSpec or a table's FieldSpec) at `path`. */
function specField(spec, path, value, rerender = false, derivedText = undefined) {
  const { parse, ...o } = fieldOptions(spec, value, derivedText);
  const set = onSet(path, rerender);
  const numeric = spec.kind.type === "real" || spec.kind.type === "int";
  // The field says what core's reader would word as a parser's type error
  // (empty, not a number, not a whole number, a negative count); a real
  // number off its range is core's to refuse, with its equation.
  const check = numeric
    ? (t) => {
        const { error } = checkValue(spec, t);
        const finite = t.trim() !== "" && Number.isFinite(Number(t));
        return error && !(spec.kind.type === "real" && finite) ? error : null;
      }
    : undefined;
  return reg(field({ ...o, path, check, onChange: (v) => set(parse(v)) }));
}

/** The fields of one of the stage's model sub-tables (`fieldSpecs().hysteresis[i]`, `.creep`), from core's specs. */
function modelFields({ table, fields }, current) {
  return el("div", { class: "sub" }, fields.map((spec) => specField(spec, `stage.${table}.${spec.name}`, current?.[spec.name], false, "derived")));
}

function renderStage() {
  const s = app.exp.stage;
  const box = $("#stage-fields");
  box.replaceChildren();
  for (const spec of app.fieldSpecs.stage) {
    const path = `stage.${spec.name}`;
    if (spec.kind.type === "other") {
      if (spec.name === "model" && (s.preset ?? fieldDefault(app.fieldSpecs.stage, "preset")) === "nominal") box.append(specField(spec, path, s.model, true));
      continue;
    }
    const structural = spec.kind.type === "choice" || spec.kind.type === "bool";
    box.append(specField(spec, path, s[spec.name], structural));
    // The chosen model's parameters (core names the table of each model).
    const model = spec.name === "hysteresis" && app.fieldSpecs.hysteresis.find((m) => m.kind === s.hysteresis);
    if (model) box.append(modelFields(model, s[model.table]));
    if (spec.name === "creep" && s.creep === true) box.append(modelFields(app.fieldSpecs.creep, s[app.fieldSpecs.creep.table]));
  }
  box.append(forcesBox(s));
}

/** External forces (Sec. 2.6.3, 3.5.6): one fieldset each, with add and remove. */
function forcesBox(s) {
  const forces = el("div", { class: "forces" }, el("h3", { text: "External forces" }));
  (s.disturbance ?? []).forEach((d, i) => {
    const p = `stage.disturbance.${i}`;
    const row = el("fieldset", { class: "force" }, el("legend", { text: `${d.kind} #${i + 1}` }));
    for (const spec of app.fieldSpecs.disturbance) {
      // A force's width and frequency only mean something for its kind.
      if (spec.name === "duration_s" && d.kind !== "impulse") continue;
      if (spec.name === "frequency_hz" && d.kind !== "sine") continue;
      row.append(specField(spec, `${p}.${spec.name}`, d[spec.name], spec.name === "kind"));
    }
    const remove = () => {
      s.disturbance.splice(i, 1);
      if (!s.disturbance.length) delete s.disturbance;
      changed({ rerender: true });
    };
    row.append(el("button", { type: "button", class: "small", onclick: remove, text: "Remove" }));
    forces.append(row);
  });
  const kinds = app.choices.disturbances.map((d) => d.kind);
  const kindSel = el("select", { "aria-label": "kind of force to add" }, kinds.map((k) => el("option", { value: k, text: k })));
  const add = () => {
    s.disturbance = s.disturbance ?? [];
    s.disturbance.push(clone(app.choices.disturbances.find((d) => d.kind === kindSel.value)));
    changed({ rerender: true });
  };
  forces.append(el("div", { class: "row" }, kindSel, el("button", { type: "button", class: "small", text: "Add force", onclick: add })));
  return forces;
}

function renderReference() {
  const r = app.exp.reference;
  const box = $("#reference-fields");
  const kinds = app.fieldSpecs.reference.map(([k]) => k);
  const pick = (k) => {
    app.exp.reference = clone(app.choices.references.find((x) => x.kind === k));
    changed({ rerender: true });
  };
  box.replaceChildren(reg(field({ path: "reference.kind", label: "kind", type: "select", value: r.kind, options: kinds, onChange: pick })));
  const specs = referenceSpecs(app.fieldSpecs, r.kind) ?? [];
  for (const spec of specs) {
    const path = `reference.${spec.name}`;
    const v = r[spec.name];
    if (spec.name === "values_um" && Array.isArray(v)) {
      const many = v.length > 200;
      const placeholder = many ? `${v.length} values from a file` : "";
      const value = many ? undefined : v;
      box.append(reg(field({ path, label: `values (${v.length} samples)`, unit: spec.unit, type: "json", value, placeholder, onChange: onSet(path, true) })));
    } else if (spec.name === "component" && Array.isArray(v)) {
      box.append(componentsBox(path, v));
    } else if (spec.kind.type !== "other" || v !== undefined) {
      box.append(specField(spec, path, v, spec.kind.type === "other"));
    }
  }
  // A key core has no spec for (it refuses it): shown as text, to be fixed or removed.
  for (const [k, v] of Object.entries(r)) {
    if (k !== "kind" && !specs.some((s) => s.name === k)) box.append(reg(field({ path: `reference.${k}`, label: k, type: "json", value: v, onChange: onSet(`reference.${k}`, true) })));
  }
  box.append(referenceUpload());
}

/** A multisine's [[reference.component]]: one small fieldset each, with add and remove. */
function componentsBox(path, list) {
  const box = el("div", { class: "forces" }, el("h3", { text: "component" }));
  list.forEach((item, i) => {
    const fs = el("fieldset", { class: "force" }, el("legend", { text: `component ${i + 1}` }));
    for (const spec of app.fieldSpecs.component) fs.append(specField(spec, `${path}.${i}.${spec.name}`, item[spec.name]));
    const remove = () => {
      list.splice(i, 1);
      changed({ rerender: true });
    };
    fs.append(el("button", { type: "button", class: "small", text: "Remove", disabled: list.length < 2, onclick: remove }));
    box.append(fs);
  });
  const add = () => {
    list.push(clone(list[list.length - 1]));
    changed({ rerender: true });
  };
  box.append(el("button", { type: "button", class: "small", text: "Add a component", onclick: add }));
  return box;
}

function referenceUpload() {
  const file = el("input", { type: "file", accept: ".csv,text/csv,text/plain", id: "ref-csv", class: "visually-hidden" });
  file.addEventListener("change", async () => {
    const f = file.files?.[0];
    if (!f) return;
    try {
      const values = await parseReferenceCsv(await f.text(), app.exp.run.sample_time_s, f.name);
      app.exp.reference = { kind: "samples", values_um: values };
      status(`Reference: ${values.length} samples from ${f.name}`);
      changed({ rerender: true });
    } catch (e) {
      status(`${f.name}: ${e.message}`, "error");
    }
  });
  const key = (e) => {
    if (e.key === "Enter" || e.key === " ") {
      e.preventDefault();
      file.click();
    }
  };
  return el(
    "div",
    { class: "row" },
    file,
    el("label", { for: "ref-csv", class: "button small", tabindex: 0, onkeydown: key, text: "Upload a reference CSV…" }),
    el("span", { class: "hint", text: "one column, or t_s,y_d_um" }),
  );
}

function renderController() {
  const c = app.exp.controller;
  const l = law(c.kind);
  const box = $("#controller-fields");
  const pick = (kind) => {
    app.exp.controller = defaultsOf(kind);
    changed({ rerender: true });
  };
  const options = app.laws.map((x) => ({ value: x.kind, label: `${x.title} ${x.equations}` }));
  box.replaceChildren(reg(field({ path: "controller.kind", label: "Law", type: "select", value: c.kind, options, onChange: pick })));
  if (!l) return;
  box.append(el("p", { class: "eq" }, el("strong", { text: l.title }), ` — thesis ${l.equations}`));
  for (const spec of l.params) box.append(specField(spec, `controller.${spec.name}`, c[spec.name]));
  if (l.signals.length) box.append(el("p", { class: "hint", text: `Plots its own signals: ${l.signals.join(", ")}` }));
}

/**
 * A law's table as a new choice writes it: `{kind}` alone. The fields show
 * every default; a key is written only when the user sets it, so the file
 * says what was chosen and core applies its defaults (some parameters, such
 * as PID's feedforward_model, may only be given together with another).
 */
export function defaultsOf(kind) {
  return { kind };
}

function renderRun() {
  const r = app.exp.run ?? {};
  $("#run-fields").replaceChildren(...app.fieldSpecs.run.map((spec) => specField(spec, `run.${spec.name}`, r[spec.name])));
}

function renderAll() {
  app.fields.clear();
  renderStage();
  renderReference();
  renderController();
  renderRun();
}

/** The experiment changed: re-render (if asked), validate, run on every change, show the file. */
export function changed({ rerender = false } = {}) {
  if (rerender) {
    // The panels are rebuilt: the field that had the focus (the law picked
    // with the arrow keys, a kind of reference) has it again.
    const at = document.activeElement?.closest?.(".field")?.dataset.path;
    renderAll();
    if (at) app.fields.get(at)?.input?.focus();
  }
  validateNow();
  saveExperiment(JSON.stringify(app.exp));
  // The animation goes on with the experiment it started with: say so, so
  // an edit is not taken for what is on screen.
  if (app.anim && app.valid) status("Edited: the animation on screen is still the experiment as it started. Run (R) or Animate (A) again to see the edit.", "warning");
  // "Run on every change": a 2 s run costs about a millisecond, so the plots
  // follow the panels (not during an animation, nor for a long experiment).
  if (app.valid && !app.anim && !app.stage?.busy() && $("#auto").checked && document.body.dataset.booted && app.valid.samples <= 200000) {
    clearTimeout(app.autoTimer);
    app.autoTimer = setTimeout(runNow, 30);
  }
  showFile();
}

/**
 * The experiment as TOML in the file box. TOML is written by the full
 * module: while the box is closed and nothing loaded that module, the box
 * is filled when it opens (main.js listens to its toggle), so the page's
 * start needs only the first module.
 */
export function showFile() {
  const fileView = $("#file-text");
  if (!fileView.closest("details")?.open && !toolsAsked()) return;
  const text = JSON.stringify(app.exp);
  tools().then(
    (t) => {
      // A later change wrote its own text already (or will).
      if (text !== JSON.stringify(app.exp)) return;
      try {
        fileView.value = t.toToml(text);
      } catch (e) {
        fileView.value = `# ${e.message}`;
      }
    },
    (e) => {
      fileView.value = `# the lab's full module did not load: ${e.message}`;
    },
  );
}

/** A message about `path`: at its field (or the nearest one above it), else in its panel. */
function showAt(path, text, kind) {
  const t = messageTarget(path, (p) => app.fields.has(p));
  if (t.field) showMessage(app.fields.get(t.field), { kind, text });
  else panelMsg(t.panel, text, kind);
}

/** Refuses the experiment: `text` at `path`'s field (or panel), in the banner and the status line. */
function refuse(path, text, banner = text) {
  app.valid = null;
  showAt(path, text, "error");
  $("#refusal").hidden = false;
  $("#refusal").textContent = `Refused: ${banner}`;
  setRunEnabled(false);
  status("The experiment is refused: see the message at the field", "error");
}

function validateNow() {
  for (const f of app.fields.values()) showMessage(f, null);
  for (const s of document.querySelectorAll(".panel-msg")) {
    s.textContent = "";
    s.dataset.kind = "";
  }
  // A value a field refused itself (empty, not a number, off its range) is
  // said in the spec's words at that field, before core reads the file.
  const local = [...app.fields.entries()].filter(([, f]) => f.localError);
  if (local.length) {
    for (const [p, f] of local.slice(1)) showAt(p, f.localError, "error");
    return refuse(local[0][0], local[0][1].localError, `${local[0][0]}: ${local[0][1].localError}`);
  }
  let v;
  try {
    v = app.core.validate(JSON.stringify(app.exp));
  } catch (e) {
    return refuse(e.path, plainMessage(e.message));
  }
  // The lab keeps a run's whole trace: a longer run is refused here, at its
  // duration, before Run (core's limit; hw-bridge streams longer runs).
  if (v.samples > v.max_trace_samples) {
    const why = `gives ${v.samples.toLocaleString("en")} samples; the lab keeps every sample of a run in memory, at most ${v.max_trace_samples.toLocaleString("en")}: shorten the run, or run it with hw-bridge run --csv (which streams)`;
    return refuse("run.duration_s", why, `run.duration_s ${why}`);
  }
  app.valid = v;
  // A guarantee warning goes to the key core says it is about.
  for (const w of v.warnings) showAt(w.path, `⚠ ${w.message}`, "warning");
  $("#refusal").hidden = true;
  setRunEnabled(true);
  if (!app.anim) status(`Ready: ${v.samples} samples at Ts = ${v.ts * 1e3} ms${v.warnings.length ? ` · ${v.warnings.length} guarantee warning(s)` : ""}`);
}

function panelMsg(section, text, kind) {
  const s = $(`#${section}-msg`) ?? $("#run-msg");
  s.textContent = text;
  s.dataset.kind = kind;
}

function setRunEnabled(on) {
  for (const b of document.querySelectorAll("[data-needs-valid]")) b.disabled = !on;
}
