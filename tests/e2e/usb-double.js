// A stand-in for `navigator.usb` whose device side is the board's firmware
// logic itself (`piezolab-firmware`, compiled into the page's wasm as
// `BoardSim`, with the simulated stage behind it): the lab's real WebUSB
// transport (web/src/usb.rs through www/js/bridge.js), the real protocol
// and the real firmware logic meet here with no board. Installed by
// Playwright's addInitScript before the page's modules run.
//
// The board's clock follows the page's: every 2 ms it is advanced to
// performance.now(), by at most 50 ms at a time (a page that stalls slows
// the board rather than making it jump past its watchdog). IN transfers
// wait until the board has bytes. `window.__usbDouble.unplug()` pulls the
// cable: pending and later transfers fail as Chrome's do, `disconnect`
// fires, and the board is told its host went away (as its USB glue is on
// a bus reset).
(() => {
  const VENDOR_ID = 0x1209;
  const listeners = new Set();
  const requests = [];
  let sim = null;
  let boardUs = 0;
  let wall0 = 0;
  let timer = null;
  let gone = false;
  const pendingIn = [];
  const lost = () => new DOMException("The device was disconnected.", "NetworkError");

  const endpoints = [
    { endpointNumber: 1, direction: "in", type: "bulk", packetSize: 64 },
    { endpointNumber: 1, direction: "out", type: "bulk", packetSize: 64 },
  ];
  const vendor = { interfaceNumber: 0, claimed: false, alternate: { alternateSetting: 0, interfaceClass: 0xff, interfaceSubclass: 0, interfaceProtocol: 0, endpoints }, alternates: [] };
  const cdc = { interfaceNumber: 1, claimed: false, alternate: { alternateSetting: 0, interfaceClass: 0x02, interfaceSubclass: 2, interfaceProtocol: 0, endpoints: [] }, alternates: [] };
  const configuration = { configurationValue: 1, configurationName: null, interfaces: [vendor, cdc] };

  function pump() {
    if (!sim || gone) return;
    const wallUs = (performance.now() - wall0) * 1000;
    boardUs = sim.advance(boardUs, Math.min(wallUs, boardUs + 50000), 100000);
    while (pendingIn.length) {
      const bytes = sim.outgoing(pendingIn[0].length);
      if (!bytes.length) break;
      pendingIn.shift().resolve({ status: "ok", data: new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength) });
    }
  }

  const device = {
    vendorId: VENDOR_ID,
    productId: 0x0001,
    productName: "piezolab board (test double)",
    manufacturerName: "piezolab",
    serialNumber: "double",
    opened: false,
    configuration: null,
    configurations: [configuration],
    async open() {
      if (gone) throw lost();
      // The page's full module (engine.js tools(), which the USB link is
      // in): one wasm instance, already initialised.
      const m = await import("/pkg/piezolab_web.js");
      await m.default();
      sim = new m.BoardSim();
      wall0 = performance.now();
      boardUs = 0;
      timer = setInterval(pump, 2);
      this.opened = true;
    },
    async selectConfiguration(v) {
      if (v !== 1) throw new DOMException("no such configuration", "NotFoundError");
      this.configuration = configuration;
    },
    async claimInterface(n) {
      if (gone) throw lost();
      configuration.interfaces[n].claimed = true;
    },
    async releaseInterface(n) {
      configuration.interfaces[n].claimed = false;
    },
    async close() {
      clearInterval(timer);
      this.opened = false;
      if (sim && !gone) sim.closed();
    },
    async clearHalt() {},
    async transferOut(ep, data) {
      if (gone || !this.opened) throw lost();
      // A copy first: `data` may be a view of the wasm memory the call grows.
      const bytes = new Uint8Array(data.buffer ? data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength) : data);
      sim.receive(bytes, boardUs);
      pump();
      return { status: "ok", bytesWritten: bytes.length };
    },
    transferIn(ep, length) {
      if (gone || !this.opened) return Promise.reject(lost());
      return new Promise((resolve, reject) => {
        pendingIn.push({ resolve, reject, length });
        pump();
      });
    },
  };

  const usb = {
    async requestDevice(options) {
      requests.push(options);
      const ok = (options?.filters ?? []).some((f) => f.vendorId === VENDOR_ID && (f.classCode === undefined || f.classCode === 0xff));
      if (!ok || gone) throw new DOMException("No device selected.", "NotFoundError");
      return device;
    },
    async getDevices() {
      return gone ? [] : [device];
    },
    addEventListener(type, fn) {
      if (type === "disconnect") listeners.add(fn);
    },
    removeEventListener(type, fn) {
      listeners.delete(fn);
    },
  };
  Object.defineProperty(Navigator.prototype, "usb", { get: () => usb, configurable: true });

  window.__usbDouble = {
    get requests() { return requests.map((o) => JSON.parse(JSON.stringify(o))); },
    get board() { return sim && { mode: sim.mode, outputV: sim.outputV, boardUs }; },
    /** Pulls the cable; then runs the board on by `afterMs` of its own time, unheard. */
    unplug(afterMs = 1000) {
      gone = true;
      clearInterval(timer);
      device.opened = false;
      for (const p of pendingIn.splice(0)) p.reject(lost());
      for (const fn of listeners) fn({ type: "disconnect", device });
      sim.closed();
      boardUs = sim.advance(boardUs, boardUs + afterMs * 1000, 1e7);
    },
  };
})();
