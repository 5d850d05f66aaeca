// Number formatting for readouts, shared by the plots and the panels (no DOM).

/** Formats a number for a readout: 4 significant digits, no exponent noise. */
export function fmt(x, digits = 4) {
  if (x === null || x === undefined) return "–";
  if (!Number.isFinite(x)) return String(x);
  const a = Math.abs(x);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}
