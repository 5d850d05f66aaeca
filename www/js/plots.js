// Plots: linked time plots (uPlot), and small canvas plots for what is not a
// time series (the u–y loop, bars, the unit circle).

import uPlot from "../vendor/uPlot.esm.js";
import { fmt, niceTicks, tickLabels } from "./format.js";
import { PALETTE } from "./comparison.js";

export { fmt };

/** Okabe–Ito (and more past eight, comparison.js): distinguishable with every common colour-vision deficiency. */
export const COLORS = PALETTE;

const css = (name) => getComputedStyle(document.documentElement).getPropertyValue(name).trim();
const big = () => document.body.classList.contains("projector");
const axisFont = () => (big() ? "17px system-ui, sans-serif" : "12px system-ui, sans-serif");
const lw = () => (big() ? 2.5 : 1.5);


/**
 * An axis of a linear scale: nice ticks, at least three (a small plot too),
 * about one per `gap` px, labelled with the decimals their step needs and
 * in engineering notation far from 1 (format.js). `log`: uPlot's own ticks
 * (decades) with the same labels.
 */
function axis(label, { vertical = false, log = false } = {}) {
  const gap = vertical ? (big() ? 45 : 35) : big() ? 110 : 80;
  return {
    label,
    stroke: css("--fg"),
    font: axisFont(),
    labelFont: axisFont(),
    grid: { stroke: css("--grid"), width: 1 },
    ticks: { stroke: css("--grid"), width: 1 },
    size: big() ? 78 : 60,
    labelSize: big() ? 26 : 20,
    ...(log
      ? {}
      : {
          splits: (u, i, min, max) => {
            const px = vertical ? u.bbox.height / devicePixelRatio : u.bbox.width / devicePixelRatio;
            return niceTicks(min, max, Math.max(3, Math.floor(px / gap)));
          },
        }),
    values: (u, ticks) => tickLabels(ticks),
  };
}

/**
 * The path of a sampled signal: held samples (a step at each sample, the
 * zero-order hold the loop applies) where the plot shows fewer samples than
 * it has pixels, a plain line where it shows more (steps are then invisible,
 * and the line is cheaper).
 */
const heldOrLine = (() => {
  const held = uPlot.paths.stepped({ align: 1 });
  const line = uPlot.paths.linear();
  return (u, si, i0, i1) => (i1 - i0 < u.bbox.width ? held : line)(u, si, i0, i1);
})();

/**
 * A stack of time plots sharing one x axis: cursor, zoom and pan are linked.
 * `panels`: [{id, title, unit, series: [{label, color, dash, width}]}];
 * data: {t, [id]: [Float64Array per series]}.
 */
export class TimePlots {
  constructor(root, { syncKey = "time" } = {}) {
    this.root = root;
    this.syncKey = syncKey;
    this.plots = [];
    this.key = "";
    this.xRange = null; // fixed x range for animated runs
    this.busy = false;
    this.ro = new ResizeObserver(() => this.resize());
    this.ro.observe(root);
  }

  width() {
    return Math.max(300, this.root.clientWidth - 4);
  }

  height(p) {
    const base = big() ? 240 : 180;
    return p.small ? Math.round(base * 0.75) : base;
  }

