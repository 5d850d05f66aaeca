// A scripted session hub for the browser tests. Playwright routes a page's
// WebSocket to it (page.routeWebSocket), so the lab's stage UI is driven end
// to end without the bridge's own hub: connect, roles, the queue, live
// telemetry to every client, timing, trips, the e-stop, the summary, control
// passed on, the connection going away.
//
// It speaks the lab protocol from the byte layouts of
// core/src/protocol/PROTOCOL.md, written here independently of core's codec;
// the page decodes with core (wasm), so the two must agree. A run is played
// from `hw-bridge run FILE --json --csv`: every sample of the CSV as
// telemetry, paced in real time, and the summary exactly as `run --json`
// prints it. The watchdog trips a run when the controlling client is silent
// for `watchdogMs`, as the hub's does.

import { execFile } from "node:child_process";
import { promisify } from "node:util";
import { readFileSync, writeFileSync } from "node:fs";
import { join } from "node:path";

const run = promisify(execFile);
const VERSION = 1;
const K = {
  HELLO: 0x01, LOAD: 0x02, START: 0x03, STOP: 0x04, ESTOP: 0x05, SET_PARAM: 0x06, TAKE: 0x07, RELEASE: 0x08, HEARTBEAT: 0x09, QUEUE_STATUS: 0x0a, CANCEL: 0x0b,
  WELCOME: 0x81, ACK: 0x82, ERROR: 0x83, ROLE: 0x84, QUEUE: 0x85, RUN_STARTED: 0x86, TELEMETRY: 0x87, TRIP: 0x88, TIMING: 0x89, SUMMARY: 0x8a,
};
const ERR = { UNKNOWN_KIND: 4, OUT_OF_ORDER: 6, NOT_CONTROLLER: 7, REFUSED: 8, BUSY: 9, NOT_FOUND: 10 };
/** The scripted hub's trip reasons (core's safety::TripReason codes are the real hub's). */
export const TRIP = { ESTOP: 1, WATCHDOG: 2 };

/** Little-endian writer of one frame. */
class Frame {
  constructor(kind, seq = 0) {
    this.parts = [];
    this.u8(kind).u8(VERSION).u16(0).u32(seq);
  }
  put(n, f) { const b = Buffer.alloc(n); f(b); this.parts.push(b); return this; }
  u8(v) { return this.put(1, (b) => b.writeUInt8(v)); }
  u16(v) { return this.put(2, (b) => b.writeUInt16LE(v)); }
  u32(v) { return this.put(4, (b) => b.writeUInt32LE(v)); }
  u64(v) { return this.put(8, (b) => b.writeBigUInt64LE(BigInt(v))); }
  f64(v) { return this.put(8, (b) => b.writeDoubleLE(v)); }
  str(s) { const b = Buffer.from(s, "utf8"); this.u32(b.length); this.parts.push(b); return this; }
  runInfo(r) { return this.u32(r.run).u32(r.owner).str(r.kind).u64(r.samples).f64(r.ts); }
  bytes() { return Buffer.concat(this.parts); }
}

/** The header and payload of a client frame (only what the hub reads). */
function parse(buf) {
  const kind = buf.readUInt8(0);
  const seq = buf.readUInt32LE(4);
  const str = (at) => buf.subarray(at + 4, at + 4 + buf.readUInt32LE(at)).toString("utf8");
  const m = { kind, seq };
  if (kind === K.HELLO) { m.version = buf.readUInt16LE(8); m.name = str(10); }
  if (kind === K.LOAD) m.text = str(8);
  if (kind === K.CANCEL) m.run = buf.readUInt32LE(8);
  if (kind === K.SET_PARAM) m.name = str(8);
  return m;
}

/** The columns and rows of a `hw-bridge run --csv` trace (t_s dropped: telemetry carries k). */
function readTrace(path) {
  const lines = readFileSync(path, "utf8").trim().split("\n");
  const columns = lines[0].split(",").slice(1);
  const rows = lines.slice(1).map((l) => l.split(",").slice(1).map(Number));
  return { columns, rows };
}

export class ScriptedHub {
  /**
   * @param {{bridge: string, dir: string, backend?: string, watchdogMs?: number, batch?: number}} o
   *   the hw-bridge binary, a folder for the runs' files, the backend name
   *   the hub announces, its watchdog, the rows a telemetry batch carries
   */
  constructor({ bridge, dir, backend = "sim:ps1h80 (scripted hub)", watchdogMs = 500, batch = 40 }) {
    Object.assign(this, { bridge, dir, backend, watchdogMs, batch });
    this.clients = new Map(); // id → {ws, hello, last}
    this.nextClient = 1;
    this.nextRun = 1;
    this.controller = null;
    this.order = []; // clients in order of their Hello: control passes to the first
    this.waiting = [];
    this.running = null; // {info, trace, summary, k, timer}
    this.log = [];
  }

