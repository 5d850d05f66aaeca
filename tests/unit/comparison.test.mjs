// What Compare computes about its kept runs (www/js/comparison.js): labels
// from what differs, one copy of a run, colours past eight, the references
// that differ, the display copy of a long run, tables on one time axis.

import { test } from "node:test";
import assert from "node:assert/strict";
import { alignTables, canonical, diffLabels, displayCopy, freeColor, PALETTE, referenceGroups, runKey, runLabels } from "../../www/js/comparison.js";

const pid = { kind: "pid", params: [{ name: "kp", kind: { default: 0.1 } }, { name: "ki", kind: { default: 0.75 } }, { name: "kd", kind: { default: 1 } }] };
const ppf = { kind: "ppf-dsmc", params: [{ name: "lambda", kind: { default: 0.5 } }] };
const law = (k) => ({ pid, "ppf-dsmc": ppf })[k];
const fallback = (r) => `${r.exp.controller.kind} (first parameters)`;
const sine = (f) => ({ run: { duration_s: 2 }, reference: { kind: "sine", amplitude_um: 4, frequency_hz: f }, stage: { preset: "ps1h80" }, controller: { kind: "pid" } });

test("runs that differ only in the reference's frequency are labelled by it (lesson 3's 1, 10, 20 Hz)", () => {
  const runs = [1, 10, 20].map((f) => ({ exp: sine(f) }));
  assert.deepEqual(diffLabels(runs, law, fallback), ["frequency_hz=1", "frequency_hz=10", "frequency_hz=20"]);
});

test("a parameter set in one run and left at its default in the other differs only if the values do", () => {
  const a = { exp: sine(1) };
  const b = { exp: { ...sine(1), controller: { kind: "pid", kp: 0.1 } } };
  const c = { exp: { ...sine(1), controller: { kind: "pid", kp: 0.3 } } };
  assert.deepEqual(diffLabels([a, b, c], law, fallback), ["kp=0.1", "kp=0.1", "kp=0.3"]);
});

test("different laws are named; their own parameters are not compared across laws", () => {
  const runs = [{ exp: sine(1) }, { exp: { ...sine(1), controller: { kind: "ppf-dsmc" } } }];
  assert.deepEqual(diffLabels(runs, law, fallback), ["pid", "ppf-dsmc"]);
});

test("a stage run beside a simulated one says where each ran", () => {
  const runs = [{ exp: sine(1) }, { exp: sine(1), stage: { run: 3, backend: "emulated" } }];
  assert.deepEqual(diffLabels(runs, law, fallback), ["pid · simulated", "pid · stage run 3"]);
});

test("one run gets the fallback label; many differences end in +N more", () => {
  assert.deepEqual(diffLabels([{ exp: sine(1) }], law, fallback), ["pid (first parameters)"]);
  const e = (x) => ({ ...sine(x), run: { duration_s: x }, stage: { preset: "ps1h80", noise_um: x }, controller: { kind: "pid", kp: x } });
  assert.deepEqual(diffLabels([{ exp: e(1) }, { exp: e(2) }], law, fallback), ["duration_s=1, frequency_hz=1, stage.noise_um=1, +1 more", "duration_s=2, frequency_hz=2, stage.noise_um=2, +1 more"]);
});

test("names: a user's name wins, repeats get #2", () => {
  const runs = [{ exp: sine(1), name: "slow" }, { exp: sine(10), name: "slow" }, { exp: sine(20) }];
  assert.deepEqual(runLabels(runs, law, fallback), ["slow", "slow #2", "frequency_hz=20"]);
});

test("the same experiment is one run, whatever its keys' order", () => {
  const a = { controller: { kind: "pid", kp: 1 }, run: { duration_s: 2 } };
  const b = { run: { duration_s: 2 }, controller: { kp: 1, kind: "pid" } };
  assert.equal(runKey({ exp: a }), runKey({ exp: b }));
  assert.notEqual(runKey({ exp: a }), runKey({ exp: { ...a, run: { duration_s: 3 } } }));
  assert.notEqual(runKey({ exp: a }), runKey({ exp: a, stage: { run: 1, backend: "x" } }));
  assert.equal(canonical({ b: 1, a: [1, { d: 2, c: 3 }] }), '{"a":[1,{"c":3,"d":2}],"b":1}');
});

test("colours stay distinct past eight runs, and a freed colour is used again", () => {
  const used = [];
  for (let i = 0; i < 40; i++) used.push(freeColor(used));
  assert.equal(new Set(used).size, 40);
  assert.deepEqual(used.slice(0, PALETTE.length), PALETTE);
  assert.equal(freeColor(used.filter((c) => c !== PALETTE[3])), PALETTE[3]);
});

test("runs are grouped by their reference", () => {
  const runs = [{ exp: sine(1), summary: { samples: 4 } }, { exp: sine(10), summary: { samples: 4 } }, { exp: sine(1), summary: { samples: 4 } }];
  assert.deepEqual(referenceGroups(runs), [[0, 2], [1]]);
});

test("a long run keeps a min/max envelope that holds every peak; a short one every sample", () => {
  const n = 1_000_000;
  const y = new Float64Array(n);
  y[123_457] = 5;
  y[654_321] = -7;
  const cols = { ts: 0.001, y_d: new Float64Array(n), y, e: y };
  const d = displayCopy(cols, n);
  assert.ok(d.decimated && d.t.length <= 4000 && d.y.length === d.t.length);
  assert.equal(Math.max(...d.y), 5);
  assert.equal(Math.min(...d.e), -7);
  const s = displayCopy({ ts: 0.5, y_d: new Float64Array(3), y: Float64Array.of(1, 2, 3), e: new Float64Array(3) }, 3);
  assert.deepEqual([...s.t], [0, 0.5, 1]);
  assert.deepEqual([...s.y], [1, 2, 3]);
  assert.notEqual(s.y.buffer, y.buffer);
});

test("tables on different time axes share one, with nulls where a table has no sample", () => {
  const a = { t: Float64Array.of(0, 1, 2), cols: [[10, 11, 12]] };
  const b = { t: Float64Array.of(0, 2, 4), cols: [[20, 22, 24]] };
  const { t, cols } = alignTables([a, b]);
  assert.deepEqual([...t], [0, 1, 2, 4]);
  assert.deepEqual(cols, [[10, 11, 12, null], [20, null, 22, 24]]);
  const same = alignTables([a, { t: Float64Array.of(0, 1, 2), cols: [[1, 2, 3]] }]);
  assert.equal(same.t, a.t);
});