  build(panels) {
    for (const p of this.plots) p.u.destroy();
    this.root.replaceChildren();
    this.plots = [];
    const self = this;
    panels.forEach((p, i) => {
      const last = i === panels.length - 1;
      const box = document.createElement("figure");
      box.className = "tplot";
      box.tabIndex = 0;
      box.setAttribute("aria-label", `${p.title} plot: arrow keys pan, + and − zoom, 0 resets`);
      const cap = document.createElement("figcaption");
      cap.textContent = p.title;
      box.append(cap);
      this.root.append(box);
      const opts = {
        width: this.width(),
        height: this.height(p),
        pxAlign: 0,
        cursor: {
          sync: { key: this.syncKey, setSeries: false },
          drag: { x: true, y: false, setScale: true },
          focus: { prox: -1 },
        },
        legend: { live: true },
        scales: {
          x: {
            time: false,
            range: (u, lo, hi) => (self.xRange && !self.zoomed ? self.xRange : [lo, hi]),
          },
        },
        axes: [last ? axis("t (s)") : { ...axis(undefined), labelSize: 0 }, axis(p.unit, { vertical: true })],
        series: [
          { label: "t (s)", value: (u, v) => (v === null || v === undefined ? "–" : v.toFixed(4)) },
          ...p.series.map((s, i) => ({
            label: s.label,
            stroke: s.color ?? COLORS[i % COLORS.length],
            // Animated long runs draw dense envelopes: thin solid lines are
            // far cheaper to rasterise than wide or dashed ones.
            width: self.xRange ? 1 : (s.width ?? 1) * lw(),
            dash: self.xRange ? undefined : s.dash,
            paths: s.line ? undefined : heldOrLine,
            spanGaps: s.spanGaps ?? false,
            // uPlot's own rule: a marker per sample once they are far enough
            // apart (zoomed in), so samples can be counted.
            points: self.xRange ? { show: false } : { space: 10, size: big() ? 7 : 5 },
            value: (u, v) => fmt(v),
          })),
        ],
        hooks: {
          setScale: [
            (u, key) => {
              if (key !== "x" || self.busy) return;
              self.busy = true;
              const { min, max } = u.scales.x;
              for (const o of self.plots) if (o.u !== u) o.u.setScale("x", { min, max });
              self.busy = false;
            },
          ],
          setSelect: [() => (self.zoomed = true)],
        },
      };
      const u = new uPlot(opts, [[], ...p.series.map(() => [])], box);
      this.plots.push({ u, panel: p, box });
      box.addEventListener("keydown", (ev) => this.key_(ev, u));
      box.addEventListener("dblclick", () => this.resetZoom());
      box.addEventListener("wheel", (ev) => this.wheel(ev, u), { passive: false });
      this.dragPan(box, u);
    });
  }

  /** Sets the data, rebuilding the plots if the panels changed. */
  set(panels, data) {
    const key = JSON.stringify([Boolean(this.xRange), panels.map((p) => [p.id, p.series.map((s) => [s.label, s.color, s.dash])])]);
    if (key !== this.key || this.big !== big()) {
      this.build(panels);
      this.key = key;
      this.big = big();
    }
    this.data = data;
    for (const { u, panel } of this.plots) {
      u.setData([data.t, ...data[panel.id]], !this.zoomed);
    }
  }

  resetZoom() {
    this.zoomed = false;
    const t = this.data?.t;
    if (!t || !t.length) return;
    const [lo, hi] = this.xRange ?? [t[0], t[t.length - 1]];
    for (const { u } of this.plots) u.setScale("x", { min: lo, max: hi });
  }

  zoomBy(u, factor, at) {
    const { min, max } = u.scales.x;
    const c = at ?? (min + max) / 2;
    const full = this.xRange ?? [this.data.t[0], this.data.t[this.data.t.length - 1]];
    let lo = c - (c - min) * factor;
    let hi = c + (max - c) * factor;
    if (hi - lo >= full[1] - full[0]) return this.resetZoom();
    this.zoomed = true;
    u.setScale("x", { min: Math.max(full[0], lo), max: Math.min(full[1], hi) });
  }

  panBy(u, frac) {
    const { min, max } = u.scales.x;
    const d = (max - min) * frac;
    this.zoomed = true;
    u.setScale("x", { min: min + d, max: max + d });
  }

  key_(ev, u) {
    if (!this.data) return;
    const k = ev.key;
    if (k === "ArrowLeft") this.panBy(u, -0.1);
    else if (k === "ArrowRight") this.panBy(u, 0.1);
    else if (k === "+" || k === "=") this.zoomBy(u, 0.5);
    else if (k === "-" || k === "_") this.zoomBy(u, 2);
    else if (k === "0") this.resetZoom();
    else return;
    ev.preventDefault();
  }

