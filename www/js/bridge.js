// The lab's road to a real stage: one client interface, one transport a road.
// This file holds the interface's contract (LabClient) and its two
// transports: WebSocketStage to `hw-bridge serve`, WebUsbStage to a
// piezolab board that runs the law itself (web/src/usb.rs frames the same
// lab protocol for USB). The bytes are core's: every frame is encoded and decoded by the
// page's copy of the wasm (engine.js `core`: encodeClient, decodeServer), so
// nothing here knows a byte layout (core/src/protocol/PROTOCOL.md does).
//
// A stage client:
//   connect()            → Promise<welcome>  {client, role, backend, stage: {u_min_v, …, min_ts_s}, watchdog_ms, …}
//   disconnect()           closes; the "close" event follows
//   run(text)            → Promise<run id>   load, then start (the controller's road)
//   load(text)           → Promise<run id | null>  queue an experiment file (TOML or JSON)
//   tune(text, request) → Promise<run id | null>  queue a PSO tuning on the stage
//                          (request: core's TuneRequest, {} for the defaults)
//   start() stop() estop() setParam(name, value) takeControl() release()
//   queueStatus() cancel(run)
//                        → Promise, resolved by the stage's Ack, rejected
//                          with a StageError {code, path, message}
//   on(type, fn)         → off(); types and their event objects (core's fields):
//     welcome    {client, role, backend, stage, watchdog_ms, max_frame}
//     role       {role: "controller" | "observer"}
//     queue      {running: RunInfo | null, waiting: [RunInfo]}  RunInfo {run, owner, controller_kind, samples, ts_s}
//     runStarted {run, samples, ts_s, columns: ["y_d_um", "y_um", "u_v", "e_um", …the law's signals]}
//     telemetry  {run, first_k, cols, rows, values: Float64Array (row-major)}
//     timing     {run, rate_hz, p50_us, p99_us, p999_us, max_us, overruns, samples}
//     trip       {run, k, reason, message}
//     summary    {run, json, summary: the `hw-bridge run --json` object}
//     paramSet   {run, name, value, live}
//     tuneProgress {run, iteration, iterations, evaluations, best_cost}
//     tuneResult {run, json, result: the `hw-bridge tune --json` object}
//                (a tuning's particles are runs of their own: runStarted …
//                summary, while the queue's running entry is the tuning)
//     error      StageError: a push the stage could not be understood by, or
//                a refusal of a request nobody waits for
//     close      {code, reason, byUser} (after a completed connect())
//   connected, role, welcome, queue: the latest state
// While it controls the stage the client feeds the stage's watchdog with a
// heartbeat every HEARTBEAT_MS.

/** A request the stage refused, or a connection that failed. */
export class StageError extends Error {
  /**
   * @param {string} message for people
   * @param {{code?: string, path?: string}} o `code`: the protocol's error
   *   code name (refused, busy, notController, …), or unreachable, protocol,
   *   timeout, closed for the transport's own failures; `path`: the key at fault
   */
  constructor(message, { code = "internal", path = "" } = {}) {
    super(message);
    this.name = "StageError";
    this.code = code;
    this.path = path;
  }
}

/** How often the controlling client feeds the watchdog, ms. */
export const HEARTBEAT_MS = 100;
/** How long a request may wait for its Ack, ms (a Load carries a file: longer). */
const REQUEST_MS = 10000;
const LOAD_MS = 30000;
const HELLO_MS = 5000;

/** The token in the page's own URL (`?token=…`), or "". */
export function tokenFromUrl(loc = location) {
  return new URLSearchParams(loc.search).get("token") ?? "";
}

