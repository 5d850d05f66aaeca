// The page's side of the core: quick calls (registry, validation, JSON) in
// the page's own copy of the wasm, everything long in the worker.
//
// Two modules of one crate (web/, docs/wasm-size.md): `core` is the first
// module (pkg/piezolab_run.js: the specs, JSON in and out, validation, runs),
// which the page and the worker load at start; `tools()` is the full module
// (pkg/piezolab_web.js: every binding, with TOML, the stage link, the board,
// the reference CSV reader), loaded on its first use.

import init, * as core from "../pkg/piezolab_run.js";

export { core };

let onPanic = null;
let full = null;

/** Loads the page's copy of the first module; `panicked` gets a panic's line, in either module. */
export async function loadCore(panicked = null) {
  await init();
  onPanic = panicked;
  if (panicked) core.onPanic(panicked);
  return core;
}

/** The page's copy of the full module, loaded (once) on the first call. */
export function tools() {
  full ??= import("../pkg/piezolab_web.js").then(async (m) => {
    await m.default();
    if (onPanic) m.onPanic(onPanic);
    return m;
  });
  return full;
}

/** True once the full module was asked for (it loads, or has loaded). */
export function toolsAsked() {
  return full !== null;
}

/** A refusal from core, with the key path at fault. */
export class Refusal extends Error {
  constructor(message, path) {
    super(message);
    this.name = "Refusal";
    this.path = path ?? null;
  }
}

/**
 * The worker, as promises: `call(op, args, onProgress)` → value. `onPanic`
 * gets the line of a panic in the worker's core (the call that panicked is
 * refused with the same line).
 */
export class Engine {
  constructor({ onPanic = null } = {}) {
    this.worker = new Worker(new URL("./worker.js", import.meta.url), { type: "module" });
    this.pending = new Map();
    this.next = 1;
    this.worker.onmessage = (ev) => {
      const m = ev.data;
      if (m.panic !== undefined) {
        onPanic?.(m.panic);
        return;
      }
      const p = this.pending.get(m.id);
      if (!p) return;
      if (m.progress !== undefined) {
        p.onProgress?.(m.progress);
        return;
      }
      this.pending.delete(m.id);
      if (m.ok) p.resolve(m.value);
      else p.reject(new Refusal(m.error.message, m.error.path));
    };
    this.worker.onerror = (ev) => {
      ev.preventDefault();
      for (const p of this.pending.values()) p.reject(new Error(`worker failed: ${ev.message}`));
      this.pending.clear();
    };
  }

  /** Sends one request; the returned promise has an `id` for cancel(). */
  call(op, args = {}, onProgress = null) {
    const id = this.next++;
    const promise = new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject, onProgress });
    });
    promise.id = id;
    this.worker.postMessage({ id, op, ...args });
    return promise;
  }

  /** Asks the worker to stop a chunked request at its next chunk. */
  cancel(id) {
    this.worker.postMessage({ op: "cancel", target: id });
  }
}
