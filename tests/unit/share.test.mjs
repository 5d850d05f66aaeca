// Share links (www/js/share.js): the experiment round-trips; a link that
// expands past the cap is refused while it streams, not expanded.

import { test } from "node:test";
import assert from "node:assert/strict";
import { deflateRawSync } from "node:zlib";
import { SHARE_MAX_BYTES, decodeShare, encodeShare } from "../../www/js/share.js";

const b64url = (buf) => buf.toString("base64").replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");

test("an experiment round-trips through a share link", async () => {
  const json = JSON.stringify({ controller: { kind: "ppf-dsmc", lambda: 0.2 }, reference: { kind: "samples", values_um: Array.from({ length: 1000 }, (_, k) => k / 7) } });
  const h = await encodeShare(json);
  assert.match(h, /^x=[A-Za-z0-9_-]+$/);
  assert.equal(await decodeShare(`#${h}`), json);
  assert.equal(await decodeShare(`#a=1&${h}`), json, "among other hash parameters");
});

test("no x= in the hash: no experiment", async () => {
  assert.equal(await decodeShare(""), null);
  assert.equal(await decodeShare("#tab=plots"), null);
});

test("a link that expands past the cap is refused", async () => {
  // 16 MiB of spaces deflate to about 16 KB: a decompression bomb.
  const bomb = b64url(deflateRawSync(Buffer.alloc(16 << 20, 32)));
  assert.ok(bomb.length < 200_000, `the bomb's link is short (${bomb.length})`);
  await assert.rejects(decodeShare(`#x=${bomb}`), /expands past 8388608 bytes.*refused/);
});

test("the cap is on the output: just under it passes, just over it does not", async () => {
  const max = 1000;
  const link = (n) => `#x=${b64url(deflateRawSync(Buffer.alloc(n, 97)))}`;
  assert.equal((await decodeShare(link(1000), max)).length, 1000);
  await assert.rejects(decodeShare(link(1001), max), /expands past 1000 bytes/);
  assert.equal(SHARE_MAX_BYTES, 8 * 1024 * 1024);
});

test("a link that is not deflated data is refused", async () => {
  await assert.rejects(decodeShare("#x=bm90LWRlZmxhdGU"));
});