  /** Handles one routed page WebSocket (the handler of page.routeWebSocket). */
  attach(ws) {
    const id = this.nextClient++;
    const c = { id, ws, hello: false, last: Date.now() };
    this.clients.set(id, c);
    ws.onMessage((msg) => this.receive(c, msg));
    // With a close handler the route leaves the closing handshake to it.
    ws.onClose((code, reason) => {
      this.gone(c);
      ws.close({ code, reason });
    });
  }

  /** Closes every connection, as a bridge that stops. */
  async shutdown() {
    this.halt();
    for (const c of this.clients.values()) await c.ws.close({ code: 1001, reason: "the bridge stopped" });
    this.clients.clear();
  }

  send(c, frame) { c.ws.send(frame.bytes ? frame.bytes() : frame); }
  all(frame) { const b = frame.bytes(); for (const c of this.clients.values()) if (c.hello) this.send(c, b); }
  ack(c, seq) { this.send(c, new Frame(K.ACK, seq)); }
  error(c, seq, code, message, path = "") { this.send(c, new Frame(K.ERROR, seq).u16(code).str(path).str(message)); }
  role(c) { return this.controller === c.id ? 1 : 0; }

  queueFrame() {
    const f = new Frame(K.QUEUE);
    if (this.running) f.u8(1).runInfo(this.running.info); else f.u8(0);
    f.u32(this.waiting.length);
    for (const r of this.waiting) f.runInfo(r.info);
    return f;
  }

  receive(c, msg) {
    if (typeof msg === "string") return;
    const m = parse(msg);
    this.log.push({ client: c.id, kind: m.kind, at: Date.now() });
    if (c.id === this.controller) c.last = Date.now();
    if (!c.hello && m.kind !== K.HELLO) return this.error(c, m.seq, ERR.OUT_OF_ORDER, "Hello first");
    const needCtl = () => {
      if (this.controller === c.id) return false;
      this.error(c, m.seq, ERR.NOT_CONTROLLER, "only the controlling client may do that");
      return true;
    };
    switch (m.kind) {
      case K.HELLO: {
        c.hello = true;
        this.order.push(c.id);
        if (this.controller === null) this.controller = c.id;
        c.last = Date.now();
        const w = new Frame(K.WELCOME).u16(VERSION).u32(c.id).u8(this.role(c)).str(this.backend);
        for (const v of [-10, 100, 0, 1.5e5, -3, 33, 0]) w.f64(v);
        this.send(c, w.u32(this.watchdogMs).u32(8 * 1024 * 1024));
        this.send(c, this.queueFrame());
        return this.ack(c, m.seq);
      }
      case K.LOAD:
        // hw-bridge runs it in the background: the hub keeps reading (heartbeats) meanwhile.
        return this.load(c, m).catch((e) => this.error(c, m.seq, ERR.REFUSED, String(e.stderr ?? e.message).trim()));
      case K.START:
        if (needCtl()) return;
        this.started = true;
        this.ack(c, m.seq);
        return this.next();
      case K.STOP:
        if (needCtl()) return;
        this.started = false;
        this.halt();
        this.all(this.queueFrame());
        return this.ack(c, m.seq);
      case K.ESTOP:
        if (this.running) this.trip(TRIP.ESTOP, `emergency stop from client ${c.id}`);
        return this.ack(c, m.seq);
      case K.TAKE:
        if (this.controller === c.id) return this.ack(c, m.seq);
        if (this.controller !== null) return this.error(c, m.seq, ERR.BUSY, "another client controls the stage: it must release it first");
        this.order = [c.id, ...this.order.filter((x) => x !== c.id)];
        this.handOver();
        return this.ack(c, m.seq);
      case K.RELEASE:
        // As the bridge's hub: to the back of the line, and control passes on.
        if (needCtl()) return;
        this.leave(c.id);
        this.order.push(c.id);
        this.send(c, new Frame(K.ROLE).u8(0));
        this.handOver();
        return this.ack(c, m.seq);
      case K.HEARTBEAT:
        return this.ack(c, m.seq);
      case K.QUEUE_STATUS:
        this.send(c, this.queueFrame());
        return this.ack(c, m.seq);
      case K.CANCEL: {
        const i = this.waiting.findIndex((r) => r.info.run === m.run);
        if (i < 0) return this.error(c, m.seq, ERR.NOT_FOUND, `no run ${m.run} is waiting`);
        this.waiting.splice(i, 1);
        this.all(this.queueFrame());
        return this.ack(c, m.seq);
      }
      default:
        return this.error(c, m.seq, ERR.UNKNOWN_KIND, `kind 0x${m.kind.toString(16)} is not scripted`);
    }
  }

