// Interleaved A/B of the lab's 2 s run (core.run of the default experiment,
// as the worker's `bench` times it) for two or more builds of the wasm, each in
// its own module worker of one headless Chromium, in rounds A B A B ... so a
// busy machine slows every build alike. A measurement tool, not a test:
//   node tests/e2e/wasm-ab.mjs DIR NAME... (DIR/NAME/piezolab_web.js and
//   DIR/NAME/piezolab_web_bg.wasm, as wasm-bindgen --target web writes them;
//   ROUNDS=7 by default). Prints each build's best median of 30 batches of 10.
import { createServer } from "node:http";
import { readFileSync, existsSync } from "node:fs";
import { join, extname } from "node:path";
import { chromium } from "playwright-core";
const [dir, ...variants] = process.argv.slice(2);
const rounds = Number(process.env.ROUNDS ?? 7);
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
const out = await page.evaluate(async ({ variants, rounds }) => {
  const ws = variants.map(() => new Worker("/worker.js", { type: "module" }));
  const ask = (w, msg) => new Promise((res) => { w.onmessage = (e) => res(e.data); w.postMessage(msg); });
  const res = variants.map(() => ({ medians: [], mins: [], digest: "" }));
  // warm-up
  for (let i = 0; i < variants.length; i++) await ask(ws[i], { url: `/${variants[i]}/piezolab_web.js`, batches: 10 });
  for (let r = 0; r < rounds; r++) {
    for (let i = 0; i < variants.length; i++) {
      const x = await ask(ws[i], { url: `/${variants[i]}/piezolab_web.js`, batches: 30 });
      res[i].medians.push(x.median); res[i].mins.push(x.min); res[i].digest = x.digest;
    }
  }
  return res;
}, { variants, rounds });
for (let i = 0; i < variants.length; i++) {
  const r = out[i];
  const med = [...r.medians].sort((a, b) => a - b);
  console.log(`${variants[i].padEnd(14)} best-of-${rounds} median ${Math.min(...r.medians).toFixed(3)} ms, median of medians ${med[med.length >> 1].toFixed(3)} ms, best batch ${Math.min(...r.mins).toFixed(3)} ms, digest ${r.digest}`);
}
await browser.close();
server.close();
