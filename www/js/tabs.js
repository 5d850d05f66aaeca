// The tabs of the results area, with arrow-key navigation.

import { renderCompare } from "./compare.js";
import { drawLoop } from "./runs.js";
import { analyze } from "./tools.js";
import { $, app } from "./state.js";

const TABS = ["plots", "loop", "compare", "tune", "identify", "analysis", "lessons"];

/** Shows one tab (and draws what it shows). */
export function showTab(name) {
  for (const t of TABS) {
    const b = $(`#tabbtn-${t}`);
    const on = t === name;
    b.setAttribute("aria-selected", String(on));
    b.tabIndex = on ? 0 : -1;
    $(`#tab-${t}`).hidden = !on;
  }
  const cur = app.current;
  if (name === "loop" && cur?.cols) drawLoop(cur.cols, cur.summary.samples);
  if (name === "compare") renderCompare();
  if (name === "analysis") analyze();
  if (name === "plots") app.plots.resize();
  // These tabs' work is in the full module: the worker loads it now, so a
  // click in the tab does not wait for it.
  if (TOOL_TABS.includes(name)) app.engine.call("tools").catch(() => {});
}

/** The tabs whose requests the worker answers with the full module. */
const TOOL_TABS = ["loop", "tune", "identify", "analysis"];

export function setupTabs() {
  const bar = $("#tabs");
  bar.addEventListener("click", (ev) => {
    const b = ev.target.closest("[role=tab]");
    if (b) showTab(b.id.replace("tabbtn-", ""));
  });
  bar.addEventListener("keydown", (ev) => {
    const i = TABS.findIndex((t) => $(`#tabbtn-${t}`).getAttribute("aria-selected") === "true");
    const j = { ArrowRight: (i + 1) % TABS.length, ArrowLeft: (i + TABS.length - 1) % TABS.length, Home: 0, End: TABS.length - 1 }[ev.key];
    if (j === undefined) return;
    ev.preventDefault();
    showTab(TABS[j]);
    $(`#tabbtn-${TABS[j]}`).focus();
  });
}