/** The bridge's WebSocket for a token: the page's own origin + /ws. */
export function bridgeUrl(token, loc = location) {
  const scheme = loc.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${loc.host}/ws?token=${encodeURIComponent(token)}`;
}

/** A URL as it may be shown: without its token. */
const shown = (url) => url.replace(/([?&]token=)[^&]*/, "$1…");

/** The events of a stage client: on(type, fn) → off, emit(type, value). */
class Events {
  constructor() {
    this.handlers = new Map();
  }

  on(type, fn) {
    if (!this.handlers.has(type)) this.handlers.set(type, new Set());
    this.handlers.get(type).add(fn);
    return () => this.handlers.get(type)?.delete(fn);
  }

  emit(type, value) {
    for (const fn of this.handlers.get(type) ?? []) {
      try {
        fn(value);
      } catch (e) {
        // One handler's bug must not stop the others, nor the socket.
        console.error(`stage client: a ${type} handler failed`, e);
      }
    }
  }
}

/**
 * A timer that keeps its pace in a background tab: the page's own timers are
 * throttled to one a second there (which would trip a 500 ms watchdog),
 * a worker's are not. Falls back to the page's timer.
 */
class Ticker {
  constructor(fn) {
    this.fn = fn;
    this.worker = null;
    this.timer = null;
  }

  start(ms) {
    this.stop();
    try {
      this.worker = new Worker(new URL("./ticker.js", import.meta.url));
      this.worker.onmessage = () => this.fn();
      this.worker.postMessage(ms);
    } catch {
      this.worker = null;
      this.timer = setInterval(this.fn, ms);
    }
  }

  stop() {
    this.worker?.terminate();
    this.worker = null;
    clearInterval(this.timer);
    this.timer = null;
  }
}

/**
 * The lab protocol's client, whatever carries its frames: requests,
 * replies, pushes, the handshake and the heartbeat. A transport (a
 * subclass) opens and closes its road and moves whole frames:
 *   openTransport(h)   opens; then h.onOpen(), h.onFrame(bytes) for every
 *                      frame received, h.onClose({code, reason}, opened) once
 *   isOpen()           true while frames can go
 *   sendFrame(bytes)   sends one frame
 *   closeTransport(r)  closes (h.onClose follows)
 *   unreachable(ev)    the StageError of a road that did not open
 */
class LabClient extends Events {
  /**
   * @param core the page's wasm (engine.js `core`)
   * @param {{name?: string}} o a name for the stage's log and queue
   */
  constructor(core, { name = "lab" } = {}) {
    super();
    this.core = core;
    this.name = name;
    this.opening = false;
    this.seq = 0;
    this.pending = new Map(); // seq → {resolve, reject, timer, kind}
    this.quiet = new Set(); // seqs of heartbeats: their Acks are expected and dropped
    this.welcome = null;
    this.role = null;
    this.queue = { running: null, waiting: [] };
    this.byUser = false;
    this.ready = false;
    this.ticker = new Ticker(() => this.heartbeat());
  }

  get connected() {
    return this.welcome !== null && this.isOpen();
  }

  /** Opens the road and says Hello; resolves with the Welcome once it is acknowledged. */
  connect() {
    if (this.opening || this.isOpen()) return Promise.reject(new StageError("already connected", { code: "busy" }));
    this.opening = true;
    this.byUser = false;
    return new Promise((resolve, reject) => {
      let settled = false;
      this.handshake = (err) => {
        if (settled) return;
        settled = true;
        this.handshake = null;
        if (err) {
          reject(err);
          this.closeTransport("not a lab protocol peer");
        } else {
          this.ready = true;
          this.opening = false;
          resolve(this.welcome);
        }
      };
      // Called at once, inside the caller's user gesture (WebUSB's chooser needs it).
      this.openTransport({
        onOpen: () => {
          this.hello = this.core.encodeClient({ kind: "hello", name: this.name }, this.nextSeq());
          const seq = this.seq;
          this.expect(seq, "hello", HELLO_MS).then(
            () => this.handshake?.(this.welcome ? null : new StageError("the stage acknowledged Hello without a Welcome", { code: "protocol" })),
            (e) => this.handshake?.(e),
          );
          this.sendFrame(this.hello);
        },
        onFrame: (bytes) => this.receive(bytes),
        onClose: (ev, opened) => {
          this.opening = false;
          this.handshake?.(
            opened
              ? new StageError(`the stage closed the connection during the handshake (code ${ev.code}${ev.reason ? `: ${ev.reason}` : ""})`, { code: "closed" })
              : this.unreachable(ev),
          );
          this.closed(ev);
        },
      });
    });
  }

  /** Closes the connection (the stage parks if this client drove it). */
  disconnect() {
    this.byUser = true;
    this.ticker.stop();
    this.closeTransport("the lab disconnected");
  }

  /** Queues an experiment file; resolves with its run id (from the queue the bridge pushed), or null. */
  load(text) {
    return this.queued({ kind: "load", text });
  }

  /** Queues a PSO tuning of the experiment's controller on the stage; resolves like load(). */
  tune(text, request = {}) {
    return this.queued({ kind: "tune", text, request: JSON.stringify(request) });
  }

  /** Sends a request that queues a run; its id is the new run of ours in the queue pushed before the Ack. */
  async queued(msg) {
    const before = new Set(this.runs().map((r) => r.run));
    await this.request(msg, LOAD_MS);
    const mine = this.runs().filter((r) => r.owner === this.welcome?.client && !before.has(r.run));
    return mine.length ? Math.max(...mine.map((r) => r.run)) : null;
  }

  /** Queues an experiment and starts the queue (controller only). */
  async run(text) {
    const id = await this.load(text);
    await this.start();
    return id;
  }

  start() { return this.request({ kind: "start" }); }
  stop() { return this.request({ kind: "stop" }); }
  estop() { return this.request({ kind: "estop" }); }
  setParam(name, value) { return this.request({ kind: "setParam", name, value }); }
  takeControl() { return this.request({ kind: "takeControl" }); }
  release() { return this.request({ kind: "release" }); }
  queueStatus() { return this.request({ kind: "queueStatus" }); }
  cancel(run) { return this.request({ kind: "cancel", run }); }

  // ------------------------------------------------------------ internals

  /** Every run the last queue named, running first. */
  runs() {
    const q = this.queue;
    return [...(q.running ? [q.running] : []), ...q.waiting];
  }

  nextSeq() {
    // Any u32 but 0, which a push carries.
    this.seq = this.seq >= 0xffffffff ? 1 : this.seq + 1;
    return this.seq;
  }

  /** Waits for the Ack (or Error) of request `seq`. */
  expect(seq, kind, ms) {
    return new Promise((resolve, reject) => {
      const timer = setTimeout(() => {
        this.pending.delete(seq);
        reject(new StageError(`the stage did not answer ${kind} within ${ms / 1000} s`, { code: "timeout" }));
      }, ms);
      this.pending.set(seq, { resolve, reject, timer, kind });
    });
  }

  /** Sends a request; resolves on its Ack, rejects with a StageError. */
  request(msg, ms = REQUEST_MS) {
    if (!this.connected) return Promise.reject(new StageError("not connected to a stage", { code: "closed" }));
    const frame = this.core.encodeClient(msg, this.nextSeq());
    const p = this.expect(this.seq, msg.kind, ms);
    this.sendFrame(frame);
    return p;
  }

  /** Feeds the watchdog; its Ack is dropped. */
  heartbeat() {
    if (!this.connected || this.role !== "controller") return;
    this.sendFrame(this.core.encodeClient({ kind: "heartbeat" }, this.nextSeq()));
    this.quiet.add(this.seq);
    // A bridge that never answers must not make this set grow.
    if (this.quiet.size > 64) this.quiet.delete(this.quiet.values().next().value);
  }

  setRole(role) {
    this.role = role;
    if (role === "controller") this.ticker.start(HEARTBEAT_MS);
    else this.ticker.stop();
  }

  receive(bytes) {
    let m;
    try {
      m = this.core.decodeServer(bytes);
    } catch (e) {
      if (this.handshake) {
        const echo = this.hello && bytes.length === this.hello.length && bytes.every((b, i) => b === this.hello[i]);
        return this.handshake(
          new StageError(
            echo
              ? "The bridge echoed the lab's Hello back instead of answering it: this hw-bridge serves /ws with its stand-in, not the session hub that drives a stage."
              : `The bridge answered, but not in the lab protocol (version ${this.core.protocolVersion()}): ${e.message}`,
            { code: "protocol" },
          ),
        );
      }
      return this.emit("error", new StageError(`a frame from the bridge did not decode: ${e.message}`, { code: e.code ?? "malformed" }));
    }
    switch (m.kind) {
      case "ack":
      case "error": {
        const err = m.kind === "error" ? new StageError(m.message, { code: m.code, path: m.path }) : null;
        const p = this.pending.get(m.seq);
        if (p) {
          this.pending.delete(m.seq);
          clearTimeout(p.timer);
          if (err) p.reject(err);
          else p.resolve();
        } else if (this.quiet.delete(m.seq) && !err) {
          // a heartbeat's Ack
        } else if (err) {
          this.emit("error", err);
        }
        return;
      }
      case "welcome":
        this.welcome = m;
        this.setRole(m.role);
        return this.emit("welcome", m);
      case "role":
        this.setRole(m.role);
        return this.emit("role", m);
      case "queue":
        this.queue = m;
        return this.emit("queue", m);
      case "summary":
      case "tuneResult":
        try {
          m[m.kind === "summary" ? "summary" : "result"] = JSON.parse(m.json);
        } catch (e) {
          return this.emit("error", new StageError(`the ${m.kind} of run ${m.run} is not JSON: ${e.message}`, { code: "malformed" }));
        }
        return this.emit(m.kind, m);
      default:
        return this.emit(m.kind, m);
    }
  }

  closed(ev) {
    this.ticker.stop();
    for (const p of this.pending.values()) {
      clearTimeout(p.timer);
      p.reject(new StageError("the connection to the stage closed", { code: "closed" }));
    }
    this.pending.clear();
    this.quiet.clear();
    const was = this.ready;
    this.ready = false;
    this.welcome = null;
    this.role = null;
    // A failed handshake is connect()'s rejection; a close after it, an event.
    if (was) this.emit("close", { code: ev.code, reason: ev.reason, byUser: this.byUser, transport: this.transport });
  }
}

/** The stage behind `hw-bridge serve`, over its WebSocket (binary frames of the lab protocol). */
export class WebSocketStage extends LabClient {
  /**
   * @param core the page's wasm (engine.js `core`)
   * @param {{token: string, url?: string, name?: string}} o the token (from
   *   the page's URL or pasted), the WebSocket URL (default: this page's
   *   origin + /ws), a name for the bridge's log and queue
   */
  constructor(core, { token, url = bridgeUrl(token), name = "lab" }) {
    super(core, { name });
    this.url = url;
    this.ws = null;
    this.transport = "websocket";
  }

  isOpen() {
    return this.ws?.readyState === WebSocket.OPEN;
  }

  openTransport(h) {
    const ws = new WebSocket(this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    let opened = false;
    ws.onopen = () => {
      opened = true;
      h.onOpen();
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") return this.emit("error", new StageError("the bridge sent a text message: not part of the lab protocol", { code: "malformed" }));
      h.onFrame(new Uint8Array(ev.data));
    };
    // The close event that follows an error says what happened.
    ws.onerror = () => {};
    ws.onclose = (ev) => {
      this.ws = null;
      h.onClose({ code: ev.code, reason: ev.reason }, opened);
    };
  }

  unreachable() {
    return new StageError(`could not open ${shown(this.url)}`, { code: "unreachable" });
  }

  sendFrame(bytes) {
    this.ws?.send(bytes);
  }

  closeTransport(reason) {
    this.ws?.close(1000, reason);
  }
}

/** True if this browser can reach a board over WebUSB (Chrome, Edge; not Firefox or Safari). */
export function webUsbAvailable(core) {
  return core.usbAvailable();
}

/**
 * A piezolab board over WebUSB: the board runs the law itself and speaks
 * the same lab protocol, framed for USB by core (web/src/usb.rs). No
 * program on the PC. connect() must be called from a user gesture (the
 * browser's device chooser). An unplugged board closes with
 * {code: 0, reason: "the board was unplugged…"}.
 */
export class WebUsbStage extends LabClient {
  constructor(core, { name = "lab" } = {}) {
    super(core, { name });
    this.link = null;
    this.h = null;
    this.transport = "usb";
    this.onDisconnect = null;
  }

  isOpen() {
    return this.link !== null;
  }

  openTransport(h) {
    this.h = h;
    let chosen;
    try {
      chosen = this.core.requestBoard();
    } catch (e) {
      queueMicrotask(() => h.onClose({ code: 0, reason: e.message }, false));
      return;
    }
    chosen.then(
      (link) => {
        this.link = link;
        this.onDisconnect = (ev) => {
          if (this.link && this.link.isDevice(ev.device)) this.end("the board was unplugged");
        };
        navigator.usb.addEventListener("disconnect", this.onDisconnect);
        this.readLoop(link);
        h.onOpen();
      },
      (e) => h.onClose({ code: 0, reason: e.message }, false),
    );
  }

  async readLoop(link) {
    while (this.link === link) {
      let frames;
      try {
        frames = await link.receive();
      } catch (e) {
        if (this.link === link) this.end(e.message);
        return;
      }
      for (const f of frames) {
        if (this.link !== link) return;
        if (f instanceof Uint8Array) this.h.onFrame(f);
        else this.emit("error", new StageError(f.message, { code: "malformed" }));
      }
    }
  }

  unreachable(ev) {
    return new StageError(`could not open a board over USB: ${ev.reason}`, { code: "unreachable" });
  }

  sendFrame(bytes) {
    const link = this.link;
    link?.send(bytes).catch((e) => {
      if (this.link === link) this.end(e.message);
    });
  }

  closeTransport(reason) {
    this.end(reason);
  }

  /** Ends the link once: closes the device, then the client's close. */
  end(reason) {
    const link = this.link;
    if (!link) return;
    this.link = null;
    if (this.onDisconnect) navigator.usb.removeEventListener("disconnect", this.onDisconnect);
    this.onDisconnect = null;
    link.close().catch(() => {}).finally(() => link.free?.());
    this.h?.onClose({ code: 0, reason }, true);
  }
}
