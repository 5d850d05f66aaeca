// The lab's reading of core's specs (www/js/specs.js): units and kinds from
// the spec, messages at the nearest field, signals drawn as core says.

import { test } from "node:test";
import assert from "node:assert/strict";
import { fieldOptions, messageTarget, referenceSpecs, signalLayout, signalsOf, specHint } from "../../www/js/specs.js";

const real = (name, unit, extra = {}) => ({
  name,
  symbol: "",
  unit,
  equation: "",
  doc: "a doc",
  kind: { type: "real", default: 0, min: { type: "none" }, max: { type: "none" } },
  absent: "default",
  ...extra,
});

test("a field's unit is the spec's, whatever the key's suffix", () => {
  // The chirp's rates: a suffix test once read `_s` before `_per_s` and showed "s".
  assert.equal(fieldOptions(real("amplitude_rate_um_per_s", "µm/s"), 1).unit, "µm/s");
  assert.equal(fieldOptions(real("frequency_rate_hz_per_s", "Hz/s"), 1).unit, "Hz/s");
  assert.equal(fieldOptions(real("phase_rad", ""), 1).unit, undefined);
});

test("a given value shows, an absent one shows the default", () => {
  const s = real("at_s", "s", { kind: { type: "real", default: 0.01, min: { type: "closed", value: 0 }, max: { type: "none" } } });
  assert.equal(fieldOptions(s, 0.5).value, 0.5);
  assert.equal(fieldOptions(s, undefined).value, 0.01);
  assert.match(specHint(s), /^a doc · \[0, ∞\)$/);
});

test("a derived key is optional: empty means the preset's value", () => {
  const s = real("noise_um", "µm RMS", { absent: "derived" });
  const o = fieldOptions(s, undefined);
  assert.equal(o.optional, true);
  assert.equal(o.value, undefined);
  assert.equal(o.placeholder, "preset's");
  // A model table's derived key (from the stage's range) says so instead.
  assert.equal(fieldOptions(real("r_max_v", "V", { absent: "derived" }), undefined, "derived").placeholder, "derived");
});

test("a derived boolean is a three-way choice parsed back to true, false or absent", () => {
  const s = { ...real("creep", ""), kind: { type: "bool", default: true }, absent: "derived" };
  const o = fieldOptions(s, undefined);
  assert.equal(o.type, "select");
  assert.equal(o.value, "");
  assert.deepEqual(o.options.map((x) => x.value), ["", "true", "false"]);
  assert.equal(o.parse("true"), true);
  assert.equal(o.parse("false"), false);
  assert.equal(o.parse(""), undefined);
  assert.equal(fieldOptions(s, false).value, "false");
});

test("a choice offers core's options; a derived one also the preset's default", () => {
  const kind = { type: "choice", default: "ps1h80", options: ["ps1h80", "nominal"] };
  const plain = fieldOptions({ ...real("preset", ""), kind }, undefined);
  assert.deepEqual(plain.options, ["ps1h80", "nominal"]);
  assert.equal(plain.value, "ps1h80");
  const derived = fieldOptions({ ...real("hysteresis", ""), kind, absent: "derived" }, undefined);
  assert.equal(derived.options.length, 3);
  assert.equal(derived.value, "");
});

test("a law's parameter (no `absent`) reads as a table key with a default", () => {
  const kp = { name: "kp", symbol: "K_P", unit: "", equation: "(3.109)", doc: "gain", kind: { type: "real", default: 0.1, min: { type: "closed", value: 0 }, max: { type: "none" } } };
  const o = fieldOptions(kp, undefined);
  assert.equal(o.value, 0.1);
  assert.equal(o.symbol, "K_P");
  assert.equal(o.hint, "gain · [0, ∞) · (3.109)");
});

test("the reference specs of a kind, or null", () => {
  const specs = { reference: [["step", [real("to_um", "µm")]], ["sine", []]] };
  assert.equal(referenceSpecs(specs, "step")[0].name, "to_um");
  assert.equal(referenceSpecs(specs, "chirp"), null);
});

