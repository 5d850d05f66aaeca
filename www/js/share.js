// Files and links: download a text, a share link carrying the whole
// experiment in the URL (base64url of deflated JSON in the hash).

/** Offers `text` (a string or a Blob) as a download named `name`. */
export function download(name, text, type = "text/plain") {
  const url = URL.createObjectURL(text instanceof Blob ? text : new Blob([text], { type }));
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

/**
 * The most a share link may expand to, bytes: 8 MiB. The longest sensible
 * experiment, a `samples` reference of 400,000 values (200 s at 2 kHz), is
 * about 8 MB of JSON; deflate expands up to about 1000:1, so without a cap a
 * 2 MB link could ask the page for 2 GB.
 */
export const SHARE_MAX_BYTES = 8 << 20;

/** Inflates `bytes` (deflate-raw), refusing output past `max` bytes while it streams. */
async function inflateCapped(bytes, max) {
  const reader = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate-raw")).getReader();
  const parts = [];
  let n = 0;
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    n += value.length;
    if (n > max) {
      await reader.cancel();
      throw new Error(`it expands past ${max} bytes, more than any experiment: refused`);
    }
    parts.push(value);
  }
  const out = new Uint8Array(n);
  let at = 0;
  for (const p of parts) {
    out.set(p, at);
    at += p.length;
  }
  return out;
}

/** `#x=…`: the experiment JSON, deflated, base64url. */
export async function encodeShare(json) {
  const z = await pipe(new TextEncoder().encode(json), new CompressionStream("deflate-raw"));
  return `x=${b64url(z)}`;
}

/**
 * `c=…`, the part of a share link that carries a comparison: the JSON of
 * `[{exp, name?}…]` (each kept run's experiment and the name it was given),
 * deflated, base64url; appended to the experiment's part with `&`. The page
 * that opens the link runs each experiment again (the runs are bit for bit
 * reproducible) and keeps it.
 */
export async function encodeCompare(json) {
  const z = await pipe(new TextEncoder().encode(json), new CompressionStream("deflate-raw"));
  return `c=${b64url(z)}`;
}

/** The comparison JSON of a hash's `c=…` part, or null; refused as [`decodeShare`] refuses. */
export async function decodeCompare(hash, max = SHARE_MAX_BYTES) {
  const m = /(?:^#|&)c=([A-Za-z0-9_-]+)/.exec(hash);
  if (!m) return null;
  return new TextDecoder().decode(await inflateCapped(unb64url(m[1]), max));
}

/**
 * The experiment JSON of a `#x=…` hash, or null if there is none. Throws
 * when the link is not deflated data or expands past `max` bytes
 * ([`SHARE_MAX_BYTES`]): it is refused, not expanded.
 */
export async function decodeShare(hash, max = SHARE_MAX_BYTES) {
  const m = /(?:^#|&)x=([A-Za-z0-9_-]+)/.exec(hash);
  if (!m) return null;
  const raw = await inflateCapped(unb64url(m[1]), max);
  return new TextDecoder().decode(raw);
}
