// What the lab takes from core's specs: a field's arguments (unit, label,
// range, default), where a refusal or warning goes, how a run's signals are
// drawn. Core declares each fact once (params.rs: ParamSpec, FieldSpec,
// SignalSpec); nothing here guesses from a key's or a signal's name.
// Pure functions, no DOM: tested with `node --test` (tests/unit/).

import { normPath, rangeText } from "./form.js";

/** A spec's hint: its doc, its range, its equation. */
export function specHint(spec) {
  const range = rangeText(spec.kind);
  return `${spec.doc}${range ? ` · ${range}` : ""}${spec.equation ? ` · ${spec.equation}` : ""}`;
}

const PRESETS = { value: "", label: "preset's default" };

/**
 * The `field()` arguments of a controller parameter or a fixed table's key
 * (without `path` and `onChange`), with `parse`: the field's value → the
 * experiment's. `absent: "derived"` (a value derived elsewhere applies when
 * the key is absent: the preset's, on the stage's fields) gives an optional
 * field whose empty state says `derivedText` (a choice offers "preset's
 * default"); the spec's doc says what it derives from.
 */
export function fieldOptions(spec, value, derivedText = "preset's") {
  const k = spec.kind;
  const derived = spec.absent === "derived";
  const o = {
    label: spec.name,
    symbol: spec.symbol && spec.symbol !== spec.name ? spec.symbol : undefined,
    unit: spec.unit || undefined,
    hint: specHint(spec),
    parse: (v) => v,
  };
  switch (k.type) {
    case "real":
      return derived ? { ...o, value, optional: true, placeholder: derivedText, step: "any" } : { ...o, value: value ?? k.default, step: "any" };
    case "int":
      return { ...o, type: "int", value: value ?? k.default, min: k.min, max: k.max };
    case "bool":
      if (!derived) return { ...o, type: "bool", value: value ?? k.default };
      return {
        ...o,
        type: "select",
        value: value === undefined ? "" : String(value),
        options: [PRESETS, { value: "true", label: "on" }, { value: "false", label: "off" }],
        parse: (v) => (v === "" || v === undefined ? undefined : v === "true"),
      };
    case "choice":
      return derived ? { ...o, type: "select", value: value ?? "", optional: true, options: [PRESETS, ...k.options] } : { ...o, type: "select", value: value ?? k.default, options: k.options };
    default:
      return { ...o, type: "json", value, optional: true, placeholder: "default" };
  }
}

/** The default of the key `name` among a table's specs (e.g. the stage's preset), or undefined. */
export function fieldDefault(fields, name) {
  return fields.find((s) => s.name === name)?.kind.default;
}

/** The specs of a reference kind (`fieldSpecs().reference`), or null. */
export function referenceSpecs(fieldSpecs, kind) {
  return fieldSpecs.reference.find(([k]) => k === kind)?.[1] ?? null;
}

/**
 * Where a message about `path` goes: `{field}` the nearest field on the
 * panels at or above the path (`has(path)` says whether there is one), or
 * `{panel}` the section the path starts with.
 */
export function messageTarget(path, has) {
  let p = normPath(path);
  const section = p.split(".")[0];
  while (p) {
    if (has(p)) return { field: p };
    p = p.includes(".") ? p.slice(0, p.lastIndexOf(".")) : "";
  }
  return { panel: section || "run" };
}

/**
 * The signal specs of the law `kind` (from `signalSpecs()`, every law's) as
 * a map by name: a law's own `s` (its sliding variable) has its own
 * equation and unit, so the lookup is per law.
 */
export function signalsOf(perLaw, kind) {
  return new Map((perLaw?.[kind] ?? []).map((s) => [s.name, s]));
}

/**
 * How a run's signals are drawn: `zone` ({upper, lower, equation}) when both
 * bounds of the prescribed performance zone are there (they go on the error
 * panel), and the other signals in `groups` ({group, members, unit}), one
 * small panel each, in the order the signals come. `byName`: signalsOf.
 */
export function signalLayout(names, byName) {
  const spec = (n) => byName.get(n) ?? { name: n, unit: "", equation: "", plot: { type: "panel", group: n } };
  const upper = names.find((n) => spec(n).plot.type === "error-upper");
  const lower = names.find((n) => spec(n).plot.type === "error-lower");
  const zone = upper && lower ? { upper, lower, equation: spec(upper).equation } : null;
  const groups = new Map();
  for (const n of names) {
    if (zone && (n === upper || n === lower)) continue;
    const p = spec(n).plot;
    const g = p.type === "panel" ? p.group : n;
    if (!groups.has(g)) groups.set(g, []);
    groups.get(g).push(n);
  }
  return {
    zone,
    groups: [...groups].map(([group, members]) => {
      const units = new Set(members.map((m) => spec(m).unit));
      return { group, members, unit: units.size === 1 ? [...units][0] : "" };
    }),
  };
}

/**
 * A typed value checked against a spec, as the field shows it: `{value}`
 * (a number, or the option) or `{error}` in words a student reads: what is
 * needed and the spec's range. `text`: what the field holds.
 */
export function checkValue(spec, text) {
  const k = spec.kind;
  const t = String(text ?? "").trim();
  if (k.type === "choice") return k.options.includes(t) ? { value: t } : { error: `choose one of ${k.options.join(", ")}` };
  if (k.type !== "real" && k.type !== "int") return { value: t };
  const range = rangeText(k);
  const needs = k.type === "int" ? "a whole number" : "a number";
  if (t === "") return { error: `empty: ${needs} is needed${range ? `, in ${range}` : ""}` };
  const v = Number(t);
  if (!Number.isFinite(v)) return { error: `"${t}" is not ${needs}${range ? `; allowed ${range}` : ""}` };
  if (k.type === "int") {
    if (!Number.isInteger(v)) return { error: `${t} is not a whole number${range ? `; allowed ${range}` : ""}` };
    if (v < k.min || v > k.max) return { error: `${t} is outside ${range}` };
    return { value: v };
  }
  const ok = (b, cmp) => b.type === "none" || (b.type === "open" ? cmp(v, b.value, false) : cmp(v, b.value, true));
  const above = ok(k.min, (x, b, eq) => (eq ? x >= b : x > b));
  const below = ok(k.max, (x, b, eq) => (eq ? x <= b : x < b));
  if (!above || !below) return { error: `${t} is outside ${range}` };
  return { value: v };
}

/**
 * A refusal's text without a parser's wording: serde's "invalid type:
 * string \"\", expected f64 at line 1 column 46" becomes what the key needs.
 */
export function plainMessage(message) {
  const m = /invalid (?:type|value): (.*?), expected (.*?)(?: at line \d+ column \d+)?$/.exec(message ?? "");
  if (!m) return String(message ?? "").replace(/ at line \d+ column \d+$/, "");
  const what = { f64: "a number", f32: "a number", u64: "a whole number ≥ 0", u32: "a whole number ≥ 0", usize: "a whole number ≥ 0", i64: "a whole number", bool: "on or off", "a boolean": "on or off" }[m[2]] ?? m[2];
  const got = m[1] === 'string ""' ? "an empty field" : m[1].replace(/^integer /, "").replace(/^floating point /, "").replace(/^string /, "");
  return `${what} is needed here, not ${got}`;
}
