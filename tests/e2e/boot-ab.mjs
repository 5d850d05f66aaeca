// Interleaved A/B of the lab's start for two or more copies of www/ (e.g.
// this one and one built from another commit), each served by its own
// `hw-bridge serve`, in rounds A B A B ...; a fresh browser context each
// time, so nothing is cached. A measurement tool, not a test:
//   node tests/e2e/boot-ab.mjs WWW... (ROUNDS=7 by default; the debug
//   hw-bridge of the target directory)
// Prints, for each copy, the medians of the time to `data-ready` (the
// panels built) and to `data-booted` (the first runs on screen), and the
// .wasm bytes the page and its worker fetched until then (raw; the bridge
// gzips them on the wire).
import { spawn } from "node:child_process";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";
const root = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const bridge = join(process.env.CARGO_TARGET_DIR ?? join(root, "target"), "debug", "hw-bridge");
const dirs = process.argv.slice(2);
const rounds = Number(process.env.ROUNDS ?? 7);
function serve(www) {
  return new Promise((resolve, reject) => {
    const child = spawn(bridge, ["serve", "--port", "0", "--www", www], { stdio: ["ignore", "pipe", "ignore"] });
    let buf = "";
    child.stdout.on("data", (d) => {
      buf += d;
      const m = /http:\/\/127\.0\.0\.1:\d+\/?\S*/.exec(buf);
      if (m) resolve({ child, url: m[0] });
    });
    child.on("exit", (c) => reject(new Error(`hw-bridge serve exited (${c})`)));
  });
}
const servers = [];
for (const d of dirs) servers.push(await serve(d));
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium", headless: true, args: ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"] });
const res = dirs.map(() => ({ ready: [], booted: [], bytes: 0 }));
try {
  for (let r = 0; r < rounds; r++) {
    for (let i = 0; i < dirs.length; i++) {
      const ctx = await browser.newContext();
      const p = await ctx.newPage();
      let bytes = 0;
      p.on("response", async (x) => { if (x.url().endsWith(".wasm")) bytes += (await x.body().catch(() => Buffer.alloc(0))).length; });
      const t0 = Date.now();
      await p.goto(servers[i].url);
      await p.waitForSelector("body[data-ready='1']", { timeout: 30000 });
      res[i].ready.push(Date.now() - t0);
      await p.waitForSelector("body[data-booted='1']", { timeout: 30000 });
      res[i].booted.push(Date.now() - t0);
      res[i].bytes = bytes;
      await ctx.close();
    }
  }
} finally {
  await browser.close();
  for (const s of servers) s.child.kill();
}
const med = (v) => [...v].sort((a, b) => a - b)[v.length >> 1];
for (let i = 0; i < dirs.length; i++) {
  const r = res[i];
  console.log(`${dirs[i]}: ready median ${med(r.ready)} ms, first runs on screen median ${med(r.booted)} ms (best ${Math.min(...r.booted)} ms), .wasm fetched until then ${r.bytes} bytes raw`);
}