  wheel(ev, u) {
    if (!this.data || !(ev.ctrlKey || ev.altKey || ev.metaKey)) return; // plain wheel scrolls the page
    ev.preventDefault();
    const rect = u.over.getBoundingClientRect();
    const at = u.posToVal(ev.clientX - rect.left, "x");
    this.zoomBy(u, ev.deltaY < 0 ? 0.8 : 1.25, at);
  }

  /** Shift-drag pans (plain drag selects a range to zoom into). */
  dragPan(box, u) {
    let x0 = null;
    let r0 = null;
    u.over.addEventListener("mousedown", (ev) => {
      if (!ev.shiftKey) return;
      ev.stopPropagation();
      x0 = ev.clientX;
      r0 = { ...u.scales.x };
      const move = (e) => {
        const dx = ((e.clientX - x0) / u.over.clientWidth) * (r0.max - r0.min);
        this.zoomed = true;
        u.setScale("x", { min: r0.min - dx, max: r0.max - dx });
      };
      const up = () => {
        removeEventListener("mousemove", move);
        removeEventListener("mouseup", up);
      };
      addEventListener("mousemove", move);
      addEventListener("mouseup", up);
    }, true);
  }

  resize() {
    const w = this.width();
    for (const { u, panel } of this.plots) u.setSize({ width: w, height: this.height(panel) });
  }
}

/** A one-off uPlot (convergence, identification fit, Bode). */
export function linePlot(root, { xLabel, yLabel, series, log = false, height }, data) {
  root.replaceChildren();
  const opts = {
    width: Math.max(300, root.clientWidth - 4),
    height: height ?? (big() ? 280 : 220),
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false, distr: log ? 3 : 1 } },
    axes: [axis(xLabel, { log }), axis(yLabel, { vertical: true })],
    series: [
      { label: xLabel, value: (u, v) => fmt(v) },
      ...series.map((s, i) => ({
        label: s.label,
        stroke: s.color ?? COLORS[i % COLORS.length],
        width: (s.width ?? 1) * lw(),
        dash: s.dash,
        points: { show: s.points ?? false },
        value: (u, v) => fmt(v),
      })),
    ],
  };
  return new uPlot(opts, data, root);
}


function range(arrs, pad = 0.05) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const a of arrs) for (const v of a) if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (!(hi > lo)) { lo -= 1; hi += 1; }
  const d = (hi - lo) * pad;
  return [lo - d, hi + d];
}

function canvasFor(root, heightPx) {
  root.replaceChildren();
  const c = document.createElement("canvas");
  const w = Math.max(280, root.clientWidth - 4);
  const h = heightPx;
  const dpr = window.devicePixelRatio || 1;
  c.width = w * dpr;
  c.height = h * dpr;
  c.style.width = `${w}px`;
  c.style.height = `${h}px`;
  root.append(c);
  const g = c.getContext("2d");
  g.scale(dpr, dpr);
  return { c, g, w, h };
}

/**
 * An x–y plot on a canvas: `series` [{x, y, label, color, dots}], optional
 * equal aspect (the unit circle) and extra drawing (`decorate(g, X, Y)`).
 */
