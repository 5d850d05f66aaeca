// Form fields bound to paths of the experiment object, with a message slot
// where core's refusals and warnings appear.

/** `stage.disturbance[0].at_s` → `stage.disturbance.0.at_s`. */
export const normPath = (p) => String(p ?? "").replace(/\[(\d+)\]/g, ".$1");

export function getPath(obj, path) {
  let o = obj;
  for (const k of normPath(path).split(".")) {
    if (o === undefined || o === null) return undefined;
    o = o[k];
  }
  return o;
}

/** Sets (or, for `undefined`, deletes) the value at a path. */
export function setPath(obj, path, value) {
  const ks = normPath(path).split(".");
  let o = obj;
  for (const k of ks.slice(0, -1)) {
    if (o[k] === undefined || o[k] === null) o[k] = {};
    o = o[k];
  }
  const last = ks[ks.length - 1];
  if (value === undefined) delete o[last];
  else o[last] = value;
}

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) if (c !== null && c !== undefined) e.append(c);
  return e;
}

let uid = 0;

/**
 * One labelled field. `type`: number | int | bool | select | json | text.
 * `optional`: an empty input deletes the key (core's default applies).
 * Calls `onChange(value)` with the parsed value (or `undefined`).
 */
export function field({ path, label, symbol, unit, hint, type = "number", options, value, placeholder, optional, onChange, min, max, step, title, check }) {
  const id = `f${uid++}`;
  const msgId = `${id}-msg`;
  // The symbol is shown, not read: a screen reader names the field by its
  // key ("kp"), not "K_Pkp"; the hint, read after it, says what it is.
  const lab = el("label", { for: id, title: title ?? hint }, symbol ? el("span", { class: "sym", "aria-hidden": "true", text: symbol }) : null, label);
  let input;
  const emit = (v) => onChange?.(v);
  if (type === "bool") {
    input = el("input", { id, type: "checkbox", "aria-describedby": msgId });
    input.checked = Boolean(value);
    input.addEventListener("change", () => emit(input.checked));
  } else if (type === "select") {
    input = el("select", { id, "aria-describedby": msgId });
    for (const o of options) {
      const opt = typeof o === "string" ? { value: o, label: o } : o;
      input.append(el("option", { value: opt.value, text: opt.label }));
    }
    input.value = value ?? "";
    input.addEventListener("change", () => emit(input.value === "" && optional ? undefined : input.value));
  } else if (type === "json") {
    input = el("textarea", { id, rows: 2, spellcheck: "false", "aria-describedby": msgId, placeholder });
    input.value = value === undefined ? "" : JSON.stringify(value);
    input.addEventListener("change", () => {
      const t = input.value.trim();
      if (t === "") return emit(undefined);
      try {
        emit(JSON.parse(t));
        showMessage(wrap, null);
      } catch (e) {
        showMessage(wrap, { kind: "error", text: `not valid JSON: ${e.message}` });
      }
    });
  } else {
    input = el("input", {
      id,
      type: type === "text" ? "text" : "number",
      step: step ?? (type === "int" ? 1 : "any"),
      min,
      max,
      inputmode: type === "int" ? "numeric" : "decimal",
      placeholder,
      "aria-describedby": msgId,
    });
    input.value = value === undefined || value === null ? "" : String(value);
    input.addEventListener("change", () => {
      const t = input.value.trim();
      wrap.localError = null;
      if (t === "" && optional) return emit(undefined);
      if (type === "text") return emit(t);
      const v = Number(t);
      // A value the field itself refuses (`check`: the spec's words, not a
      // parser's) is said here; it still goes to the experiment as typed,
      // so the experiment stays refused until it is fixed.
      wrap.localError = check?.(t) ?? (t === "" || !Number.isFinite(v) ? `"${t}" is not a number` : null);
      emit(t === "" || !Number.isFinite(v) ? t : v);
    });
  }
  const wrap = el(
    "div",
    { class: `field field-${type}`, "data-path": normPath(path) },
    lab,
    el("div", { class: "input" }, input, unit ? el("span", { class: "unit", text: unit }) : null),
    hint ? el("div", { class: "hint", text: hint }) : null,
    el("div", { class: "msg", id: msgId, role: "status", "aria-live": "polite" }),
  );
  wrap.input = input;
  return wrap;
}

/** Shows (or clears, for null) a message `{kind: error|warning, text}` at a field. */
export function showMessage(fieldEl, msg) {
  const slot = fieldEl.querySelector(":scope > .msg");
  fieldEl.classList.toggle("has-error", msg?.kind === "error");
  fieldEl.classList.toggle("has-warning", msg?.kind === "warning");
  fieldEl.input?.setAttribute("aria-invalid", msg?.kind === "error" ? "true" : "false");
  slot.textContent = msg ? msg.text : "";
}

/** Range text of a ParamSpec's bounds, e.g. `(0, 1)`. */
export function rangeText(kind) {
  if (kind.type === "int") return `${kind.min}..${kind.max}`;
  if (kind.type !== "real") return "";
  const b = (x, open, closed) => (x.type === "none" ? (open === "(" ? "(−∞" : "∞)") : x.type === "open" ? `${open === "(" ? "(" : ""}${x.value}${open === "(" ? "" : ")"}` : `${open === "(" ? "[" : ""}${x.value}${open === "(" ? "" : "]"}`);
  return `${b(kind.min, "(", "[")}, ${b(kind.max, ")", "]")}`;
}
