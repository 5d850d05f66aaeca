// What Compare computes about its kept runs, without the DOM (tested with
// `node --test`, tests/unit/comparison.test.mjs): a label per run from what
// differs between the kept runs, whether a run is already kept, a colour no
// kept run has, which references differ, and the display copy of a run's
// columns (a min/max envelope past a few thousand samples).

import { fmt } from "./format.js";

/**
 * The experiment as flat `path → value text` pairs: the controller's
 * parameters with the law's defaults filled in (`law(kind)`: the registry
 * entry) under `controller.<kind>.<name>`, so a parameter of two runs of
 * the same law compares whether it was set or left at its default; the
 * other tables leaf by leaf (arrays as one value).
 */
export function flatten(e, law) {
  const out = new Map();
  const walk = (prefix, o) => {
    for (const [k, v] of Object.entries(o ?? {})) {
      const p = prefix ? `${prefix}.${k}` : k;
      if (v !== null && typeof v === "object" && !Array.isArray(v)) walk(p, v);
      else out.set(p, v);
    }
  };
  for (const [k, v] of Object.entries(e ?? {})) if (k !== "controller") walk(k, v);
  const c = e?.controller ?? {};
  out.set("controller.kind", c.kind);
  const l = law?.(c.kind);
  const names = new Set([...(l?.params ?? []).map((p) => p.name), ...Object.keys(c).filter((k) => k !== "kind")]);
  for (const name of names) {
    const spec = l?.params?.find((p) => p.name === name);
    const v = c[name] ?? spec?.kind?.default;
    if (v === undefined) continue;
    if (v !== null && typeof v === "object" && !Array.isArray(v)) walk(`controller.${c.kind}.${name}`, v);
    else out.set(`controller.${c.kind}.${name}`, v);
  }
  return out;
}

const valueText = (v) => (typeof v === "number" ? fmt(v, 4) : Array.isArray(v) ? (v.length > 4 ? `[${v.length} values]` : JSON.stringify(v)) : String(v));

/** A key's short name in a label: the controller's own parameters by name, the rest by their last two path parts. */
function keyText(path) {
  const parts = path.split(".");
  if (parts[0] === "controller") return parts.slice(2).join(".");
  if (parts[0] === "reference" || parts[0] === "run") return parts.slice(1).join(".");
  return parts.slice(-2).join(".");
}

/** Where a run came from, for its label: the simulator, or a run on a stage. */
const sourceOf = (r) => (r.stage ? `stage run ${r.stage.run}` : "simulated");

/**
 * A label per run from what differs between them: the law when the laws
 * differ, then each key whose value differs between the runs (a missing key
 * counts as a value), `name=value`, at most `max` keys (then "+N more"),
 * and where the run came from when the sources differ. One run, or runs that
 * differ in nothing shown, get `fallback(r)` (the law and its first
 * parameters). `runs`: [{exp, stage?}]; `law(kind)`: the registry entry.
 */
export function diffLabels(runs, law, fallback, max = 3) {
  if (runs.length < 2) return runs.map((r) => fallback(r));
  const flat = runs.map((r) => (r.exp ? flatten(r.exp, law) : null));
  const keys = new Set();
  for (const f of flat) for (const k of f?.keys() ?? []) keys.add(k);
  const differing = [];
  for (const k of keys) {
    if (k === "controller.kind") continue;
    // A law's own parameter differs only between runs of that law.
    const law_ = k.startsWith("controller.") ? k.split(".")[1] : null;
    const among = flat.filter((f) => f && (law_ === null || f.get("controller.kind") === law_));
    if (among.length < 2) continue;
    const seen = new Set(among.map((f) => JSON.stringify(f.get(k) ?? null)));
    if (seen.size > 1) differing.push(k);
  }
  const kinds = new Set(flat.map((f) => f?.get("controller.kind")));
  const sources = new Set(runs.map(sourceOf));
  return runs.map((r, i) => {
    const f = flat[i];
    if (!f) return fallback(r);
    const parts = [];
    if (kinds.size > 1 || !differing.length) parts.push(f.get("controller.kind"));
    const mine = differing.filter((k) => f.has(k) || !k.startsWith("controller."));
    const shown = mine.slice(0, max).map((k) => (f.has(k) ? `${keyText(k)}=${valueText(f.get(k))}` : `no ${keyText(k)}`));
    if (mine.length > max) shown.push(`+${mine.length - max} more`);
    const head = parts.join(" ");
    let label = shown.length ? (head ? `${head} (${shown.join(", ")})` : shown.join(", ")) : head;
    if (sources.size > 1) label += ` · ${sourceOf(r)}`;
    return label || fallback(r);
  });
}

/**
 * The labels of `runs` made unique: a user's name (`r.name`) as given, an
 * automatic one from [`diffLabels`], and " #2", " #3" after a repeat.
 */
export function runLabels(runs, law, fallback) {
  const auto = diffLabels(runs, law, fallback);
  const seen = new Map();
  return runs.map((r, i) => {
    const base = r.name?.trim() || auto[i];
    const n = (seen.get(base) ?? 0) + 1;
    seen.set(base, n);
    return n > 1 ? `${base} #${n}` : base;
  });
}

/** The identity of a run for "already kept": its experiment (a stage run: its run number on that stage). */
export function runKey(r) {
  if (r.stage) return `stage:${r.stage.backend}:${r.stage.run}`;
  return `sim:${canonical(r.exp)}`;
}