export function xyPlot(root, { xLabel, yLabel, series, equal = false, height, xr, yr, decorate, title }) {
  const { c, g, w, h } = canvasFor(root, height ?? (big() ? 380 : 300));
  const fs = big() ? 16 : 12;
  const m = { l: 8 * fs * 0.6 + 20, r: 12, t: title ? fs * 2 : 10, b: fs * 3.2 };
  let [x0, x1] = xr ?? range(series.map((s) => s.x));
  let [y0, y1] = yr ?? range(series.map((s) => s.y));
  const pw = w - m.l - m.r;
  const ph = h - m.t - m.b;
  if (equal) {
    const sx = (x1 - x0) / pw;
    const sy = (y1 - y0) / ph;
    const s = Math.max(sx, sy);
    const cx = (x0 + x1) / 2;
    const cy = (y0 + y1) / 2;
    x0 = cx - (s * pw) / 2; x1 = cx + (s * pw) / 2;
    y0 = cy - (s * ph) / 2; y1 = cy + (s * ph) / 2;
  }
  const X = (v) => m.l + ((v - x0) / (x1 - x0)) * pw;
  const Y = (v) => m.t + ph - ((v - y0) / (y1 - y0)) * ph;
  g.font = `${fs}px system-ui, sans-serif`;
  g.fillStyle = css("--fg");
  g.strokeStyle = css("--grid");
  g.lineWidth = 1;
  g.textAlign = "center";
  g.textBaseline = "top";
  const xt = niceTicks(x0, x1, Math.max(3, Math.floor(pw / 80)));
  tickLabels(xt).forEach((label, i) => {
    const v = xt[i];
    g.beginPath(); g.moveTo(X(v), m.t); g.lineTo(X(v), m.t + ph); g.stroke();
    g.fillText(label, X(v), m.t + ph + 4);
  });
  g.textAlign = "right";
  g.textBaseline = "middle";
  const yt = niceTicks(y0, y1, Math.max(3, Math.floor(ph / 40)));
  tickLabels(yt).forEach((label, i) => {
    const v = yt[i];
    g.beginPath(); g.moveTo(m.l, Y(v)); g.lineTo(m.l + pw, Y(v)); g.stroke();
    g.fillText(label, m.l - 4, Y(v));
  });
  g.textAlign = "center";
  g.textBaseline = "bottom";
  g.fillText(xLabel, m.l + pw / 2, h - 2);
  if (title) { g.textBaseline = "top"; g.fillText(title, m.l + pw / 2, 2); }
  g.save();
  g.translate(fs, m.t + ph / 2);
  g.rotate(-Math.PI / 2);
  g.textBaseline = "top";
  g.fillText(yLabel, 0, -fs * 0.6);
  g.restore();
  g.save();
  g.beginPath(); g.rect(m.l, m.t, pw, ph); g.clip();
  decorate?.(g, X, Y);
  series.forEach((s, i) => {
    const col = s.color ?? COLORS[i % COLORS.length];
    g.strokeStyle = col;
    g.fillStyle = col;
    g.lineWidth = lw();
    if (s.dots) {
      for (let k = 0; k < s.x.length; k++) {
        g.beginPath();
        if (s.dots === "x") {
          const r = fs * 0.45;
          g.moveTo(X(s.x[k]) - r, Y(s.y[k]) - r); g.lineTo(X(s.x[k]) + r, Y(s.y[k]) + r);
          g.moveTo(X(s.x[k]) + r, Y(s.y[k]) - r); g.lineTo(X(s.x[k]) - r, Y(s.y[k]) + r);
          g.stroke();
        } else {
          g.arc(X(s.x[k]), Y(s.y[k]), fs * 0.35, 0, 2 * Math.PI); g.fill();
        }
      }
    } else {
      g.beginPath();
      const step = Math.max(1, Math.floor(s.x.length / 20000)); // a loop of 100k points: every 5th is enough on screen
      for (let k = 0; k < s.x.length; k += step) {
        const px = X(s.x[k]);
        const py = Y(s.y[k]);
        if (k === 0) g.moveTo(px, py); else g.lineTo(px, py);
      }
      g.stroke();
    }
  });
  g.restore();
  // legend
  let lx = m.l + 8;
  g.textAlign = "left";
  g.textBaseline = "top";
  series.forEach((s, i) => {
    if (!s.label) return;
    g.fillStyle = s.color ?? COLORS[i % COLORS.length];
    g.fillRect(lx, m.t + 6, fs, fs * 0.4);
    g.fillStyle = css("--fg");
    g.fillText(s.label, lx + fs * 1.3, m.t + 2);
    lx += g.measureText(s.label).width + fs * 2.5;
  });
  c.setAttribute("role", "img");
  c.setAttribute("aria-label", `${yLabel} against ${xLabel}: ${series.map((s) => s.label).filter(Boolean).join(", ")}`);
  c.view = { x0, x1, y0, y1, m, pw, ph };
  return c;
}

