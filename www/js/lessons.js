// Lessons: www/lessons/index.json lists files NN-name.md; each starts with
// a TOML front matter between `+++` lines holding the lesson's experiment
// (the shared experiment format), then short Markdown text.
// A teacher adds a lesson by writing one such file and listing it.

/** [{file, title}] from index.json. */
export async function lessonList(base = "lessons/") {
  const r = await fetch(`${base}index.json`);
  if (!r.ok) throw new Error(`lessons/index.json: ${r.status}`);
  const j = await r.json();
  return j.lessons;
}

/** {experiment (TOML text), body (Markdown)} of one lesson file. */
export async function loadLesson(file, base = "lessons/") {
  const r = await fetch(base + file);
  if (!r.ok) throw new Error(`${file}: ${r.status}`);
  const text = await r.text();
  const m = /^\+\+\+\r?\n([\s\S]*?)\r?\n\+\+\+\r?\n?([\s\S]*)$/.exec(text);
  if (!m) return { experiment: null, body: text };
  return { experiment: m[1], body: m[2] };
}

const esc = (s) => s.replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);

// A figure the simulator gives, marked `{{id: value}}` in a lesson (a
// bound: `{{id: <value}}`): shown as the value, a blank on a printed
// worksheet (css/print.css); tests/tests/lessons.rs checks each against
// the simulator. `{{thesis: value}}` quotes the thesis: shown as it is.
function figure(_, id, value) {
  const v = value.trim().replace(/^&lt;/, "below ").replace(/^&gt;/, "above ").replace(/^-/, "−");
  if (id === "thesis") return `<span class="thesis-fig">${v}</span>`;
  return `<span class="fig" data-fig="${id}" title="checked against the simulator">${v}</span>`;
}

function inline(s) {
  return esc(s)
    .replace(/\{\{\s*([a-z0-9_]+)\s*:\s*([^}]+)\}\}/g, figure)
    .replace(/`([^`]+)`/g, "<code>$1</code>")
    .replace(/\*\*([^*]+)\*\*/g, "<strong>$1</strong>")
    .replace(/(^|[^*])\*([^*]+)\*/g, "$1<em>$2</em>");
}

/** A small, safe Markdown subset: headings, paragraphs, lists, quotes, code, bold, italics. */
export function markdown(src) {
  const out = [];
  let list = null;
  let para = [];
  let quote = [];
  // A quote that opens with **Answer:** is a question's answer: collapsed
  // until the class asks for it.
  const endQuote = () => {
    if (!quote.length) return;
    const text = quote.join(" ");
    const m = /^\*\*Answer:\*\*\s*(.*)$/.exec(text);
    out.push(m ? `<details class="answer"><summary>Answer</summary><p>${inline(m[1])}</p></details>` : `<blockquote>${inline(text)}</blockquote>`);
    quote = [];
  };
  const flush = () => {
    endQuote();
    if (para.length) out.push(`<p>${inline(para.join(" "))}</p>`);
    para = [];
    if (list) out.push(`</${list}>`);
    list = null;
  };
  // An indented line continues the list item above it.
  const lines = [];
  for (const raw of src.split(/\r?\n/)) {
    if (/^\s{2,}\S/.test(raw) && lines.length && /^\s*([-*]|\d+\.)\s/.test(lines[lines.length - 1])) lines[lines.length - 1] += ` ${raw.trim()}`;
    else lines.push(raw);
  }
  for (const raw of lines) {
    const line = raw.trimEnd();
    let m;
    if (!line.trim()) { flush(); continue; }
    if (!/^>/.test(line)) endQuote();
    if ((m = /^(#{1,4})\s+(.*)$/.exec(line))) {
      flush();
      const n = Math.min(4, m[1].length + 1);
      out.push(`<h${n}>${inline(m[2])}</h${n}>`);
    } else if ((m = /^\s*[-*]\s+(.*)$/.exec(line)) || (m = /^\s*\d+\.\s+(.*)$/.exec(line))) {
      if (para.length) { out.push(`<p>${inline(para.join(" "))}</p>`); para = []; }
      const num = /^\s*(\d+)\./.exec(line);
      const kind = num ? "ol" : "ul";
      // A numbered list resumed after a heading or a paragraph keeps its numbers.
      const start = num && num[1] !== "1" ? ` start="${num[1]}"` : "";
      if (list !== kind) { if (list) out.push(`</${list}>`); out.push(`<${kind}${start}>`); list = kind; }
      out.push(`<li>${inline(m[1])}</li>`);
    } else if ((m = /^>\s?(.*)$/.exec(line))) {
      // Consecutive quote lines are one quote.
      if (!quote.length) flush();
      quote.push(m[1].trim());
    } else {
      if (list) { out.push(`</${list}>`); list = null; }
      para.push(line.trim());
    }
  }
  flush();
  return out.join("\n");
}
