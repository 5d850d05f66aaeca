// Tools: the open-loop sweep, identification, closed-loop analysis, lessons,
// and files (open, apply, share, export).

import { el } from "./form.js";
import { COLORS, fmt, linePlot, xyPlot } from "./plots.js";
import { lessonList, loadLesson, markdown } from "./lessons.js";
import { download, encodeShare } from "./share.js";
import { sweepInput, timeOf } from "./measures.js";
import { fieldDefault } from "./specs.js";
import { changed } from "./panels.js";
import { runNow } from "./runs.js";
import { showTab } from "./tabs.js";
import { $, app, clone, status } from "./state.js";
import { tools } from "./engine.js";

/** The preset of an experiment's stage: its own, or core's default. */
const presetOf = (e) => e.stage.preset ?? fieldDefault(app.fieldSpecs.stage, "preset");

// ---------------------------------------------------------------- sweep

/** Sweeps the panels' stage, or one copy of it per hysteresis model, and draws y against u. */
export async function sweep(everyModel) {
  if (!app.valid) return status("The experiment is refused: fix it first.", "error");
  const u = sweepInput({ peak: Number($("#sw-peak").value), f: Number($("#sw-f").value), cycles: Number($("#sw-n").value), shrink: $("#sw-shrink").checked }, app.valid.ts);
  const kinds = everyModel ? app.choices.hysteresis : [app.exp.stage.hysteresis ?? null];
  const texts = kinds.map((h) => {
    const e = clone(app.exp);
    if (h === null) delete e.stage.hysteresis;
    else e.stage.hysteresis = h;
    return JSON.stringify(e);
  });
  try {
    const ys = await app.engine.call("sweep", { texts, u });
    xyPlot($("#sweep-plot"), {
      title: `Open-loop u–y of the ${presetOf(app.exp)} stage at ${$("#sw-f").value} Hz`,
      xLabel: "u (V)",
      yLabel: "y (µm)",
      height: 420,
      series: ys.map((y, i) => ({ x: u, y, label: kinds[i] ?? "preset's hysteresis", color: COLORS[i % COLORS.length] })),
    });
    status(`Swept ${u.length} samples open loop${everyModel ? ` for ${kinds.length} hysteresis models` : ""}`);
  } catch (err) {
    status(err.message, "error");
  }
}

// ---------------------------------------------------------------- identification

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
  const poly = (c, v) => c.map((x, i) => `${x < 0 ? "−" : "+"} ${fmt(Math.abs(x), 5)} ${v}${i + 1 > 1 ? `_{k−${i}}` : "_k"}`).join(" ");
  const list = (c) => c.map((x) => fmt(x, 5)).join(", ");
  const use = () => {
    app.exp.controller.model = r.model;
    changed({ rerender: true });
    status("The controller now uses the identified model");
  };
  box.replaceChildren(
    el("p", {}, el("strong", { text: `Identified from ${source}: ` }), `y_{k+1} = ${poly(r.model.a.map((x) => -x), "y")} ${poly(r.model.b, "u")}`),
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
    el("div", { id: "ident-plot" }),
  );
  const t = timeOf(r.y.length, r.sample_time_s);
  const series = [{ label: "measured y", color: COLORS[0] }, { label: "model output (Fig. 2.4)", color: COLORS[1], dash: [6, 3] }, { label: "u (V)", color: "#999" }];
  linePlot($("#ident-plot"), { xLabel: "t (s)", yLabel: "y (µm)", series }, [t, r.y, r.y_model, r.u]);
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

// ---------------------------------------------------------------- analysis

/** A small definition list of an object's numbers, booleans and short texts. */
function facts(title, o) {
  if (!o) return null;
  const rows = [];
  for (const [k, v] of Object.entries(o)) {
    if (typeof v === "number" || typeof v === "boolean" || typeof v === "string" || v === null) rows.push(el("dt", { text: k }), el("dd", { text: typeof v === "number" ? fmt(v, 5) : String(v) }));
    else if (Array.isArray(v) && v.length <= 4 && v.every((x) => typeof x === "number" || x === null)) rows.push(el("dt", { text: k }), el("dd", { text: `[${v.map((x) => fmt(x, 4)).join(", ")}]` }));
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
      el("div", { class: "facts-row" }, facts("Theorem 3.1 (DSMC)", a.dsmc), facts("Theorem 3.3 (PPF-DSMC)", a.ppf_dsmc)),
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

// ---------------------------------------------------------------- lessons

/** Lists the lessons. */
export async function setupLessons() {
  const list = $("#lesson-list");
  try {
    const lessons = await lessonList();
    list.replaceChildren(...lessons.map((l) => el("li", {}, el("button", { type: "button", class: "link", text: l.title, onclick: () => openLesson(l) }))));
  } catch (e) {
    list.replaceChildren(el("li", { text: e.message }));
  }
}

async function openLesson(l) {
  const box = $("#lesson");
  try {
    const { experiment, body } = await loadLesson(l.file);
    box.innerHTML = markdown(body);
    if (experiment) {
      const json = (await tools()).toJson(experiment);
      const load = () => {
        app.exp = JSON.parse(json);
        changed({ rerender: true });
        runNow();
        showTab("plots");
      };
      box.prepend(el("div", { class: "row" }, el("button", { type: "button", class: "primary", text: "Load this lesson's experiment and run it", onclick: load })));
    }
    box.focus({ preventScroll: true });
  } catch (e) {
    box.replaceChildren(el("p", { class: "error", text: `${l.file}: ${e.message}` }));
  }
}

// ---------------------------------------------------------------- files, share

/** Opens an experiment file (TOML or JSON: read by the full module). */
export async function openFile(f) {
  try {
    app.exp = JSON.parse((await tools()).toJson(await f.text()));
    changed({ rerender: true });
    status(`Opened ${f.name}`);
  } catch (e) {
    status(`${f.name}: ${e.message}`, "error");
  }
}

/** Applies the edited experiment file of the File box. */
export async function applyFileText() {
  try {
    app.exp = JSON.parse((await tools()).toJson($("#file-text").value));
    changed({ rerender: true });
    status("Applied the edited experiment file");
  } catch (e) {
    status(`Experiment file: ${e.message}`, "error");
  }
}

/** Puts the experiment in a share link (and the clipboard). */
export async function share() {
  const h = await encodeShare(JSON.stringify(app.exp));
  const url = `${location.origin}${location.pathname}#${h}`;
  history.replaceState(null, "", `#${h}`);
  $("#share-url").value = url;
  $("#share-box").hidden = false;
  $("#share-url").select();
  try {
    await navigator.clipboard.writeText(url);
    status("Share link copied: it carries the whole experiment");
  } catch {
    status("Share link ready below: copy it (it carries the whole experiment)");
  }
}

/** Downloads the trace of the run on screen as CSV. */
export async function exportCsv() {
  const cur = app.current;
  if (cur?.runId === undefined) return;
  const csv = await app.engine.call("csv", { runId: cur.runId });
  download(`${cur.exp.controller.kind}-trace.csv`, csv, "text/csv");
}

/** Saves the experiment as TOML (written by the full module) or JSON. */
export async function saveAs(format) {
  const text = JSON.stringify(app.exp);
  if (format === "toml") download("experiment.toml", (await tools()).toToml(text), "application/toml");
  else download("experiment.json", app.core.toJson(text), "application/json");
}
