// The lab's worker: the core in WebAssembly, off the page's thread, so long
// runs, tuning and identification never freeze the page.
//
// Protocol (see js/engine.js for the page's side):
//   page → worker  {id, op, ...args}          one request
//   worker → page  {id, ok: true, value}      its answer (typed arrays transferred)
//                  {id, ok: false, error: {message, path}}   core's refusal
//                  {id, progress: {...}}      progress of a long request
//   page → worker  {op: "cancel", target: id} stops a chunked request between chunks
// Chunked requests (tuning, identification, long runs) yield to the event loop
// between chunks, so a cancel message is seen within one chunk.

//
// Two modules of one crate (web/, docs/wasm-size.md): `core`, the first
// module, runs (instant and animated, CSV, bench); the tools (tuning,
// identification, sweeps, analysis) are in the full module, which
// `tools()` loads on the first such request (or the `tools` request the
// page sends when their tab opens).

import init, * as core from "../pkg/piezolab_run.js";

// A panic in this worker's core: its line goes to the page (and is the
// message of the request that panicked, instead of "unreachable").
let panicLine = null;
function panicked(line) {
  panicLine = line;
  postMessage({ panic: line });
}

// Load the core, then warm it up (the first runs of a fresh module are
// slower while the engine compiles its hot paths).
const ready = init().then(() => {
  core.onPanic(panicked);
  const text = core.defaultExperiment();
  for (let i = 0; i < 5; i++) core.run(text).free();
});

let full = null;
/** The full module, loaded (once) on the first call. */
function tools() {
  full ??= import("../pkg/piezolab_web.js").then(async (m) => {
    await m.default();
    m.onPanic(panicked);
    return m;
  });
  return full;
}
const runs = new Map(); // runId → RunResult (kept for CSV export)
let nextRun = 1;
let session = null; // the animated run, if any
const cancelled = new Set();

function keep(result) {
  const id = nextRun++;
  runs.set(id, result);
  // Keep the last 32 runs; older ones free their wasm memory.
  for (const [k, r] of runs) {
    if (runs.size <= 32) break;
    r.free();
    runs.delete(k);
  }
  return id;
}

// The buffers of a columns object, to transfer instead of copy.
function buffers(cols) {
  const out = [cols.y_d.buffer, cols.y.buffer, cols.u.buffer, cols.e.buffer];
  for (const v of Object.values(cols.signals)) out.push(v.buffer);
  return out;
}

// A task boundary, so that a cancel posted by the page is seen. Not
// setTimeout(0): nested timers wait at least 4 ms from the fifth on, which
// was half of a 15-iteration swarm's time in the worker (issue 11). A
// message to the worker's own channel is a task of its own without a wait.
const selfChannel = new MessageChannel();
const resumes = [];
selfChannel.port1.onmessage = () => resumes.shift()?.();
const yieldNow = () =>
  new Promise((r) => {
    resumes.push(r);
    selfChannel.port2.postMessage(null);
  });

