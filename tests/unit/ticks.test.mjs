// Axis ticks (www/js/format.js niceTicks, tickLabels) and the checks of a
// typed value against a spec (www/js/specs.js checkValue, plainMessage).

import { test } from "node:test";
import assert from "node:assert/strict";
import { niceTicks, tickLabels } from "../../www/js/format.js";
import { checkValue, plainMessage } from "../../www/js/specs.js";

test("the PSO convergence 5.4e-4 → 3.4e-4 reads in engineering notation, never 0.001 and 0", () => {
  const t = niceTicks(3.3e-4, 5.5e-4, 5);
  const l = tickLabels(t);
  assert.ok(t.length >= 3);
  assert.deepEqual(l, ["350e-6", "400e-6", "450e-6", "500e-6", "550e-6"]);
  assert.ok(!l.includes("0") && !l.includes("0.001"));
});

test("a small plot of −0.42…0.66 gets at least three ticks", () => {
  const t = niceTicks(-0.42, 0.66, 2);
  assert.ok(t.length >= 3, `${t}`);
  assert.deepEqual(tickLabels(t), ["-0.25", "0.00", "0.25", "0.50"]);
});

test("ticks: the finest nice step within the budget; labels with the decimals their step needs", () => {
  assert.deepEqual(niceTicks(0, 2, 5), [0, 0.5, 1, 1.5, 2]);
  assert.deepEqual(tickLabels([0, 0.5, 1, 1.5, 2]), ["0.0", "0.5", "1.0", "1.5", "2.0"]);
  assert.deepEqual(tickLabels([0.3, 0.305, 0.31]), ["0.300", "0.305", "0.310"]);
  assert.deepEqual(tickLabels([0, 5e5, 1e6]), ["0.0e6", "0.5e6", "1.0e6"]);
  assert.deepEqual(tickLabels([-1, -0, 1]), ["-1", "0", "1"]);
  assert.deepEqual(niceTicks(1, 1), [1]);
});

const real = { name: "duration_s", kind: { type: "real", default: 2, min: { type: "open", value: 0 }, max: { type: "none" } } };
const int = { name: "population", kind: { type: "int", default: 5, min: 1, max: 1000 } };

test("a typed value is checked in words, with the spec's range", () => {
  assert.deepEqual(checkValue(real, " 2.5 "), { value: 2.5 });
  assert.match(checkValue(real, "").error, /^empty: a number is needed, in \(0, ∞\)$/);
  assert.match(checkValue(real, "abc").error, /"abc" is not a number/);
  assert.match(checkValue(real, "0").error, /0 is outside \(0, ∞\)/);
  assert.match(checkValue(int, "-3").error, /-3 is outside 1\.\.1000/);
  assert.match(checkValue(int, "2.5").error, /not a whole number/);
  assert.deepEqual(checkValue(int, "1000"), { value: 1000 });
});

test("a parser's wording becomes what the key needs", () => {
  assert.equal(plainMessage('invalid type: string "", expected f64 at line 1 column 46'), "a number is needed here, not an empty field");
  assert.equal(plainMessage("invalid value: integer `-1`, expected u64 at line 1 column 109"), "a whole number ≥ 0 is needed here, not `-1`");
  assert.equal(plainMessage("controller.kp = -1: out of range"), "controller.kp = -1: out of range");
});
