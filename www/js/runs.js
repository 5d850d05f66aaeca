// Runs: an instant run in the worker, an animated one stepped a chunk a
// frame, and how a finished run is shown (plots, metrics, digest, warnings).

import { DECIMATE_BUCKETS, Decimator, COLORS, figuresTable, fmt, zoomableXY } from "./plots.js";
import { el } from "./form.js";
import { fpsOf, labelOf as label, timeOf } from "./measures.js";
import { signalLayout, signalsOf } from "./specs.js";
import { readInputs } from "./toolfields.js";
import { $, app, clone, law, status } from "./state.js";

/** A run's label: its law and first parameters. */
export const labelOf = (e) => label(e, law(e.controller.kind));

/** The plot panels of a run of the law `kind`: y/y_d, e (with the PPF zone), u, the law's signals. */
function panelsOf(cols, n, hideZero, kind) {
  // A finished run leaves out signals that stayed exactly 0 (unused slots,
  // such as the r̂ of a low-order pseudo MPC); an animation keeps its panels.
  const names = Object.keys(cols.signals).filter((k) => !hideZero || cols.signals[k].subarray(0, n).some((v) => v !== 0));
  const { zone, groups } = signalLayout(names, signalsOf(app.signals, kind));
  const dashed = { color: "#777", dash: [4, 3] };
  const panels = [
    { id: "y", title: "Position: y and the reference y_d (µm)", unit: "µm", series: [{ label: "y_d", color: "#444", dash: [6, 4] }, { label: "y", color: COLORS[0] }] },
    {
      id: "e",
      title: `Tracking error e = y_d − y (µm)${zone ? ` with the prescribed performance zone ${zone.equation}` : ""}`,
      unit: "µm",
      series: [{ label: "e", color: COLORS[1] }, ...(zone ? [{ label: "zone upper", ...dashed }, { label: "zone lower", ...dashed }] : [])],
    },
    { id: "u", title: "Control input u (V)", unit: "V", series: [{ label: "u", color: COLORS[2] }] },
  ];
  const data = { y: [cols.y_d.subarray(0, n), cols.y.subarray(0, n)], e: [cols.e.subarray(0, n)], u: [cols.u.subarray(0, n)] };
  if (zone) data.e.push(cols.signals[zone.upper].subarray(0, n), cols.signals[zone.lower].subarray(0, n));
  for (const { group, members, unit } of groups) {
    const id = `sig_${group}`;
    const title = `Controller signal${members.length > 1 ? "s" : ""}: ${members.join(", ")}${unit ? ` (${unit})` : ""}`;
    panels.push({ id, small: true, title, unit, series: members.map((m, i) => ({ label: m, color: COLORS[(i + 3) % COLORS.length] })) });
    data[id] = members.map((m) => cols.signals[m].subarray(0, n));
  }
  return { panels, data };
}

/** Draws the first `n` rows of a run's columns on the time plots; `kind`: the run's law (default the panels'). */
export function draw(cols, n, t, hideZero = false, kind = app.exp.controller.kind) {
  const { panels, data } = panelsOf(cols, n, hideZero, kind);
  data.t = t.subarray(0, n);
  app.plots.set(panels, data);
}

/** The ranges of x–y series, a canvas's table of figures: [[label, points, x min, x max, y min, y max]]. */
export function rangesRows(series) {
  return series.map((s) => {
    let [a, b, c, d] = [Infinity, -Infinity, Infinity, -Infinity];
    for (let k = 0; k < s.x.length; k++) {
      const x = s.x[k];
      const y = s.y[k];
      if (x < a) a = x;
      if (x > b) b = x;
      if (y < c) c = y;
      if (y > d) d = y;
    }
    return [s.label, s.x.length, a, b, c, d];
  });
}

/** The u–y loop of a run (Fig. 1.2), with zoom, pan, a cursor and its figures. */
export function drawLoop(cols, n) {
  const series = [{ x: cols.u.subarray(0, n), y: cols.y.subarray(0, n), label: "y against u", color: COLORS[0] }];
  zoomableXY(
    $("#loop-plot"),
    { title: "Input–output loop of the stage (compare Fig. 1.2)", xLabel: "u (V)", yLabel: "y (µm)", series },
    { t: timeOf(n, cols.ts), figures: figuresTable("The loop's figures as a table", ["series", "samples", "u min (V)", "u max (V)", "y min (µm)", "y max (µm)"], rangesRows(series)) },
  );
}


/**
 * One row a run, one column a metric (RMSTE, MAXTE, ITAE, overshoot,
 * settling, ns a step), in a wrapper that scrolls sideways when the table
 * is wider than its box: focusable and named, so a keyboard scrolls it too.
 */
