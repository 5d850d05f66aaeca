// The state of the "Connect to a stage" panel (stage.js and its parts):
// the client, the live run, what this page queued; the panel's message line.

/** The longest run kept whole in the page, samples: longer ones keep only their envelope (the bridge's record has every sample). */
export const KEEP_WHOLE = 1_000_000;
/** Where the protocol's first four telemetry columns go (PROTOCOL.md, RunStarted); the rest are the law's signals. */
export const BASE = { y_d_um: "y_d", y_um: "y", u_v: "u", e_um: "e" };
/** The token a tab was opened with, kept for reloads once it is out of the address bar. */
export const TOKEN_KEY = "piezolab.bridge.token";
/** What a browser without WebUSB says, and where it points. */
export const NO_WEBUSB = "This browser has no WebUSB (Firefox and Safari do not offer it), so it cannot reach a board over USB: open the lab in Chrome or Edge, or run hw-bridge serve --backend serial:PATH on this computer with the board in DAQ mode and connect with its token above.";

/** The panel's state, one object its parts read and write. */
export const st = {
  /** The connected client (bridge.js), or null. */
  client: null,
  /** The run on the stage, as it arrives. */
  live: null,
  /** The last loop-timing message. */
  timing: null,
  /** run id → {exp, text} of runs this page queued. */
  ours: new Map(),
  /** {exp, text} of loads the queue has not named yet. */
  unnamed: [],
  /** True until the first queue message after connecting. */
  firstQueue: true,
  /** Finished stage runs: {run, summary, trip, observed}. */
  runs: [],
  /** Every trip seen. */
  trips: [],
};

/** offline | connecting | controller | observer. */
export const state = () => document.body.dataset.bridge ?? "offline";

/** The panel's message line. */
export function say(text, kind = "info") {
  const m = document.querySelector("#bridge-msg");
  m.textContent = text;
  m.dataset.kind = kind;
}
