// What the browser tests share: a static server of www/ and the system
// Chromium as this machine runs it headless.

import { createServer } from "node:http";
import { existsSync, mkdirSync, readFileSync, statSync } from "node:fs";
import { dirname, join, normalize, extname } from "node:path";
import { fileURLToPath } from "node:url";
import assert from "node:assert/strict";
import { chromium } from "playwright-core";

/**
 * The folders a test beside this file uses (`tests/e2e/out` made), with the
 * built `hw-bridge` and the lab's wasm checked to be there.
 */
export function paths() {
  const here = dirname(fileURLToPath(import.meta.url));
  const root = join(here, "..", "..");
  const www = join(root, "www");
  const out = join(here, "out");
  mkdirSync(out, { recursive: true });
  const target = process.env.CARGO_TARGET_DIR ?? join(root, "target");
  const bridge = join(target, "debug", "hw-bridge");
  assert.ok(existsSync(bridge), `${bridge} missing: cargo build -p piezolab-hw-bridge`);
  assert.ok(existsSync(join(www, "pkg", "piezolab_run_bg.wasm")) && existsSync(join(www, "pkg", "piezolab_web_bg.wasm")), "www/pkg missing: cargo xtask lab (or the wasm build step)");
  return { here, root, www, out, bridge };
}

/** A plain static server of `www` (what a static host does: no /ws). */
export function staticServer(www) {
  const types = { ".html": "text/html", ".js": "text/javascript", ".mjs": "text/javascript", ".css": "text/css", ".wasm": "application/wasm", ".json": "application/json", ".md": "text/markdown", ".toml": "text/plain" };
  const server = createServer((req, res) => {
    const path = decodeURIComponent(new URL(req.url, "http://x").pathname);
    let file = normalize(join(www, path));
    if (!file.startsWith(www)) return res.writeHead(403).end();
    if (existsSync(file) && statSync(file).isDirectory()) file = join(file, "index.html");
    if (!existsSync(file)) return res.writeHead(404).end("not found");
    res.writeHead(200, { "content-type": types[extname(file)] ?? "application/octet-stream" });
    res.end(readFileSync(file));
  });
  return new Promise((resolve) => server.listen(0, "127.0.0.1", () => resolve({ server, url: `http://127.0.0.1:${server.address().port}/` })));
}

/** The system Chromium, headless, with what this machine's closed network needs. */
export function launch() {
  return chromium.launch({
    executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
    headless: true,
    args: ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"],
  });
}
