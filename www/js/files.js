// Files and links: open, apply and save the experiment file, the share
// link (the experiment and the comparison), the trace CSV export.

import { download, encodeCompare, encodeShare } from "./share.js";
import { changed } from "./panels.js";
import { $, app, status } from "./state.js";
import { tools } from "./engine.js";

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

/**
 * Puts the experiment in a share link (and the clipboard), with the kept
 * simulated runs when there are any: the page that opens it runs them again
 * (bit for bit the same) and compares them. A stage run cannot be run again
 * from a link and is left out (said in the status line).
 */
export async function share() {
  let h = await encodeShare(JSON.stringify(app.exp));
  const sim = app.kept.filter((r) => r.exp && !r.stage);
  const left = app.kept.length - sim.length;
  if (sim.length) h += `&${await encodeCompare(JSON.stringify(sim.map((r) => ({ exp: r.exp, name: r.name }))))}`;
  // The link goes to the box and the clipboard, not to this page's
  // address: a reload here finds the lab as it was left (store.js), with
  // the edits made after sharing.
  const url = `${location.origin}${location.pathname}${location.search}#${h}`;
  $("#share-url").value = url;
  $("#share-box").hidden = false;
  $("#share-url").select();
  const what = `the whole experiment${sim.length ? ` and the ${sim.length} kept run${sim.length === 1 ? "" : "s"} to compare` : ""}${left ? ` (not the ${left} stage run${left === 1 ? "" : "s"}: a link cannot run them again)` : ""}`;
  try {
    await navigator.clipboard.writeText(url);
    status(`Share link copied: it carries ${what}`);
  } catch {
    status(`Share link ready below: copy it (it carries ${what})`);
  }
}

/** Rows of the trace CSV per slice the worker writes (about 30 MB of text). */
const CSV_SLICE_ROWS = 200_000;
/** The largest trace CSV the page assembles, bytes: past it the browser's memory is the limit, and hw-bridge streams to disk. */
export const CSV_MAX_BYTES = 1 << 30;

/**
 * Downloads the trace of the run on screen as CSV, written by the worker a
 * slice of rows at a time into one Blob (no single string: a 5 M-row trace
 * passes a JS string's length limit). A trace whose CSV would pass
 * [`CSV_MAX_BYTES`] is refused with what to run instead.
 */
export async function exportCsv() {
  const cur = app.current;
  if (cur?.runId === undefined) return;
  const parts = [];
  let bytes = 0;
  // Every row of the trace: the run's, then the ramp after a trip, if any.
  let rows = cur.summary.samples;
  try {
    for (let from = 0; from === 0 || from < rows; from += CSV_SLICE_ROWS) {
      const part = await app.engine.call("csvRows", { runId: cur.runId, from, to: from + CSV_SLICE_ROWS });
      rows = part.rows;
      parts.push(part.bytes);
      bytes += part.bytes.byteLength;
      // The first slice tells the size of the whole.
      const done = Math.max(1, Math.min(rows, from + CSV_SLICE_ROWS));
      const estimate = (bytes / done) * rows;
      const cap = app.csvMaxBytes ?? CSV_MAX_BYTES;
      if (estimate > cap) {
        const mb = (x) => (x >= 2 ** 30 ? `${(x / 2 ** 30).toFixed(1)} GB` : `${(x / 2 ** 20).toFixed(0)} MB`);
        return status(`The trace CSV of this run would be about ${mb(estimate)}, more than the page writes (${mb(cap)}): run it with hw-bridge run FILE --csv (it streams to disk), or export a shorter run`, "error");
      }
      if (rows > CSV_SLICE_ROWS) status(`Writing the trace CSV: ${done.toLocaleString("en")} of ${rows.toLocaleString("en")} rows…`);
    }
  } catch (err) {
    return status(`The trace CSV could not be written: ${err.message}`, "error");
  }
  download(`${cur.exp.controller.kind}-trace.csv`, new Blob(parts, { type: "text/csv" }), "text/csv");
  status(`Exported the trace CSV: ${rows.toLocaleString("en")} rows, ${(bytes / 2 ** 20).toFixed(1)} MB`);
}

/** Saves the experiment as TOML (written by the full module) or JSON. */
export async function saveAs(format) {
  const text = JSON.stringify(app.exp);
  if (format === "toml") download("experiment.toml", (await tools()).toToml(text), "application/toml");
  else download("experiment.json", app.core.toJson(text), "application/json");
}