/** A table of figures (a canvas's text alternative), folded under its summary: `rows` [[th, td…]]. */
export function figuresTable(summary, head, rows) {
  const details = document.createElement("details");
  details.className = "figures";
  const s = document.createElement("summary");
  s.textContent = summary;
  const t = document.createElement("table");
  const tr = (cells, header) => {
    const r = document.createElement("tr");
    cells.forEach((c, i) => {
      const cell = document.createElement(header || i === 0 ? "th" : "td");
      if (header) cell.scope = "col";
      else if (i === 0) cell.scope = "row";
      cell.textContent = typeof c === "number" ? fmt(c) : String(c ?? "–");
      r.append(cell);
    });
    return r;
  };
  const thead = document.createElement("thead");
  thead.append(tr(head, true));
  const tbody = document.createElement("tbody");
  tbody.append(...rows.map((r) => tr(r, false)));
  t.append(thead, tbody);
  details.append(s, t);
  return details;
}

/**
 * An x–y canvas plot (xyPlot) with zoom, pan and a cursor, as the time
 * plots have them: drag a rectangle to zoom, shift-drag to pan, ctrl + wheel
 * to zoom at the pointer, double-click to reset; focused, the arrow keys pan,
 * + − zoom and 0 resets. The cursor names the nearest point (its sample, when
 * `t` is given) in a readout under the plot. `figures`: the text
 * alternative (figuresTable), shown under it.
 */
