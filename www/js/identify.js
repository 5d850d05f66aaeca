// The Identify tab: least-squares ARX identification (Sec. 2.3.2) of the
// panels' stage or of a measured CSV, and the fit against the data.

import { el } from "./form.js";
import { COLORS, fmt, linePlot } from "./plots.js";
import { timeOf } from "./measures.js";
import { changed } from "./panels.js";
import { presetOf } from "./sweep.js";
import { $, app, status } from "./state.js";

const orders = () => ({ n: Number($("#id-n").value), m: Number($("#id-m").value) });

/** Identifies the panels' stage (Sec. 2.3.2). */
export async function identify() {
  const box = $("#ident-out");
  box.replaceChildren(el("p", { text: "Identifying…" }));
  const exp = app.exp;
  try {
    const excitation = { low_v: 0, high_v: Number($("#id-amp").value), duration_s: Number($("#id-dur").value), seed: exp.stage.seed ?? 1 };
    const r = await app.engine.call("identify", { text: JSON.stringify(exp), ...orders(), ...excitation });
    showIdent(r, `the ${presetOf(exp)} stage of the panels`);
  } catch (err) {
    box.replaceChildren(el("p", { class: "error", text: err.message }));
  }
}

function showIdent(r, source) {
  const box = $("#ident-out");
  const poly = (c, v) => c.map((x, i) => `${x < 0 ? "−" : "+"} ${fmt(Math.abs(x), 5)}·${v}(k${i ? `−${i}` : ""})`).join(" ");
  const list = (c) => c.map((x) => fmt(x, 5)).join(", ");
  const use = () => {
    app.exp.controller.model = r.model;
    changed({ rerender: true });
    status("The controller now uses the identified model");
  };
  box.replaceChildren(
    el("p", {}, el("strong", { text: `Identified from ${source}: ` }), `y(k+1) = ${poly(r.model.a.map((x) => -x), "y")} ${poly(r.model.b, "u")}`),
    el("p", { class: "mono", text: `a = [${list(r.model.a)}]   b = [${list(r.model.b)}]   (thesis (2.2): a = [${list(app.choices.model.a)}], b = [${list(app.choices.model.b)}])` }),
    el("p", {
      text: [
        `Fit of the simulated output ${fmt(r.fit_pct, 4)} %`,
        `one-step fit ${fmt(r.one_step_fit_pct, 4)} %`,
        `residual ${fmt(r.residual_rms_um * 1000, 3)} nm RMS`,
        `static gain ${fmt(r.static_gain_um_per_v, 4)} µm/V`,
        `${r.samples} equations`,
      ].join(" · "),
    }),
    el("div", { class: "buttons" }, el("button", { type: "button", text: "Use this model in the controller", onclick: use })),
    el("h3", { text: "Position: measured and model (µm)" }),
    el("div", { id: "ident-plot" }),
    el("h3", { text: "Excitation u (V)" }),
    el("div", { id: "ident-u" }),
  );
  const t = timeOf(r.y.length, r.sample_time_s);
  // Position and input on their own axes (µm and V): one plot each, the
  // same time axis.
  const series = [{ label: "measured y (µm)", color: COLORS[0] }, { label: "model output y (µm), Fig. 2.4", color: COLORS[1], dash: [6, 3] }];
  linePlot($("#ident-plot"), { xLabel: "t (s)", yLabel: "y (µm)", series }, [t, r.y, r.y_model]);
  linePlot($("#ident-u"), { xLabel: "t (s)", yLabel: "u (V)", height: 150, series: [{ label: "excitation u (V)", color: COLORS[2] }] }, [t, r.u]);
}

/** Identifies a model from a measured CSV (`t_s,u_v,y_um`). */
export async function identifyCsv(file) {
  const box = $("#ident-out");
  try {
    showIdent(await app.engine.call("identifyCsv", { csv: await file.text(), ...orders() }), file.name);
  } catch (err) {
    box.replaceChildren(el("p", { class: "error", text: `${file.name}: ${err.message}` }));
  }
}