const ops = {
  // An instant run: summary, every column, wall time of the core's run.
  async run({ text }) {
    const t0 = performance.now();
    const r = core.run(text);
    const ms = performance.now() - t0;
    const summary = r.summary();
    const cols = r.columns();
    const runId = keep(r);
    return { value: { runId, summary, cols, ms }, transfer: buffers(cols) };
  },

  // Rows from..to of a kept run's CSV (the header with the first), as
  // UTF-8 bytes: the page assembles a long trace's export slice by slice.
  async csvRows({ runId, from, to }) {
    const r = runs.get(runId);
    if (!r) throw new Error("that run is no longer kept; run it again");
    const bytes = new TextEncoder().encode(r.csvRows(from, to));
    return { value: { bytes, rows: r.len() }, transfer: [bytes.buffer] };
  },

  async csv({ runId }) {
    const r = runs.get(runId);
    if (!r) throw new Error("that run is no longer kept; run it again");
    return { value: r.csv() };
  },

  // Wall time of instant runs of the same file, ms a run: `reps` runs timed
  // in batches of 10 (the worker's clock is coarse), median and best batch.
  async bench({ text, reps }) {
    const batches = [];
    let digest = "";
    for (let b = 0; b < Math.max(1, Math.round(reps / 10)); b++) {
      const t0 = performance.now();
      for (let i = 0; i < 10; i++) {
        const r = core.run(text);
        digest = r.digest();
        r.free();
      }
      batches.push((performance.now() - t0) / 10);
    }
    batches.sort((a, b) => a - b);
    return { value: { median_ms: batches[batches.length >> 1], min_ms: batches[0], reps: batches.length * 10, digest } };
  },

  async sessionStart({ text }) {
    if (session) session.free();
    session = new core.Session(text);
    return { value: { samples: session.len() } };
  },

  // Steps n samples, returns the new rows.
  async sessionStep({ n }) {
    if (!session) throw new Error("no animated run");
    const t0 = performance.now();
    const running = session.step(n);
    const cols = session.take();
    return { value: { running, k: session.k(), cols, ms: performance.now() - t0 }, transfer: buffers(cols) };
  },

  async sessionHit({ amplitude_um, duration_s }) {
    if (!session) throw new Error("no animated run");
    return { value: session.hit(amplitude_um, duration_s) };
  },

  async sessionFinish() {
    if (!session) throw new Error("no animated run");
    const r = session.finish();
    session = null;
    const summary = r.summary();
    const cols = r.columns();
    const runId = keep(r);
    return { value: { runId, summary, cols }, transfer: buffers(cols) };
  },

  // Loads the full module (a tool's tab opened): answers once it is ready.
  async tools() {
    await tools();
    return { value: null };
  },

  // PSO tuning, one iteration a task, so a cancel is seen between iterations.
  async tune({ text, options }, id) {
    const o = options ?? {};
    const t = new (await tools()).Tuner(text, o.population ?? 5, o.iterations ?? 15, o.objective ?? "itae", o.seed ?? 1, o.ranges ?? null);
    try {
      postMessage({ id, progress: { iteration: null, ranges: t.ranges() } });
      while (!t.done()) {
        if (cancelled.has(id)) return { value: t.result(true) };
        const p = t.step();
        postMessage({ id, progress: p });
        await yieldNow();
      }
      return { value: t.result(false) };
    } finally {
      t.free();
    }
  },

  async identify({ text, n, m, low_v, high_v, duration_s, seed }) {
    const r = (await tools()).identify(text, n, m, low_v, high_v, duration_s, seed);
    return { value: r, transfer: [r.u.buffer, r.y.buffer, r.y_model.buffer] };
  },

  async identifyCsv({ csv, n, m }) {
    const r = (await tools()).identifyCsv(csv, n, m);
    return { value: r, transfer: [r.u.buffer, r.y.buffer, r.y_model.buffer] };
  },

  // Open-loop sweeps of one stage per text (Fig. 1.2): {y: Float64Array} each.
  async sweep({ texts, u }) {
    const m = await tools();
    const ys = texts.map((t) => m.driveOpenLoop(t, u));
    return { value: ys, transfer: ys.map((y) => y.buffer) };
  },

  async analyze({ text, epsilon_um }) {
    return { value: (await tools()).analyze(text, epsilon_um ?? 0) };
  },

  // What the browser test uses to check that a panic reaches the page.
  async panicForTest({ message }) {
    core.panicForTest(message);
    return { value: null };
  },
};

onmessage = async (ev) => {
  const msg = ev.data;
  if (msg.op === "cancel") {
    cancelled.add(msg.target);
    return;
  }
  try {
    await ready;
    const f = ops[msg.op];
    if (!f) throw new Error(`unknown request ${msg.op}`);
    const { value, transfer } = await f(msg, msg.id);
    postMessage({ id: msg.id, ok: true, value }, transfer ?? []);
  } catch (e) {
    const message = panicLine ?? String(e?.message ?? e);
    panicLine = null;
    postMessage({ id: msg.id, ok: false, error: { message, path: e?.path ?? null } });
  } finally {
    cancelled.delete(msg.id);
  }
};