export function zoomableXY(root, opts, { t = null, figures = null } = {}) {
  root.replaceChildren();
  const box = document.createElement("figure");
  box.className = "xy-box";
  box.tabIndex = 0;
  box.setAttribute("aria-label", `${opts.title ?? `${opts.yLabel} against ${opts.xLabel}`} plot: drag to zoom, shift-drag to pan; arrow keys pan, + and − zoom, 0 resets`);
  const readout = document.createElement("p");
  readout.className = "readout mono hint";
  readout.textContent = "Point at the plot for a sample's values.";
  root.append(box, readout);
  if (figures) root.append(figures);
  let view = null; // {xr, yr} while zoomed
  let c = null;
  const draw = () => {
    c = xyPlot(box, { ...opts, xr: view?.xr ?? opts.xr, yr: view?.yr ?? opts.yr });
  };
  draw();
  const valAt = (ev) => {
    const r = c.getBoundingClientRect();
    const { x0, x1, y0, y1, m, pw, ph } = c.view;
    return [x0 + ((ev.clientX - r.left - m.l) / pw) * (x1 - x0), y1 - ((ev.clientY - r.top - m.t) / ph) * (y1 - y0)];
  };
  const current = () => ({ xr: [c.view.x0, c.view.x1], yr: [c.view.y0, c.view.y1] });
  const zoom = (f, at) => {
    const { xr, yr } = current();
    const [cx, cy] = at ?? [(xr[0] + xr[1]) / 2, (yr[0] + yr[1]) / 2];
    view = { xr: [cx - (cx - xr[0]) * f, cx + (xr[1] - cx) * f], yr: [cy - (cy - yr[0]) * f, cy + (yr[1] - cy) * f] };
    draw();
  };
  const pan = (fx, fy) => {
    const { xr, yr } = current();
    const dx = (xr[1] - xr[0]) * fx;
    const dy = (yr[1] - yr[0]) * fy;
    view = { xr: [xr[0] + dx, xr[1] + dx], yr: [yr[0] + dy, yr[1] + dy] };
    draw();
  };
  const reset = () => {
    view = null;
    draw();
  };
  box.addEventListener("keydown", (ev) => {
    const k = ev.key;
    if (k === "ArrowLeft") pan(-0.1, 0);
    else if (k === "ArrowRight") pan(0.1, 0);
    else if (k === "ArrowUp") pan(0, 0.1);
    else if (k === "ArrowDown") pan(0, -0.1);
    else if (k === "+" || k === "=") zoom(0.5);
    else if (k === "-" || k === "_") zoom(2);
    else if (k === "0") reset();
    else return;
    ev.preventDefault();
  });
  box.addEventListener("dblclick", reset);
  box.addEventListener("wheel", (ev) => {
    if (!(ev.ctrlKey || ev.altKey || ev.metaKey)) return;
    ev.preventDefault();
    zoom(ev.deltaY < 0 ? 0.8 : 1.25, valAt(ev));
  }, { passive: false });
  let drag = null;
  box.addEventListener("mousedown", (ev) => {
    if (ev.button !== 0) return;
    drag = { start: valAt(ev), px: [ev.clientX, ev.clientY], shift: ev.shiftKey, view: current() };
    const move = (e) => {
      if (!drag?.shift) return;
      const { xr, yr } = drag.view;
      const dx = ((e.clientX - drag.px[0]) / c.view.pw) * (xr[1] - xr[0]);
      const dy = ((e.clientY - drag.px[1]) / c.view.ph) * (yr[1] - yr[0]);
      view = { xr: [xr[0] - dx, xr[1] - dx], yr: [yr[0] + dy, yr[1] + dy] };
      draw();
    };
    const up = (e) => {
      removeEventListener("mousemove", move);
      removeEventListener("mouseup", up);
      const d = drag;
      drag = null;
      if (!d || d.shift || Math.hypot(e.clientX - d.px[0], e.clientY - d.px[1]) < 6) return;
      const [xa, ya] = d.start;
      const [xb, yb] = valAt(e);
      view = { xr: [Math.min(xa, xb), Math.max(xa, xb)], yr: [Math.min(ya, yb), Math.max(ya, yb)] };
      draw();
    };
    addEventListener("mousemove", move);
    addEventListener("mouseup", up);
  });
  // The cursor: the nearest drawn point in screen distance.
  box.addEventListener("mousemove", (ev) => {
    if (drag) return;
    const r = c.getBoundingClientRect();
    const { x0, x1, y0, y1, m, pw, ph } = c.view;
    const px = ev.clientX - r.left;
    const py = ev.clientY - r.top;
    let best = null;
    opts.series.forEach((s, si) => {
      const step = Math.max(1, Math.floor(s.x.length / 20000));
      for (let k = 0; k < s.x.length; k += step) {
        const dx = m.l + ((s.x[k] - x0) / (x1 - x0)) * pw - px;
        const dy = m.t + ph - ((s.y[k] - y0) / (y1 - y0)) * ph - py;
        const d = dx * dx + dy * dy;
        if (!best || d < best.d) best = { d, si, k };
      }
    });
    if (!best || best.d > 900) return;
    const s = opts.series[best.si];
    const at = t ? `, sample ${best.k}, t = ${fmt(t[best.k])} s` : "";
    readout.textContent = `${s.label ? `${s.label}: ` : ""}${opts.xLabel} = ${fmt(s.x[best.k])}, ${opts.yLabel} = ${fmt(s.y[best.k])}${at}`;
  });
  return { reset };
}

