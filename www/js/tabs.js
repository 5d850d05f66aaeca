// The tabs of the results area, with arrow-key navigation, and the page's
// folding columns: the experiment's panels on the left, the lesson on the
// right (beside the plots, so a task stays in view while its run does).

import { renderCompare } from "./compare.js";
import { drawLoop } from "./runs.js";
import { analyze } from "./analysis.js";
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
  // The skip link lands on the selected tab (the bar itself is not a stop).
  $("#tabs").tabIndex = -1;
  $("#tabs").addEventListener("focus", () => $("#tabs [aria-selected=true]")?.focus());
}

/** The plots follow a column that folds or opens (their width changed). */
function relayout() {
  requestAnimationFrame(() => {
    app.plots.resize();
    app.compareOverlay.resize();
  });
}

/** Folds or opens a side column: `cls` on the body, the toggle's state and text. */
function fold(cls, toggle, on, [openText, foldedText]) {
  document.body.classList.toggle(cls, on);
  toggle.setAttribute("aria-expanded", String(!on));
  toggle.textContent = on ? foldedText : openText;
  localStorage.setItem(`piezolab.${cls}`, on ? "1" : "");
  relayout();
}

const SIDE_TEXT = ["◂ Hide panels", "▸ Panels"];
const DOCK_TEXT = ["Hide ▸", "◂ Lesson"];

/** Below this width the lesson and the experiment's panels do not both fit beside the views. */
const THREE_COLUMNS_PX = 1500;

/**
 * Shows the lesson column (opened, not folded). On a screen too narrow for
 * three columns (a 1280 px projector) the experiment's panels fold, so the
 * plots and their figures keep their width; "▸ Panels" opens them again.
 * True when it folded them.
 */
export function openDock() {
  const wasOpen = document.body.classList.contains("lesson-open");
  $("#lesson-dock").hidden = false;
  document.body.classList.add("lesson-open");
  fold("dock-collapsed", $("#dock-toggle"), false, DOCK_TEXT);
  if (!wasOpen && innerWidth < THREE_COLUMNS_PX && !document.body.classList.contains("side-collapsed")) {
    fold("side-collapsed", $("#side-toggle"), true, SIDE_TEXT);
    localStorage.setItem("piezolab.side-collapsed", "");
    return true;
  }
  return false;
}

/** The folding columns' toggles; a fold is remembered across reloads. */
export function setupLayout() {
  const side = $("#side-toggle");
  const dock = $("#dock-toggle");
  side.addEventListener("click", () => fold("side-collapsed", side, !document.body.classList.contains("side-collapsed"), SIDE_TEXT));
  dock.addEventListener("click", () => fold("dock-collapsed", dock, !document.body.classList.contains("dock-collapsed"), DOCK_TEXT));
  $("#dock-close").addEventListener("click", () => {
    $("#lesson-dock").hidden = true;
    document.body.classList.remove("lesson-open");
    relayout();
    $("#tabbtn-lessons").focus();
  });
  if (localStorage.getItem("piezolab.side-collapsed")) fold("side-collapsed", side, true, SIDE_TEXT);
}