/** JSON with object keys sorted: two equal experiments give one text. */
export function canonical(v) {
  if (Array.isArray(v)) return `[${v.map(canonical).join(",")}]`;
  if (v !== null && typeof v === "object") {
    return `{${Object.keys(v)
      .sort()
      .filter((k) => v[k] !== undefined)
      .map((k) => `${JSON.stringify(k)}:${canonical(v[k])}`)
      .join(",")}}`;
  }
  return JSON.stringify(v);
}

/**
 * Okabe–Ito's eight (distinguishable with every common colour-vision
 * deficiency), then twelve more of Tol's muted and light sets, then hues
 * spread by the golden angle: a colour no other kept run has, for any count.
 */
export const PALETTE = [
  "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999933",
  "#332288", "#882255", "#117733", "#AA4499", "#44AA99", "#661100", "#6699CC", "#888888",
  "#DDCC77", "#AA4466", "#4477AA", "#228833",
];

/** The first colour of [`PALETTE`] (or past it, a generated one) that no colour in `used` is. */
export function freeColor(used) {
  const taken = new Set([...used].map((c) => String(c).toLowerCase()));
  for (const c of PALETTE) if (!taken.has(c.toLowerCase())) return c;
  for (let i = 0; ; i++) {
    const c = `hsl(${((i * 137.508) % 360).toFixed(1)}, 70%, ${i % 2 ? 35 : 48}%)`;
    if (!taken.has(c)) return c;
  }
}

/** The groups of runs with the same reference (its table and its length): [[index…]…], first-seen order. */
export function referenceGroups(runs) {
  const groups = new Map();
  runs.forEach((r, i) => {
    const k = `${canonical(r.exp?.reference ?? null)}|${r.summary?.samples}|${r.display?.ts ?? r.exp?.run?.sample_time_s}`;
    if (!groups.has(k)) groups.set(k, []);
    groups.get(k).push(i);
  });
  return [...groups.values()];
}

/** Runs longer than this many samples keep a min/max envelope for display, not every sample. */
export const DISPLAY_SAMPLES = 20000;
/** Buckets of that envelope (two points each). */
export const DISPLAY_BUCKETS = 2000;

/**
 * The copy of a run's columns Compare keeps to draw it: `{ts, t, y_d, y, e}`
 * as new arrays (the run's own, with every column and signal, can then be
 * freed), every sample up to [`DISPLAY_SAMPLES`], else the min/max envelope
 * of [`DISPLAY_BUCKETS`] buckets (two points a bucket, at its first sample
 * and its middle), which keeps every peak of the error.
 */
export function displayCopy(cols, n, buckets = DISPLAY_BUCKETS, limit = DISPLAY_SAMPLES) {
  const ts = cols.ts;
  if (n <= limit) {
    const t = new Float64Array(n);
    for (let k = 0; k < n; k++) t[k] = k * ts;
    return { ts, decimated: false, t, y_d: Float64Array.from(cols.y_d.subarray(0, n)), y: Float64Array.from(cols.y.subarray(0, n)), e: Float64Array.from(cols.e.subarray(0, n)) };
  }
  const size = Math.ceil(n / buckets);
  const B = Math.ceil(n / size);
  const t = new Float64Array(2 * B);
  const out = { ts, decimated: true, t };
  for (let b = 0; b < B; b++) {
    t[2 * b] = b * size * ts;
    t[2 * b + 1] = Math.min(n - 1, b * size + size / 2) * ts;
  }
  for (const key of ["y_d", "y", "e"]) {
    const src = cols[key];
    const dst = new Float64Array(2 * B);
    for (let b = 0; b < B; b++) {
      let lo = Infinity;
      let hi = -Infinity;
      const end = Math.min(n, (b + 1) * size);
      for (let k = b * size; k < end; k++) {
        const v = src[k];
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
      dst[2 * b] = lo;
      dst[2 * b + 1] = hi;
    }
    out[key] = dst;
  }
  return out;
}

/**
 * Tables on different time axes (`[{t, cols: [array…]}]`, each `t`
 * increasing) on one: the union of their times, each column null where its
 * table has no sample (uPlot's aligned data; its series span the gaps).
 * Tables on one axis already (same times) come back as they are.
 */
export function alignTables(tables) {
  if (!tables.length) return { t: new Float64Array(0), cols: [] };
  const same = tables.every((x) => x.t.length === tables[0].t.length && x.t[x.t.length - 1] === tables[0].t[tables[0].t.length - 1] && x.t[1] === tables[0].t[1]);
  if (same) return { t: tables[0].t, cols: tables.flatMap((x) => x.cols) };
  const all = [];
  for (const x of tables) for (const v of x.t) all.push(v);
  all.sort((a, b) => a - b);
  const t = [];
  for (const v of all) if (!t.length || t[t.length - 1] !== v) t.push(v);
  const cols = [];
  for (const x of tables) {
    const out = x.cols.map(() => new Array(t.length).fill(null));
    let j = 0;
    for (let i = 0; i < t.length && j < x.t.length; i++) {
      if (t[i] === x.t[j]) {
        for (let c = 0; c < x.cols.length; c++) out[c][i] = x.cols[c][j];
        j++;
      }
    }
    cols.push(...out);
  }
  return { t: Float64Array.from(t), cols };
}
