// The open-loop sweep of the u–y tab (Fig. 1.2): the panels' stage, or one
// copy of it per hysteresis model, driven without a controller.

import { COLORS, figuresTable, zoomableXY } from "./plots.js";
import { rangesRows } from "./runs.js";
import { sweepInput, timeOf } from "./measures.js";
import { fieldDefault } from "./specs.js";
import { checkInput, readInputs } from "./toolfields.js";
import { $, app, clone, status } from "./state.js";

/** The preset of an experiment's stage: its own, or core's default. */
export const presetOf = (e) => e.stage.preset ?? fieldDefault(app.fieldSpecs.stage, "preset");

/** Sweeps the panels' stage, or one copy of it per hysteresis model, and draws y against u. */
export async function sweep(everyModel) {
  if (!app.valid) return status("The experiment is refused: fix it first.", "error");
  const v = readInputs(["#sw-peak", "#sw-n", "#sw-f"]);
  if (!v) return status("The sweep is refused: see the message at its field", "error");
  const ts = app.valid.ts;
  const max = app.fieldSpecs.sweep_max_samples ?? 2_000_000;
  const n = Math.round(v["#sw-n"] / v["#sw-f"] / ts);
  const long = checkInput("#sw-f", (f) => (n > max ? `${v["#sw-n"]} cycles at ${f} Hz are ${n.toLocaleString("en")} samples; a sweep has at most ${max.toLocaleString("en")}: raise f or sweep fewer cycles` : null));
  if (long === null) return status("The sweep is refused: see the message at its field", "error");
  const u = sweepInput({ peak: v["#sw-peak"], f: v["#sw-f"], cycles: v["#sw-n"], shrink: $("#sw-shrink").checked }, ts);
  const kinds = everyModel ? app.choices.hysteresis : [app.exp.stage.hysteresis ?? null];
  const texts = kinds.map((h) => {
    const e = clone(app.exp);
    if (h === null) delete e.stage.hysteresis;
    else e.stage.hysteresis = h;
    return JSON.stringify(e);
  });
  try {
    const ys = await app.engine.call("sweep", { texts, u });
    const series = ys.map((y, i) => ({ x: u, y, label: kinds[i] ?? "preset's hysteresis", color: COLORS[i % COLORS.length] }));
    zoomableXY(
      $("#sweep-plot"),
      { title: `Open-loop u–y of the ${presetOf(app.exp)} stage at ${v["#sw-f"]} Hz`, xLabel: "u (V)", yLabel: "y (µm)", height: 420, series },
      { t: timeOf(u.length, ts), figures: figuresTable("The sweep's figures as a table", ["model", "samples", "u min (V)", "u max (V)", "y min (µm)", "y max (µm)"], rangesRows(series)) },
    );
    status(`Swept ${u.length} samples open loop${everyModel ? ` for ${kinds.length} hysteresis models` : ""}`);
  } catch (err) {
    status(err.message, "error");
  }
}
