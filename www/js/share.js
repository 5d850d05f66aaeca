// Files and links: download a text, a share link carrying the whole
// experiment in the URL (base64url of deflated JSON in the hash).

import { core } from "./engine.js";

/** Offers `text` as a download named `name`. */
export function download(name, text, type = "text/plain") {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

const b64url = (bytes) => {
  let s = "";
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(s).replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
};
const unb64url = (t) => {
  const s = atob(t.replace(/-/g, "+").replace(/_/g, "/") + "===".slice((t.length + 3) % 4));
  return Uint8Array.from(s, (c) => c.charCodeAt(0));
};

async function pipe(bytes, stream) {
  const out = new Response(new Blob([bytes]).stream().pipeThrough(stream));
  return new Uint8Array(await out.arrayBuffer());
}

/** `#x=…`: the experiment JSON, deflated, base64url. */
export async function encodeShare(json) {
  const z = await pipe(new TextEncoder().encode(json), new CompressionStream("deflate-raw"));
  return `x=${b64url(z)}`;
}

/** The experiment JSON of a `#x=…` hash, or null if there is none. */
export async function decodeShare(hash) {
  const m = /(?:^#|&)x=([A-Za-z0-9_-]+)/.exec(hash);
  if (!m) return null;
  const raw = await pipe(unb64url(m[1]), new DecompressionStream("deflate-raw"));
  return new TextDecoder().decode(raw);
}

/**
 * Reads a reference CSV by core's reader (the rules of `hw-bridge run`):
 * one column, or `t_s,y_d_um` stepping by the run's sample time `ts` (s).
 * Throws core's refusal (`path` "reference.file"), naming `name` and the line.
 */
export function parseReferenceCsv(text, ts, name = "") {
  return Array.from(core.referenceCsv(text, ts, name));
}