  async load(c, m) {
    const id = this.nextRun++;
    const file = join(this.dir, `scripted-${id}.json`);
    const csv = join(this.dir, `scripted-${id}.csv`);
    writeFileSync(file, m.text);
    const json = (await run(this.bridge, ["run", file, "--json", "--csv", csv], { encoding: "utf8" })).stdout.trim();
    const summary = JSON.parse(json);
    const trace = readTrace(csv);
    const ts = JSON.parse(m.text).run?.sample_time_s ?? 5e-4;
    this.waiting.push({ info: { run: id, owner: c.id, kind: summary.controller, samples: trace.rows.length, ts }, trace, json });
    this.all(this.queueFrame());
    this.ack(c, m.seq);
    if (this.started) this.next();
  }

  /** The controller leaves control: its run stops, the queue pauses. */
  leave(id) {
    if (this.controller !== id) return;
    this.controller = null;
    this.started = false;
    this.order = this.order.filter((x) => x !== id);
    if (this.running) {
      this.halt();
      this.all(this.queueFrame());
    }
  }

  /** Control to the first client in line, if nobody has it. */
  handOver() {
    if (this.controller !== null || !this.order.length) return;
    this.controller = this.order[0];
    const c = this.clients.get(this.controller);
    c.last = Date.now();
    this.send(c, new Frame(K.ROLE).u8(1));
  }

  gone(c) {
    this.clients.delete(c.id);
    this.leave(c.id);
    this.order = this.order.filter((x) => x !== c.id);
    this.handOver();
  }

  /** Runs the next waiting run: RunStarted, telemetry in real time, timing, Summary. */
  next() {
    if (this.running || !this.waiting.length) return;
    const r = this.waiting.shift();
    this.running = { ...r, k: 0, t0: Date.now(), lastTiming: 0 };
    const { info, trace } = r;
    const cols = trace.columns.length;
    const start = new Frame(K.RUN_STARTED).u32(info.run).u64(info.samples).f64(info.ts).u32(cols);
    for (const name of trace.columns) start.str(name);
    this.all(this.queueFrame());
    this.all(start);
    const tick = () => {
      const run = this.running;
      if (!run || run.info.run !== info.run) return;
      const ctl = this.clients.get(this.controller);
      if (!ctl || Date.now() - Math.max(ctl.last, run.t0) > this.watchdogMs) return this.trip(TRIP.WATCHDOG, `watchdog: the controlling client was silent for more than ${this.watchdogMs} ms`);
      // Real time: every sample due by now, in batches.
      const due = Math.min(info.samples, Math.floor((Date.now() - run.t0) / 1000 / info.ts));
      while (run.k < due) {
        const n = Math.min(this.batch, due - run.k);
        const f = new Frame(K.TELEMETRY).u32(info.run).u8(cols).u8(0).u8(0).u8(0).u64(run.k).u32(n * cols).u32(0);
        for (let i = 0; i < n; i++) for (const v of trace.rows[run.k + i]) f.f64(v);
        this.all(f);
        run.k += n;
      }
      if (Date.now() - run.lastTiming >= 100 || run.k >= info.samples) {
        run.lastTiming = Date.now();
        this.all(new Frame(K.TIMING).u32(info.run).f64(1 / info.ts).f64(1.5).f64(4.25).f64(9.5).f64(31).u64(0).u64(run.k));
      }
      if (run.k >= info.samples) {
        this.all(new Frame(K.SUMMARY).u32(info.run).str(r.json));
        this.running = null;
        this.all(this.queueFrame());
        return this.next();
      }
      run.timer = setTimeout(tick, 10);
    };
    tick();
  }

  trip(reason, message) {
    const run = this.running;
    if (!run) return;
    this.all(new Frame(K.TRIP).u32(run.info.run).u64(run.k).u16(reason).str(message));
    this.halt();
    this.started = false;
    this.all(this.queueFrame());
  }

  halt() {
    if (this.running) clearTimeout(this.running.timer);
    this.running = null;
  }
}