/** `text` in at most `lines` lines of at most `width` px (words kept whole where they fit; the last line ends in "…" if cut). */
function wrapText(g, text, width, lines) {
  const out = [];
  let line = "";
  const fit = (s) => {
    if (g.measureText(s).width <= width) return s;
    while (s.length > 1 && g.measureText(`${s}…`).width > width) s = s.slice(0, -1);
    return `${s}…`;
  };
  for (const w of text.split(/(?<=[\s,=(])/)) {
    if (g.measureText(line + w).width <= width || !line) line += w;
    else {
      out.push(line.trim());
      line = w;
    }
  }
  if (line) out.push(line.trim());
  if (out.length > lines) out.splice(lines - 1, out.length, `${out.slice(lines - 1).join(" ")}`);
  return out.map(fit);
}

/** A bar chart: bars [{label, value, color}] (Fig. 5.1's RMSTE per controller). */
export function barChart(root, { bars, yLabel, height }) {
  const { c, g, w, h } = canvasFor(root, height ?? (big() ? 340 : 260));
  const fs = big() ? 16 : 12;
  const m = { l: 8 * fs * 0.6 + 20, r: 12, t: 12, b: fs * 5 };
  const pw = w - m.l - m.r;
  const ph = h - m.t - m.b;
  const top = Math.max(1e-12, ...bars.map((b) => b.value)) * 1.15;
  const Y = (v) => m.t + ph - (v / top) * ph;
  g.font = `${fs}px system-ui, sans-serif`;
  g.strokeStyle = css("--grid");
  g.fillStyle = css("--fg");
  g.textAlign = "right";
  g.textBaseline = "middle";
  const yt = niceTicks(0, top, Math.max(3, Math.floor(ph / 40)));
  tickLabels(yt).forEach((label, i) => {
    const v = yt[i];
    g.beginPath(); g.moveTo(m.l, Y(v)); g.lineTo(m.l + pw, Y(v)); g.stroke();
    g.fillText(label, m.l - 4, Y(v));
  });
  const bw = pw / Math.max(1, bars.length);
  bars.forEach((b, i) => {
    const x = m.l + i * bw + bw * 0.15;
    g.fillStyle = b.color ?? COLORS[i % COLORS.length];
    g.fillRect(x, Y(b.value), bw * 0.7, Y(0) - Y(b.value));
    g.fillStyle = css("--fg");
    g.textAlign = "center";
    g.textBaseline = "bottom";
    g.fillText(fmt(b.value, 3), x + bw * 0.35, Y(b.value) - 2);
    g.textBaseline = "top";
    wrapText(g, b.label, bw * 0.95, 3).forEach((line, j) => g.fillText(line, x + bw * 0.35, m.t + ph + 4 + fs * 1.2 * j));
  });
  g.save();
  g.translate(fs, m.t + ph / 2);
  g.rotate(-Math.PI / 2);
  g.textAlign = "center";
  g.textBaseline = "top";
  g.fillText(yLabel, 0, -fs * 0.6);
  g.restore();
  c.setAttribute("role", "img");
  c.setAttribute("aria-label", `${yLabel}: ${bars.map((b) => `${b.label} ${fmt(b.value)}`).join(", ")}`);
  return c;
}

/** Buckets of a live run's min/max envelope (animations, stage runs): more than a plot has pixels. */
export const DECIMATE_BUCKETS = 500;

/**
 * The min/max envelope of a run's columns, filled as samples arrive: bucket b
 * holds samples b·size..(b+1)·size and becomes two points (its min, then its
 * max) per series, at the bucket's start and middle.
 */
export class Decimator {
  constructor(n, buckets, ts, signals) {
    this.size = Math.ceil(n / buckets);
    this.B = Math.ceil(n / this.size);
    this.t = new Float64Array(2 * this.B);
    for (let b = 0; b < this.B; b++) {
      this.t[2 * b] = b * this.size * ts;
      this.t[2 * b + 1] = (b * this.size + this.size / 2) * ts;
    }
    const mk = () => new Float64Array(2 * this.B);
    this.cols = { ts, y_d: mk(), y: mk(), u: mk(), e: mk(), signals: Object.fromEntries(signals.map((k) => [k, mk()])) };
    this.k = 0;
  }

  length() {
    return 2 * Math.ceil(this.k / this.size);
  }

  push(c) {
    const pairs = [["y_d", c.y_d], ["y", c.y], ["u", c.u], ["e", c.e]].map(([k, v]) => [this.cols[k], v]);
    for (const [k, v] of Object.entries(c.signals)) pairs.push([this.cols.signals[k], v]);
    const n = c.y.length;
    for (const [dst, src] of pairs) {
      for (let i = 0; i < n; i++) {
        const k = c.k0 + i;
        const b = 2 * Math.floor(k / this.size);
        const v = src[i];
        if (k % this.size === 0) {
          dst[b] = v;
          dst[b + 1] = v;
        } else {
          if (v < dst[b]) dst[b] = v;
          if (v > dst[b + 1]) dst[b + 1] = v;
        }
      }
    }
    this.k = c.k0 + n;
  }
}
