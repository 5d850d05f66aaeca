// "Connect to a stage", the live run: its telemetry plotted as it arrives
// (an envelope redrawn at animation rate, every sample kept up to
// KEEP_WHOLE), its trips, its summary shown and kept in Compare, and the
// samples that reached the page saved as CSV.

import { Decimator, DECIMATE_BUCKETS, fmt } from "./plots.js";
import { el } from "./form.js";
import { tools } from "./engine.js";
import { timeOf } from "./measures.js";
import { draw, labelOf, showRun, stopAnim } from "./runs.js";
import { keep } from "./compare.js";
import { showTab } from "./tabs.js";
import { BASE, KEEP_WHOLE, say, st } from "./stage-state.js";
import { $, app, status } from "./state.js";

export function showTrip(m) {
  const ts = st.live?.run === m.run ? st.live.ts : null;
  const at = ts ? ` (t = ${fmt(m.k * ts, 4)} s)` : "";
  const safe = st.client?.welcome ? ` The output ramps to ${fmt(st.client.welcome.stage.u_safe_v)} V at the slew limit and the stage parks.` : "";
  const text = `Stage tripped: run #${m.run} at sample ${m.k}${at}: ${m.message} (reason ${m.reason}).${safe}`;
  st.trips.push({ ...m, text });
  if (st.live?.run === m.run) st.live.trip = m;
  const list = $("#bridge-trips");
  list.querySelector(".empty")?.remove();
  const banner = $("#trip");
  banner.replaceChildren(el("strong", { text: "TRIP " }), text, " ", el("button", { type: "button", class: "small", text: "Dismiss", onclick: () => { banner.hidden = true; } }));
  banner.hidden = false;
  list.prepend(el("li", { "data-run": m.run, "data-k": m.k, "data-reason": m.reason, text }));
  while (list.children.length > 10) list.lastChild.remove();
  status(`Stage run #${m.run} tripped at sample ${m.k}: see the message above the plots`, "error");
}
export function startLive(m) {
  stopAnim();
  const n = m.samples;
  const ts = m.ts_s;
  const whole = n <= KEEP_WHOLE;
  const signals = m.columns.filter((c) => !(c in BASE));
  const mk = () => new Float64Array(whole ? n : 0);
  const cols = { ts, y_d: mk(), y: mk(), u: mk(), e: mk(), signals: Object.fromEntries(signals.map((s) => [s, mk()])) };
  // Where each telemetry column goes.
  const dst = m.columns.map((c) => (c in BASE ? cols[BASE[c]] : cols.signals[c]));
  const mine = st.ours.has(m.run) || st.client?.runs().some((r) => r.run === m.run && r.owner === st.client.welcome?.client);
  const kind = st.client?.runs().find((r) => r.run === m.run)?.controller_kind;
  st.live = {
    run: m.run, kind, n, ts, columns: m.columns, whole, cols, dst, signals,
    dec: n > 2 * DECIMATE_BUCKETS ? new Decimator(n, DECIMATE_BUCKETS, ts, signals) : null,
    t: n > 2 * DECIMATE_BUCKETS ? null : timeOf(n, ts),
    k: 0, received: 0, dirty: false, ended: false, shown: true, trip: null, mine,
  };
  $("#trip").hidden = true;
  app.plots.xRange = [0, (n - 1) * ts];
  app.plots.zoomed = false;
  // The metrics on screen are another run's until the Summary comes.
  $("#metrics").replaceChildren(el("p", { class: "hint", text: `The metrics of stage run #${m.run} appear when the stage sends its summary, at the end of the run.` }));
  $("#warnings").hidden = true;
  $("#keep").disabled = true;
  $("#csv").disabled = true;
  $("#results").dataset.state = "stage";
  if (mine) showTab("plots");
  status(`Stage run #${m.run} live on ${st.client?.welcome?.backend ?? "the stage"}: ${n} samples at Ts = ${fmt(ts * 1e3)} ms${mine ? "" : " (queued by another client)"}`);
  requestAnimationFrame(frame);
}
export function pushLive(m) {
  const l = st.live;
  if (!l || l.ended || m.run !== l.run) return; // a run joined late: its start (and columns) were not seen
  const c = m.cols;
  if (c !== l.columns.length) return say(`Telemetry of run #${m.run} has ${c} columns, its start named ${l.columns.length}: ignored`, "error");
  const rows = Math.min(m.rows, l.n - m.first_k);
  if (rows <= 0) return;
  const v = m.values;
  // Each column into its array: in place when the run is kept whole, else
  // into this batch's own arrays for the envelope.
  const at = l.whole ? m.first_k : 0;
  const into = l.whole ? l.dst : l.columns.map(() => new Float64Array(rows));
  for (let j = 0; j < c; j++) {
    const d = into[j];
    for (let r = 0, i = j; r < rows; r++, i += c) d[at + r] = v[i];
  }
  if (l.dec) {
    const part = (a) => a.subarray(at, at + rows);
    const col = (name) => part(into[l.columns.indexOf(name)]);
    l.dec.push({ k0: m.first_k, y_d: col("y_d_um"), y: col("y_um"), u: col("u_v"), e: col("e_um"), signals: Object.fromEntries(l.signals.map((s) => [s, col(s)])) });
  }
  l.k = Math.max(l.k, m.first_k + rows);
  l.received += rows;
  $("#bridge-save").hidden = !l.whole;
  l.dirty = true;
}
function frame() {
  const l = st.live;
  if (!l || l.ended) return;
  if (l.dirty && l.shown) {
    l.dirty = false;
    if (l.dec) draw(l.dec.cols, l.dec.length(), l.dec.t, false, l.kind);
    else draw(l.cols, l.k, l.t, false, l.kind);
  }
  $("#bridge-live").textContent = `run #${l.run}: ${fmt(l.k * l.ts, 4)} s of ${fmt(l.n * l.ts, 4)} s (${l.received} of ${l.n} samples received)${l.trip ? ` · tripped at sample ${l.trip.k}` : ""}`;
  requestAnimationFrame(frame);
}
export function finishLive(m) {
  const s = m.summary;
  const l = st.live?.run === m.run ? st.live : null;
  if (l) l.ended = true;
  // A tuning's particle: a run of its own while the queue runs the tuning.
  // Plotted st.live, not kept (a swarm would fill Compare); the tuning's
  // result comes as tuneResult.
  const running = st.client?.queue.running;
  if (running && running.run !== m.run) {
    $("#bridge-live").textContent = `particle run ${m.run} of tuning #${running.run}: RMSTE ${fmt(s.metrics.rmste_ss_um)} µm${s.trips?.length ? ", tripped" : ""}`;
    return;
  }
  const mine = st.ours.get(m.run);
  const e = mine?.exp ?? null;
  const trip = l?.trip ?? st.trips.find((t) => t.run === m.run) ?? null;
  const backend = st.client?.welcome?.backend ?? "the stage";
  // A run that ended before its last sample without a trip was stopped
  // (the Stop button, or another client's): it is not "done".
  const stopped = !trip && l !== null && s.samples < l.n;
  const end = trip ? "tripped" : stopped ? `stopped after ${s.samples} of ${l.n} samples` : "done";
  const label = `stage run ${m.run}: ${e ? labelOf(e) : s.controller}${trip ? ", tripped" : stopped ? ", stopped" : ""}`;
  // Every sample, when the run was kept whole and none went missing.
  const cols = l?.whole && l.received >= Math.min(l.n, s.samples) ? l.cols : null;
  const r = { summary: s, cols, exp: e, label, short: "stage", stage: { run: m.run, backend, timing: st.timing, trip } };
  st.runs.push({ run: m.run, summary: s, trip, observed: !mine });
  // On the time plots only if its live plot is there (not for a run joined
  // late, nor one a local run took the plots from).
  if (l?.shown) showRun(r, e);
  keep(r);
  $("#bridge-live").textContent = `run #${m.run} ${end}: ${s.samples} samples, RMSTE ${fmt(s.metrics.rmste_ss_um)} µm, digest ${s.digest}`;
  status(`Stage run #${m.run} on ${backend} ${end}: ${s.samples} samples · RMSTE ${fmt(s.metrics.rmste_ss_um)} µm · kept in Compare${cols ? "" : " (metrics only: the bridge's record has the samples)"}`);
  if ($("#results").dataset.state === "stage") $("#results").dataset.state = "done";
}
/** The samples of the last live run that reached the page, as core's trace CSV. */
export async function saveReceived() {
  const l = st.live;
  if (!l?.whole || !l.received) return;
  const n = l.k;
  const c = l.columns.length;
  const values = new Float64Array(n * c);
  for (let j = 0; j < c; j++) {
    const col = l.dst[j];
    for (let r = 0; r < n; r++) values[r * c + j] = col[r];
  }
  const csv = (await tools()).telemetryCsv(l.ts, l.columns, values);
  window.piezolab.stage.saved = csv;
  const a = el("a", { href: URL.createObjectURL(new Blob([csv], { type: "text/csv" })), download: `stage-run-${l.run}-received.csv` });
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}