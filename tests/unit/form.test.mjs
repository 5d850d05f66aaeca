// Paths and ranges of the form helpers (www/js/form.js).

import { test } from "node:test";
import assert from "node:assert/strict";
import { getPath, normPath, rangeText, setPath } from "../../www/js/form.js";

test("core's bracket paths are the panels' dotted ones", () => {
  assert.equal(normPath("stage.disturbance[0].at_s"), "stage.disturbance.0.at_s");
  assert.equal(normPath(undefined), "");
});

test("set and get a path; undefined deletes the key", () => {
  const o = { stage: {} };
  setPath(o, "stage.disturbance.0.at_s", 1.5);
  assert.equal(getPath(o, "stage.disturbance[0].at_s"), 1.5);
  setPath(o, "stage.noise_um", 0.1);
  setPath(o, "stage.noise_um", undefined);
  assert.ok(!("noise_um" in o.stage));
  assert.equal(getPath(o, "reference.kind"), undefined);
});

test("range text of a spec's bounds", () => {
  const b = (type, value) => ({ type, value });
  assert.equal(rangeText({ type: "real", min: b("open", 0), max: b("open", 1) }), "(0, 1)");
  assert.equal(rangeText({ type: "real", min: b("closed", 0), max: { type: "none" } }), "[0, ∞)");
  assert.equal(rangeText({ type: "int", min: 1, max: 20 }), "1..20");
  assert.equal(rangeText({ type: "bool", default: true }), "");
});
