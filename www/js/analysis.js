// The Analysis tab: the controller on the nominal model (poles, W_c's
// frequency response, the error dynamics, Theorems 3.1 and 3.3).

import { el } from "./form.js";
import { COLORS, figuresTable, fmt, linePlot, xyPlot } from "./plots.js";
import { $, app } from "./state.js";

/**
 * A theorem's figures as a definition list, by core's specs (label, unit,
 * equation; `analysisSpecs()`), in their order; a key without a spec is
 * shown by its name.
 */
function facts(title, o, specs = []) {
  if (!o) return null;
  const value = (v) => {
    if (typeof v === "number") return fmt(v, 5);
    if (typeof v === "boolean") return v ? "yes" : "no";
    if (v === null) return "∞";
    if (Array.isArray(v)) return `[${v.map((x) => (x === null ? "∞" : fmt(x, 4))).join(", ")}]`;
    return String(v);
  };
  const keys = [...specs.map((s) => s.key).filter((k) => k in o), ...Object.keys(o).filter((k) => !specs.some((s) => s.key === k))];
  const rows = [];
  for (const k of keys) {
    const v = o[k];
    if (typeof v === "object" && v !== null && !Array.isArray(v)) continue;
    const spec = specs.find((s) => s.key === k);
    const label = spec ? `${spec.label}${spec.unit ? ` (${spec.unit})` : ""}` : k;
    rows.push(el("dt", { title: spec ? `${spec.doc}${spec.equation ? ` ${spec.equation}` : ""}` : undefined }, label, spec?.equation ? el("span", { class: "eqref", text: ` ${spec.equation}` }) : null), el("dd", { text: value(v) }));
  }
  return el("section", { class: "facts" }, el("h3", { text: title }), el("dl", {}, rows));
}

/** The analysis tab: poles, Bode of W_c, error dynamics, Theorems 3.1 and 3.3. */
export async function analyze() {
  const box = $("#analysis-out");
  if (!app.valid) return box.replaceChildren(el("p", { class: "error", text: "The experiment is refused: fix it first." }));
  try {
    const a = await app.engine.call("analyze", { text: JSON.stringify(app.exp), epsilon_um: Number($("#an-eps").value) || 0 });
    const cl = a.closed_loop;
    const ed = a.error_dynamics;
    const poles = cl?.poles ?? ed?.poles ?? [];
    const verdict = cl ? (cl.stable ? "stable" : "NOT stable") : ed ? (ed.stable ? "error dynamics stable" : "error dynamics NOT stable") : "";
    const bw = cl ? ` · spectral radius ${fmt(cl.spectral_radius, 4)} · tracking bandwidth ${cl.bandwidth_hz === null ? "beyond Nyquist" : `${fmt(cl.bandwidth_hz, 4)} Hz`}` : "";
    const cur = app.current;
    const measured =
      (a.dsmc || a.ppf_dsmc) && cur?.exp?.controller.kind === a.controller
        ? el(
            "p",
            {},
            el("strong", { text: "Measured on the last run: " }),
            `MAXTE from steady_state_from_s on = ${fmt(cur.summary.metrics.maxte_ss_um)} µm (on ${cur.summary.stage}; the bounds above are for the nominal model with |p̃| ≤ ε)`,
          )
        : "";
    const equation = cl?.equation ?? ed?.equation;
    const list = (c) => c.map((x) => fmt(x, 5)).join(", ");
    box.replaceChildren(
      el("p", {}, el("strong", { text: `${a.controller} on the model ${a.model_source}: ` }), `a = [${list(a.model.a)}], b = [${list(a.model.b)}] · ${verdict}${bw}`),
      equation ? el("p", { class: "hint", text: equation }) : "",
      el("div", { class: "analysis-grid" }, el("div", { id: "poles-plot" }), el("div", {}, el("div", { id: "bode-mag" }), el("div", { id: "bode-phase" }))),
      el("div", { id: "impulse-plot" }),
      el("div", { class: "facts-row" }, facts("Theorem 3.1 (DSMC)", a.dsmc, app.analysisSpecs?.dsmc), facts("Theorem 3.3 (PPF-DSMC)", a.ppf_dsmc, app.analysisSpecs?.ppf_dsmc)),
      measured,
      a.notes.length ? el("ul", { class: "hint" }, a.notes.map((n) => el("li", { text: n }))) : "",
    );
    const unitCircle = (g, X, Y) => {
      g.strokeStyle = "#888";
      g.lineWidth = 1.5;
      g.beginPath();
      g.ellipse(X(0), Y(0), X(1) - X(0), Y(0) - Y(1), 0, 0, 2 * Math.PI);
      g.stroke();
    };
    xyPlot($("#poles-plot"), {
      title: `Closed-loop poles (×), plant zeros (●): ${verdict}`,
      xLabel: "Re z",
      yLabel: "Im z",
      equal: true,
      xr: [-1.3, 1.3],
      yr: [-1.3, 1.3],
      height: 340,
      series: [
        { x: poles.map((p) => p.re), y: poles.map((p) => p.im), label: "poles", dots: "x", color: COLORS[1] },
        { x: a.plant_zeros.map((p) => p.re), y: a.plant_zeros.map((p) => p.im), label: "plant zeros", dots: "o", color: COLORS[0] },
      ],
      decorate: unitCircle,
    });
    const zrow = (kind) => (p) => [kind, p.re, p.im, Math.hypot(p.re, p.im)];
    $("#poles-plot").append(figuresTable("The poles and zeros as a table", ["", "Re z", "Im z", "|z|"], [...poles.map(zrow("closed-loop pole")), ...a.plant_zeros.map(zrow("plant zero"))]));
    if (cl) {
      const f = cl.frequency;
      const mag = [{ label: "|W_c| (2.49)" }, { label: "|W_pin| (2.50)", dash: [5, 3] }, { label: "|W_pout| (2.51)", dash: [2, 2] }];
      linePlot($("#bode-mag"), { xLabel: "f (Hz)", yLabel: "magnitude (dB)", log: true, height: 170, series: mag }, [f.hz, f.wc.magnitude_db, f.wpin.magnitude_db, f.wpout.magnitude_db]);
      linePlot($("#bode-phase"), { xLabel: "f (Hz)", yLabel: "phase (°)", log: true, height: 150, series: [{ label: "∠W_c" }] }, [f.hz, f.wc.phase_deg]);
    } else {
      $("#bode-mag").replaceChildren(el("p", { class: "hint", text: "No linear closed loop to draw a Bode plot of for this law (see the notes)." }));
    }
    if (ed?.impulse?.length) {
      const series = [{ label: "impulse response of the error dynamics (Fig. 4.16)", points: true }];
      linePlot($("#impulse-plot"), { xLabel: "sample k", yLabel: "e_k", height: 170, series }, [ed.impulse.map((_, k) => k), ed.impulse]);
    }
  } catch (err) {
    box.replaceChildren(el("p", { class: "error", text: err.message }));
  }
}
