// Number formatting for readouts, shared by the plots and the panels (no DOM).

/** Formats a number for a readout: 4 significant digits, no exponent noise. */
export function fmt(x, digits = 4) {
  if (x === null || x === undefined) return "–";
  if (!Number.isFinite(x)) return String(x);
  const a = Math.abs(x);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

/**
 * Nice, true ticks over [lo, hi]: steps of 1, 2, 2.5 or 5 × 10^n, the
 * coarsest that gives at least `min` ticks and at most `max + 1`.
 */
export function niceTicks(lo, hi, max = 5, min = 3) {
  if (!(hi > lo) || !Number.isFinite(lo) || !Number.isFinite(hi)) return Number.isFinite(lo) ? [lo] : [];
  const span = hi - lo;
  const mag = 10 ** Math.floor(Math.log10(span));
  const steps = [];
  for (const m of [10, 5, 2.5, 2, 1, 0.5, 0.25, 0.2, 0.1, 0.05, 0.025, 0.02, 0.01]) steps.push(m * mag);
  const ticksOf = (step) => {
    const out = [];
    for (let i = Math.ceil(lo / step - 1e-9); i * step <= hi + step * 1e-9; i++) out.push(Math.abs(i) < 1e-12 ? 0 : i * step);
    return out;
  };
  // The finest step within `max + 1` ticks; if even the coarsest has
  // fewer than `min`, the first finer one that has `min`.
  let best = null;
  for (const s of steps) {
    const t = ticksOf(s);
    if (t.length > max + 1) {
      if (best && best.length >= min) return best;
      if (t.length >= min) return t;
    }
    best = t;
  }
  return best;
}

/** The decimals that write `x` (a tick step, in its display scale) exactly: 0 for 5, 2 for 0.25. */
function decimalsOf(x) {
  for (let d = 0; d <= 12; d++) {
    const v = x * 10 ** d;
    if (Math.abs(v - Math.round(v)) < 1e-6 * Math.max(1, Math.abs(v))) return d;
  }
  return 12;
}

/**
 * The labels of a set of ticks, all with the decimals their step needs (so
 * 5.4e-4 and 3.4e-4 never both read "0.001" and "0"), in engineering
 * notation (exponent a multiple of 3, written once per label: "350e-6")
 * when the largest tick is below 1e-3 or from 1e5 on.
 */
export function tickLabels(ticks) {
  const fin = ticks.filter((v) => Number.isFinite(v));
  if (!fin.length) return ticks.map((v) => (v === null || v === undefined ? "" : String(v)));
  let step = Infinity;
  for (let i = 1; i < fin.length; i++) {
    const d = Math.abs(fin[i] - fin[i - 1]);
    if (d > 0 && d < step) step = d;
  }
  const mag = Math.max(...fin.map(Math.abs));
  if (!Number.isFinite(step)) step = mag || 1;
  const exp3 = mag > 0 && (mag < 1e-3 || mag >= 1e5) ? 3 * Math.floor(Math.log10(mag) / 3) : 0;
  const scale = 10 ** exp3;
  const dec = decimalsOf(Number((step / scale).toPrecision(6)));
  return ticks.map((v) => {
    if (!Number.isFinite(v)) return "";
    let s = (v / scale).toFixed(dec);
    if (/^-0(\.0*)?$/.test(s)) s = s.slice(1);
    return exp3 ? `${s}e${exp3}` : s;
  });
}