export function metricsTable(runs, name = "Metrics of the run") {
  const head = el(
    "tr",
    {},
    el("th", { scope: "col", text: "Run" }),
    app.metricSpecs.map((m) => el("th", { scope: "col", title: m.equation ? `${m.doc} ${m.equation}` : m.doc }, m.label, el("span", { class: "u", text: m.unit }))),
    el("th", { scope: "col", title: "wall time of the core's run in the worker, per sample" }, "time", el("span", { class: "u", text: "ns/step" })),
    el("th", { scope: "col" }, "samples", el("span", { class: "u", text: "\u00a0" })),
  );
  const rows = runs.map((r) =>
    el(
      "tr",
      {},
      el("th", { scope: "row" }, r.color ? el("span", { class: "swatch", style: `background:${r.color}` }) : null, ` ${r.label}`),
      app.metricSpecs.map(({ key: k }) => {
        const v = r.summary.metrics[k];
        return el("td", { "data-key": k, "data-value": v === null ? "null" : String(v), text: fmt(v) });
      }),
      el("td", { "data-key": "ns_per_step", text: r.ms === undefined ? "–" : fmt((r.ms * 1e6) / r.summary.samples, 3) }),
      el("td", { "data-key": "samples", text: String(r.summary.samples) }),
    ),
  );
  return el("div", { class: "table-wrap", tabindex: 0, role: "region", "aria-label": name }, el("table", { class: "metrics" }, el("caption", { class: "visually-hidden", text: name }), el("thead", {}, head), el("tbody", {}, rows)));
}

/**
 * Shows a finished run: plots, metrics, digest. `r`: {summary, cols, ms?,
 * runId?} from the worker, or a stage run {summary, cols (null when only
 * its metrics are in the page), label, short, stage: {run, backend, timing,
 * trip}}; `e`: its experiment (null for a run another client queued).
 */
export function showRun(r, e) {
  const n = r.summary.samples;
  const current = { ...r, exp: e ? clone(e) : null, label: r.stage ? r.label : labelOf(e), t: r.cols ? timeOf(n, r.cols.ts) : null };
  app.current = current;
  app.plots.xRange = null;
  app.plots.zoomed = false;
  if (r.cols) draw(r.cols, n, current.t, true, r.summary.controller);
  if (r.cols && !$("#tab-loop").hidden) drawLoop(r.cols, n);
  const box = $("#metrics");
  let where = "";
  if (r.stage) {
    const t = r.stage.timing;
    const jitter = t ? `, period jitter p99.9 ${fmt(t.p999_us, 3)} µs, ${t.overruns} overruns` : "";
    const trip = r.stage.trip ? ` · tripped at sample ${r.stage.trip.k}` : "";
    where = ` · run #${r.stage.run} on the stage ${r.stage.backend}${jitter}${trip}`;
  } else if (r.ms !== undefined) {
    where = ` · the core ran ${r.summary.samples} samples in ${fmt(r.ms, 3)} ms`;
  }
  box.replaceChildren(metricsTable([current]), el("p", { class: "hint" }, `trace digest `, el("code", { "data-key": "digest", text: r.summary.digest }), where));
  box.dataset.summary = JSON.stringify(r.summary);
  // A run that tripped says where and why above the plots: a trip at the
  // first samples leaves nearly empty plots and figures of a few samples.
  const trip = r.summary.trips?.[0];
  if (!r.stage) {
    const banner = $("#trip");
    banner.hidden = !trip;
    if (trip) {
      const at = fmt(trip.k * (r.cols?.ts ?? e?.run?.sample_time_s ?? 0), 4);
      banner.textContent = `The run tripped at sample ${trip.k} (t = ${at} s): ${trip.reason}. The loop ramped u to its safe value there; the plots and figures cover the ${r.summary.samples} sample${r.summary.samples === 1 ? "" : "s"} before the trip.`;
    }
  }
  const w = $("#warnings");
  const warnings = r.summary.warnings ?? [];
  w.replaceChildren(...warnings.map((m) => el("li", { text: m })));
  w.hidden = !warnings.length;
  $("#keep").disabled = false;
  // A stage run's complete record is the bridge's (--record-dir), not the worker's.
  $("#csv").disabled = r.runId === undefined;
  $("#csv").title = r.runId === undefined ? "a stage run's complete record is on the bridge's disk (hw-bridge serve --record-dir)" : "";
}

/** Runs the panels' experiment in the worker and shows it. */
export async function runNow() {
  if (!app.valid) return;
  stopAnim();
  app.stage?.detach();
  const e = clone(app.exp);
  status("Running…");
  try {
    const r = await app.engine.call("run", { text: JSON.stringify(e) });
    // A stage run that started meanwhile keeps the plots (and the page's
    // time: a long draw now would hold up its heartbeat).
    if (app.stage?.busy()) return;
    showRun(r, e);
    status(`Ran ${r.summary.samples} samples in ${fmt(r.ms, 3)} ms (${fmt((r.ms * 1e6) / r.summary.samples, 3)} ns a step) · RMSTE ${fmt(r.summary.metrics.rmste_ss_um)} µm`);
    $("#results").dataset.state = "done";
  } catch (err) {
    status(err.message, "error");
  }
}

// ---------------------------------------------------------------- animated runs

/** Stops the animated run, if any. */
export function stopAnim() {
  if (app.anim) app.anim.stopped = true;
  app.anim = null;
  document.body.classList.remove("animating");
  $("#pause").textContent = "Pause";
}