test("a message goes to its field, the nearest one above it, or its panel", () => {
  const fields = new Set(["controller.k_sw", "stage.disturbance.0.at_s", "reference.component"]);
  const has = (p) => fields.has(p);
  assert.deepEqual(messageTarget("controller.k_sw", has), { field: "controller.k_sw" });
  assert.deepEqual(messageTarget("stage.disturbance[0].at_s", has), { field: "stage.disturbance.0.at_s" });
  assert.deepEqual(messageTarget("reference.component[2].frequency_hz", has), { field: "reference.component" });
  assert.deepEqual(messageTarget("controller", has), { panel: "controller" });
  assert.deepEqual(messageTarget("controller.model", has), { panel: "controller" });
  assert.deepEqual(messageTarget("", has), { panel: "run" });
  assert.deepEqual(messageTarget(null, has), { panel: "run" });
});

const sig = (name, plot, unit = "µm", equation = "") => ({ name, symbol: "", unit, equation, doc: "d", plot });
const panel = (group) => ({ type: "panel", group });
const perLaw = {
  "ppf-dsmc": [sig("s", panel("s"), "", "(3.63)"), sig("mu", panel("mu")), sig("zone_upper", { type: "error-upper" }, "µm", "(3.50)–(3.61)"), sig("zone_lower", { type: "error-lower" })],
  "pseudo-mpc": [sig("r_1", panel("r")), sig("r_2", panel("r")), sig("p_hat", panel("p_hat")), sig("u_ff", panel("u_ff"), "V")],
  dsmc: [sig("s", panel("s"), "µm", "(3.1)"), sig("p_hat", panel("p_hat"))],
};
const byName = new Map([...signalsOf(perLaw, "ppf-dsmc"), ...signalsOf(perLaw, "pseudo-mpc")]);

test("a law's signals are its own: each law's s keeps its equation and unit", () => {
  assert.equal(signalsOf(perLaw, "dsmc").get("s").equation, "(3.1)");
  assert.equal(signalsOf(perLaw, "ppf-dsmc").get("s").equation, "(3.63)");
  assert.deepEqual(signalLayout(["s"], signalsOf(perLaw, "ppf-dsmc")).groups, [{ group: "s", members: ["s"], unit: "" }]);
  assert.deepEqual(signalLayout(["s"], signalsOf(perLaw, "dsmc")).groups, [{ group: "s", members: ["s"], unit: "µm" }]);
  assert.equal(signalsOf(perLaw, "no-such-law").size, 0);
});

test("the zone bounds go on the error panel, with core's equation", () => {
  const l = signalLayout(["s", "mu", "zone_upper", "zone_lower"], byName);
  assert.deepEqual(l.zone, { upper: "zone_upper", lower: "zone_lower", equation: "(3.50)–(3.61)" });
  assert.deepEqual(l.groups.map((g) => g.group), ["s", "mu"]);
});

test("a lone zone bound is not a zone: it gets its own panel", () => {
  const l = signalLayout(["s", "zone_upper"], byName);
  assert.equal(l.zone, null);
  assert.deepEqual(l.groups.map((g) => g.members), [["s"], ["zone_upper"]]);
});

test("a family shares one panel; a panel's unit is its members' when they agree", () => {
  const l = signalLayout(["r_1", "r_2", "p_hat", "u_ff"], byName);
  assert.deepEqual(l.groups, [
    { group: "r", members: ["r_1", "r_2"], unit: "µm" },
    { group: "p_hat", members: ["p_hat"], unit: "µm" },
    { group: "u_ff", members: ["u_ff"], unit: "V" },
  ]);
});

test("a signal without a spec still gets a panel of its own", () => {
  const l = signalLayout(["brand_new"], byName);
  assert.deepEqual(l.groups, [{ group: "brand_new", members: ["brand_new"], unit: "" }]);
});
