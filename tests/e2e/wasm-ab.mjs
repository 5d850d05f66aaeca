// Interleaved A/B of the lab's 2 s run (core.run of the default experiment,
// as the worker's `bench` times it) for two or more builds of the wasm, each in
// its own module worker of one headless Chromium, in rounds A B A B ... so a
// busy machine slows every build alike. A measurement tool, not a test:
//   node tests/e2e/wasm-ab.mjs DIR NAME... (DIR/NAME/ holds one build as
//   wasm-bindgen --target web writes it: its piezolab_web.js, or its only
//   .js file, and the .wasm beside it; e.g. www/pkg's two modules copied
//   to two folders; ROUNDS=7 by default). Prints each build's best median
//   of 30 batches of 10.
//   NATIVE=1: also the same run natively, in the same rounds: the release
//   build of web/tests/speed.rs (the default experiment's JSON through the
//   same `run` path, 30 batches of 10 after a warm-up, timed inside the
//   process), and each build's wasm/native ratio of the best medians.
import { createServer } from "node:http";
import { execFileSync } from "node:child_process";
import { readFileSync, readdirSync, existsSync } from "node:fs";
import { join, extname, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";
const [dir, ...variants] = process.argv.slice(2);
const rounds = Number(process.env.ROUNDS ?? 7);
const entry = (v) => {
  const js = existsSync(join(dir, v, "piezolab_web.js")) ? ["piezolab_web.js"] : readdirSync(join(dir, v)).filter((f) => f.endsWith(".js"));
  if (js.length !== 1) throw new Error(`${join(dir, v)}: no single wasm-bindgen .js file`);
  return `/${v}/${js[0]}`;
};
const entries = variants.map(entry);
// The native measurement: the speed test's release binary, built once.
let native = null;
if (process.env.NATIVE) {
  const root = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
  const args = ["test", "-p", "piezolab-web", "--release", "--test", "speed", "--no-run", "--message-format=json"];
  const msgs = execFileSync("cargo", args, { cwd: root, encoding: "utf8", stdio: ["ignore", "pipe", "inherit"] }).split("\n");
  const exe = msgs.map((l) => { try { return JSON.parse(l); } catch { return null; } }).find((m) => m?.reason === "compiler-artifact" && m.target?.name === "speed" && m.executable)?.executable;
  if (!exe) throw new Error("the speed test's binary was not found");
  native = () => {
    const o = execFileSync(exe, ["--ignored", "--nocapture", "--test-threads=1"], { encoding: "utf8" });
    const m = /median ([\d.]+) ms, best batch ([\d.]+) ms/.exec(o);
    if (!m) throw new Error(`the speed test printed no figure: ${o}`);
    return { median: Number(m[1]), min: Number(m[2]) };
  };
}
const types = { ".html": "text/html", ".js": "text/javascript", ".wasm": "application/wasm" };
const worker = `
let m;
onmessage = async (ev) => {
  if (!m) { m = await import(ev.data.url); await m.default(); }
  const text = m.defaultExperiment();
  const batches = []; let digest = "";
  for (let b = 0; b < ev.data.batches; b++) {
    const t0 = performance.now();
    for (let i = 0; i < 10; i++) { const r = m.run(text); digest = r.digest(); r.free(); }
    batches.push((performance.now() - t0) / 10);
  }
  batches.sort((a, b) => a - b);
  postMessage({ median: batches[batches.length >> 1], min: batches[0], digest });
};`;
const server = createServer((req, res) => {
  const p = decodeURIComponent(new URL(req.url, "http://x").pathname);
  if (p === "/worker.js") { res.writeHead(200, { "content-type": "text/javascript" }); return res.end(worker); }
  if (p === "/") { res.writeHead(200, { "content-type": "text/html" }); return res.end("<!doctype html><title>ab</title>"); }
  const f = join(dir, p);
  if (!existsSync(f)) return res.writeHead(404).end();
  res.writeHead(200, { "content-type": types[extname(f)] ?? "application/octet-stream" });
  res.end(readFileSync(f));
});
await new Promise((r) => server.listen(0, "127.0.0.1", r));
const url = `http://127.0.0.1:${server.address().port}/`;
const browser = await chromium.launch({ executablePath: "/usr/bin/chromium", headless: true, args: ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"] });
const page = await browser.newPage();
await page.goto(url);
// One round in the page: each build's 30 batches, in turn.
await page.evaluate(() => {
  window.ws = new Map();
  window.ask = (url, batches) => {
    if (!window.ws.has(url)) window.ws.set(url, new Worker("/worker.js", { type: "module" }));
    const w = window.ws.get(url);
    return new Promise((res) => { w.onmessage = (e) => res(e.data); w.postMessage({ url, batches }); });
  };
});
const res = variants.map(() => ({ medians: [], mins: [], digest: "" }));
const nat = { medians: [], mins: [] };
// warm-up
for (const url of entries) await page.evaluate(({ url }) => window.ask(url, 10), { url });
if (native) native();
for (let r = 0; r < rounds; r++) {
  for (let i = 0; i < variants.length; i++) {
    const x = await page.evaluate(({ url }) => window.ask(url, 30), { url: entries[i] });
    res[i].medians.push(x.median); res[i].mins.push(x.min); res[i].digest = x.digest;
  }
  if (native) {
    const x = native();
    nat.medians.push(x.median); nat.mins.push(x.min);
  }
}
const medianOf = (v) => [...v].sort((a, b) => a - b)[v.length >> 1];
const nativeBest = native ? Math.min(...nat.medians) : null;
for (let i = 0; i < variants.length; i++) {
  const r = res[i];
  const best = Math.min(...r.medians);
  const ratio = native ? `, wasm/native ${(best / nativeBest).toFixed(2)} (median of rounds ${(medianOf(r.medians) / medianOf(nat.medians)).toFixed(2)})` : "";
  console.log(`${variants[i].padEnd(14)} best-of-${rounds} median ${best.toFixed(3)} ms, median of medians ${medianOf(r.medians).toFixed(3)} ms, best batch ${Math.min(...r.mins).toFixed(3)} ms, digest ${r.digest}${ratio}`);
}
if (native) console.log(`${"native".padEnd(14)} best-of-${rounds} median ${nativeBest.toFixed(3)} ms, median of medians ${medianOf(nat.medians).toFixed(3)} ms, best batch ${Math.min(...nat.mins).toFixed(3)} ms`);
await browser.close();
server.close();
