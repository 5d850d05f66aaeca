// The lab's small computations (www/js/measures.js, www/js/format.js).

import { test } from "node:test";
import assert from "node:assert/strict";
import { fpsOf, labelOf, sweepInput, timeOf } from "../../www/js/measures.js";
import { fmt } from "../../www/js/format.js";

test("fmt: 4 significant digits, exponents only far from 1, a dash for none", () => {
  assert.equal(fmt(0.123456), "0.1235");
  assert.equal(fmt(1234567), "1.235e+6");
  assert.equal(fmt(0.0001234), "1.234e-4");
  assert.equal(fmt(0), "0");
  assert.equal(fmt(null), "–");
  assert.equal(fmt(NaN), "NaN");
  assert.equal(fmt(2.5, 3), "2.5");
});

const pid = { kind: "pid", params: [{ name: "kp", kind: { default: 0.1 } }, { name: "ki", kind: { default: 0.2 } }, { name: "kd", kind: { default: 0 } }, { name: "n", kind: { default: 3 } }, { name: "model", kind: { type: "other" } }] };

test("a run's label: the law and its first three numeric parameters, given or default", () => {
  assert.equal(labelOf({ controller: { kind: "pid", kp: 0.31234 } }, pid), "pid (kp=0.312, ki=0.2, kd=0)");
  assert.equal(labelOf({ controller: { kind: "mystery" } }, undefined), "mystery");
});

test("a time axis of n samples of ts", () => {
  const t = timeOf(4, 0.5);
  assert.deepEqual([...t], [0, 0.5, 1, 1.5]);
  assert.equal(timeOf(0, 1).length, 0);
});

test("frame rates: overall and with 100k points on screen", () => {
  const frames = [0, 1, 2, 3, 4].map((i) => ({ at: i * 20, k: i * 50000, drawMs: i }));
  const f = fpsOf(frames);
  assert.equal(f.frames, 5);
  assert.equal(f.fps, 50); // 4 intervals in 80 ms
  assert.equal(f.frames100k, 3); // k = 100k, 150k, 200k
  assert.equal(f.fps100k, 50);
  assert.equal(f.drawMsMax, 4);
  assert.equal(f.drawMsMean100k, 3);
  assert.equal(fpsOf([]).fps, 0);
  assert.equal(fpsOf([]).drawMsMean100k, null);
});

test("the sweep input: raised cosines of the peak, shrinking when asked", () => {
  const ts = 0.001;
  const u = sweepInput({ peak: 10, f: 10, cycles: 2, shrink: false }, ts);
  assert.equal(u.length, 200);
  assert.equal(u[0], 0);
  assert.ok(Math.abs(u[50] - 10) < 1e-9, "the peak at half a period");
  assert.ok(Math.abs(u[150] - 10) < 1e-9, "every cycle reaches it");
  const s = sweepInput({ peak: 10, f: 10, cycles: 2, shrink: true }, ts);
  assert.ok(Math.abs(s[150] - 5) < 1e-9, "the second of two cycles at half the peak");
  assert.ok(Math.min(...s) >= 0 && Math.max(...s) <= 10 + 1e-12, "within [0, peak]");
  assert.equal(sweepInput({ peak: 1, f: 1e-9, cycles: 1, shrink: false }, 1e-3).length, 2_000_000, "capped");
  assert.equal(sweepInput({ peak: 1, f: 10, cycles: 0, shrink: false }, ts).length, 100, "at least one cycle");
});