/** Starts an animated run of the panels' experiment. */
export async function animate() {
  if (!app.valid) return;
  stopAnim();
  app.stage?.detach();
  const e = clone(app.exp);
  const text = JSON.stringify(e);
  let samples;
  try {
    ({ samples } = await app.engine.call("sessionStart", { text }));
  } catch (err) {
    return status(err.message, "error");
  }
  const ts = app.valid.ts;
  const a = { e, n: samples, ts, k: 0, budget: 0, last: null, inflight: false, paused: false, stopped: false, cols: null, t: timeOf(samples, ts), frames: [] };
  app.anim = a;
  document.body.classList.add("animating");
  $("#metrics").replaceChildren(el("p", { class: "hint", text: "The metrics appear when the animated run ends (or is stopped)." }));
  $("#warnings").hidden = true;
  $("#results").dataset.state = "animating";
  app.plots.xRange = [0, (samples - 1) * ts];
  app.plots.zoomed = false;
  const append = (c) => {
    if (!a.cols) {
      const mk = () => new Float64Array(a.n);
      a.cols = { ts, y_d: mk(), y: mk(), u: mk(), e: mk(), signals: Object.fromEntries(Object.keys(c.signals).map((k) => [k, mk()])) };
      a.dec = a.n > 2 * DECIMATE_BUCKETS ? new Decimator(a.n, DECIMATE_BUCKETS, ts, Object.keys(c.signals)) : null;
    }
    const at = c.k0;
    for (const k of ["y_d", "y", "u", "e"]) a.cols[k].set(c[k], at);
    for (const [k, v] of Object.entries(c.signals)) a.cols.signals[k].set(v, at);
    a.k = at + c.y.length;
    a.dec?.push(c);
  };
  // Each frame draws the rows that arrived since the last one, then asks the
  // worker for the next chunk: the worker steps while the page paints.
  const tick = (now) => {
    if (a.stopped) return;
    const dt = a.last === null ? 1000 / 60 : Math.min(now - a.last, 100);
    a.last = now;
    if (a.dirty) {
      a.dirty = false;
      const t0 = performance.now();
      // Long runs draw a min/max envelope kept up to date sample by sample
      // (a few thousand points a series), so a frame costs the same with
      // 100k points on screen as with 1k.
      const kind = a.e.controller.kind;
      if (a.dec) draw(a.dec.cols, a.dec.length(), a.dec.t, false, kind);
      else draw(a.cols, a.k, a.t, false, kind);
      a.frames.push({ at: now, k: a.k, drawMs: performance.now() - t0 });
      $("#progress-k").textContent = `${fmt(a.k * ts, 3)} s / ${fmt(a.n * ts, 3)} s`;
      if (a.ended) return finishAnim(a);
    }
    if (!a.paused && !a.inflight && !a.ended) {
      a.budget += ((dt / 1000) * Number($("#speed").value)) / ts;
      const n = Math.floor(a.budget);
      if (n > 0) {
        a.budget -= n;
        a.inflight = true;
        app.engine.call("sessionStep", { n }).then(
          (r) => {
            a.inflight = false;
            if (a.stopped) return;
            append(r.cols);
            a.dirty = true;
            a.ended = !r.running;
          },
          (err) => {
            a.inflight = false;
            status(err.message, "error");
            stopAnim();
          },
        );
      }
    }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
  status(`Animated run at ×${$("#speed").value} real time: H hits the stage, Space pauses`);
}

/** Ends an animated run: its summary and full trace from the worker. */
export async function finishAnim(a) {
  if (a !== app.anim) return;
  a.stopped = true;
  try {
    const r = await app.engine.call("sessionFinish");
    window.piezolab.lastAnimation = fpsOf(a.frames);
    showRun(r, a.e);
    status(`Animated run done: ${r.summary.samples} samples · ${fmt(window.piezolab.lastAnimation.fps, 3)} frames/s · RMSTE ${fmt(r.summary.metrics.rmste_ss_um)} µm`);
  } catch (err) {
    status(err.message, "error");
  }
  if (app.anim === a) app.anim = null;
  document.body.classList.remove("animating");
  $("#results").dataset.state = "done";
}

export function togglePause() {
  const a = app.anim;
  if (!a) return;
  a.paused = !a.paused;
  $("#pause").textContent = a.paused ? "Resume" : "Pause";
  status(a.paused ? "Paused" : "Running");
}

/** Hits the stage of the animated run (an output-equivalent force pulse). */
export async function hit() {
  const a = app.anim;
  if (!a) return status("Hit works during an animated run", "warning");
  const v = readInputs(["#hit-amp", "#hit-dur"]);
  if (!v) return status("The hit is refused: see the message at its field", "error");
  const amp = v["#hit-amp"];
  const dur = v["#hit-dur"];
  const ok = await app.engine.call("sessionHit", { amplitude_um: amp, duration_s: dur });
  status(ok ? `Hit the stage: ${amp} µm for ${dur} s at t = ${fmt(a.k * a.ts, 3)} s` : "This stage cannot be hit", ok ? "info" : "warning");
}
