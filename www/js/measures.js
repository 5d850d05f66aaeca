// The lab's small computations on runs: labels, time axes, frame rates, the
// sweep's input. Pure functions, no DOM: tested with `node --test`.

import { fmt } from "./format.js";

/** A run's label: the law and its first three numeric parameters (`law`: the registry entry, or undefined). */
export function labelOf(e, law) {
  const value = (p) => e.controller[p.name] ?? p.kind.default;
  const ps = (law?.params ?? [])
    .filter((p) => typeof value(p) === "number")
    .slice(0, 3)
    .map((p) => `${p.name}=${fmt(value(p), 3)}`);
  return `${e.controller.kind}${ps.length ? ` (${ps.join(", ")})` : ""}`;
}

/** The time axis of `n` samples of period `ts`, s. */
export function timeOf(n, ts) {
  const t = new Float64Array(n);
  for (let k = 0; k < n; k++) t[k] = k * ts;
  return t;
}

/** Frames per second of an animation's frames ({at, k, drawMs}), overall and while ≥ 100k points were on screen. */
export function fpsOf(frames) {
  const rate = (fr) => (fr.length > 1 ? ((fr.length - 1) * 1000) / (fr[fr.length - 1].at - fr[0].at) : 0);
  const big = frames.filter((x) => x.k >= 100000);
  const drawMax = Math.max(0, ...frames.map((x) => x.drawMs));
  return {
    frames: frames.length,
    fps: rate(frames),
    fps100k: rate(big),
    frames100k: big.length,
    drawMsMax: drawMax,
    drawMsMean100k: big.length ? big.reduce((s, x) => s + x.drawMs, 0) / big.length : null,
  };
}

/**
 * The open-loop input of the sweep panel, V: `cycles` raised cosines of
 * `peak` V at `f` Hz (shrinking cycle by cycle with `shrink`, the nested
 * loops of Fig. 1.2), at most 2,000,000 samples of `ts`.
 */
export function sweepInput({ peak, f, cycles, shrink }, ts) {
  const nc = Math.max(1, Math.round(cycles));
  const n = Math.min(2_000_000, Math.round(nc / f / ts));
  const u = new Float64Array(n);
  for (let k = 0; k < n; k++) {
    const t = k * ts;
    const a = shrink ? peak * (1 - Math.floor(t * f) / nc) : peak;
    u[k] = (a * (1 - Math.cos(2 * Math.PI * f * t))) / 2;
  }
  return u;
}
