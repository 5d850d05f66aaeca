// The lab's state: one object every section reads and writes, so what is
// shared is named in one place (main.js fills it at boot), and the status line.

export const $ = (s) => document.querySelector(s);
export const clone = (o) => JSON.parse(JSON.stringify(o));

export const app = {
  /** The page's copy of the wasm (quick calls: registry, validation, TOML/JSON). */
  core: null,
  /** The worker (runs, tuning, identification, analysis). */
  engine: null,
  /** Core's registry: every law with its parameter specs. */
  laws: [],
  /** Core's stage and reference choices (presets, hysteresis models, example references, forces). */
  choices: null,
  /** Core's specs of the fixed tables' fields: run, stage and its model sub-tables, reference (`fieldSpecs()`). */
  fieldSpecs: null,
  /** Core's specs of the run's figures, in the metrics table's order (`metricSpecs()`). */
  metricSpecs: [],
  /** Core's specs of the Analysis tab's theorem figures, `{dsmc, ppf_dsmc}` (`analysisSpecs()`). */
  analysisSpecs: null,
  /** Core's signal specs of every law, `{kind: [spec]}` (specs.js `signalsOf` picks one law's). */
  signals: {},
  /** The experiment on the panels. */
  exp: null,
  /** Core's validate() answer for `exp`, or null while it is refused. */
  valid: null,
  /** The run on screen. */
  current: null,
  /** The animated run, if any. */
  anim: null,
  /** Runs kept for comparison (compare.js), and how many were ever kept (their ids). */
  kept: [],
  keptSeq: 0,
  /** The "Connect to a stage" panel (stage.js). */
  stage: null,
  /** The time plots of the Plots tab and of the Compare tab. */
  plots: null,
  compareOverlay: null,
  /** Normalised path → field element, for messages at a field. */
  fields: new Map(),
  /** The largest trace CSV the page writes, bytes (files.js CSV_MAX_BYTES; a test lowers it). */
  csvMaxBytes: undefined,
  /** The pending run of "run on every change". */
  autoTimer: null,
};

/** The law of the registry named `kind`. */
export const law = (kind) => app.laws.find((l) => l.kind === kind);

/** The status line. */
export function status(text, kind = "info") {
  const s = $("#status");
  s.textContent = text;
  s.dataset.kind = kind;
}
