// The tools' own fields (hit, sweep, Tune), checked where they are typed
// against core's specs (`fieldSpecs().hit`, `.sweep`, `.pso`), as the
// panels' fields are: a refusal sits at the field, in words, and the
// tool's button does not start with it.

import { checkValue, specHint } from "./specs.js";
import { $, app } from "./state.js";

/** The inputs of the page bound to a spec: id → [table, key]. */
const BOUND = {
  "#hit-amp": ["hit", "amplitude_um"],
  "#hit-dur": ["hit", "duration_s"],
  "#sw-peak": ["sweep", "peak_v"],
  "#sw-f": ["sweep", "frequency_hz"],
  "#sw-n": ["sweep", "cycles"],
  "#pso-pop": ["pso", "population"],
  "#pso-iter": ["pso", "iterations"],
  "#pso-seed": ["pso", "seed"],
};

const specOf = (sel) => {
  const [table, key] = BOUND[sel];
  return app.fieldSpecs?.[table]?.find((s) => s.name === key) ?? null;
};

/** The message slot after an input's label (made once). */
function slot(input) {
  let m = document.getElementById(`${input.id}-msg`);
  if (!m) {
    m = document.createElement("span");
    m.id = `${input.id}-msg`;
    m.className = "msg field-msg";
    m.setAttribute("role", "status");
    (input.closest("label") ?? input).after(m);
    input.setAttribute("aria-describedby", m.id);
  }
  return m;
}

/** Checks one bound input and says so at it: its value, or null when refused. */
export function checkInput(sel, extra = null) {
  const input = $(sel);
  const spec = specOf(sel);
  if (!spec) return Number(input.value);
  let { value, error } = checkValue(spec, input.value);
  if (!error && extra) error = extra(value);
  const m = slot(input);
  m.textContent = error ?? "";
  input.setAttribute("aria-invalid", error ? "true" : "false");
  input.closest("label")?.classList.toggle("has-error", Boolean(error));
  return error ? null : value;
}

/** Sets each bound input's range and hint from core's spec, and checks it as it is typed. */
export function bindToolFields() {
  for (const sel of Object.keys(BOUND)) {
    const input = $(sel);
    const spec = specOf(sel);
    if (!input || !spec) continue;
    const k = spec.kind;
    if (k.type === "int") {
      input.min = k.min;
      input.max = k.max;
      input.step = 1;
    }
    input.title = specHint(spec);
    input.addEventListener("input", () => checkInput(sel));
  }
}

/** The values of `sels` (bound inputs), or null when one is refused (each refusal at its field; the first focused). */
export function readInputs(sels) {
  const out = {};
  let first = null;
  for (const sel of sels) {
    const v = checkInput(sel);
    if (v === null) first ??= sel;
    out[sel] = v;
  }
  if (first) {
    $(first).focus();
    return null;
  }
  return out;
}
