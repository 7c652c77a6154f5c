// What every page draws with: an element builder that puts text in as text (never as markup:
// a campaign called "<script>" shows those characters), numbers and times in the viewer's
// locale and time zone, tables updated in place (rows and cells kept, so focus stays and nothing
// moves), problem boxes, and the live refresh loop on the coordinator's change counter.

import { changes } from "./api.js";

/// h("a", {href, class: "x", on: {click}}, "text", child): an element; strings become text
/// nodes, attributes are set with setAttribute (plain values), `on` adds listeners.
export function h(tag, attributes = {}, ...children) {
  const el = document.createElement(tag);
  for (const [name, value] of Object.entries(attributes)) {
    if (value === undefined || value === null || value === false) continue;
    if (name === "on") {
      for (const [event, handler] of Object.entries(value)) el.addEventListener(event, handler);
    } else if (name === "dataset") {
      Object.assign(el.dataset, value);
    } else {
      el.setAttribute(name, value === true ? "" : String(value));
    }
  }
  el.append(...children.flat().filter((c) => c !== undefined && c !== null && c !== false));
  return el;
}

/// Replaces an element's content with text or nodes (text stays text).
export function put(el, ...children) {
  el.replaceChildren(...children.flat().filter((c) => c !== undefined && c !== null && c !== false));
}

const formats = new Map();

/// A number with `digits` decimals in the viewer's locale; "—" for a missing value (JSON null:
/// NaN or infinite in the service, e.g. the MPG of a week without fuel).
export function num(value, digits) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "—";
  let f = formats.get(digits);
  if (!f) {
    f = new Intl.NumberFormat(undefined, { minimumFractionDigits: digits, maximumFractionDigits: digits });
    formats.set(digits, f);
  }
  return f.format(value);
}

/// A number followed by its unit ("12.5 kWh").
export function qty(value, digits, unit) {
  const n = num(value, digits);
  return n === "—" ? n : `${n} ${unit}`;
}

const timeFormat = new Intl.DateTimeFormat(undefined, {
  year: "numeric",
  month: "short",
  day: "numeric",
  hour: "2-digit",
  minute: "2-digit",
  second: "2-digit",
  timeZoneName: "short",
});

/// A time (ms since the epoch) in the viewer's time zone, with the zone named.
export function time(ms) {
  return ms === null || ms === undefined ? "—" : timeFormat.format(new Date(ms));
}

/// A <time> element for `ms`, whose machine-readable value is UTC.
export function timeEl(ms) {
  if (ms === null || ms === undefined) return "—";
  return h("time", { datetime: new Date(ms).toISOString() }, time(ms));
}

/// A duration in seconds as "1 h 02 min", "3 min 05 s" or "12.3 s".
export function duration(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "—";
  if (s < 60) return `${num(s, s < 10 ? 1 : 0)} s`;
  const total = Math.round(s);
  const hours = Math.floor(total / 3600);
  const minutes = Math.floor((total % 3600) / 60);
  const seconds = total % 60;
  const two = (n) => String(n).padStart(2, "0");
  return hours > 0 ? `${hours} h ${two(minutes)} min` : `${minutes} min ${two(seconds)} s`;
}

/// "12 s ago" for a time in the past (ms since the epoch), kept current by `tick`.
export function ago(ms) {
  if (ms === null || ms === undefined) return "—";
  return h("span", { class: "ago", dataset: { ms: String(ms) }, title: time(ms) }, agoText(ms));
}

function agoText(ms) {
  const s = Math.max(0, (Date.now() - ms) / 1000);
  return `${duration(s)} ago`;
}

/// Re-writes every "… ago" once a second (only their text changes: nothing moves).
export function tick() {
  setInterval(() => {
    for (const el of document.querySelectorAll(".ago[data-ms]")) {
      el.textContent = agoText(Number(el.dataset.ms));
    }
  }, 1000);
}

/// A badge for a campaign's or job's state.
export function badge(state) {
  return h("span", { class: `badge state-${state}` }, state);
}

/// A box showing a refusal of the service: status, detail, and where it points (field path,
/// line and column) when the problem says.
export function problemBox(error) {
  const p = error.problem || { detail: String(error.message || error) };
  const status = error.status ? `${error.status} ${p.title || ""}`.trim() : "Error";
  const where = [];
  if (p.field) where.push(h("dt", {}, "Field"), h("dd", {}, h("code", { class: "field" }, p.field)));
  if (p.line !== undefined && p.line !== null) {
    where.push(h("dt", {}, "Position"), h("dd", {}, `line ${p.line}, column ${p.column ?? "?"}`));
  }
  return h(
    "div",
    { class: "problem", role: "alert", tabindex: "-1" },
    h("p", { class: "problem-status" }, status),
    h("p", { class: "problem-detail" }, p.detail || ""),
    where.length ? h("dl", { class: "problem-where" }, where) : null,
  );
}

/// Keeps `tbody`'s rows equal to `items`, one row per key: a row and its cells are kept while
/// their content is unchanged (focus stays where it was, nothing is redrawn that did not
/// change). `columns`: [{label, value(item) → string | {sig, node()}, cls, head}].
export function syncRows(tbody, items, keyOf, columns) {
  const existing = new Map();
  for (const tr of tbody.rows) existing.set(tr.dataset.key, tr);
  let index = 0;
  for (const item of items) {
    const key = String(keyOf(item));
    let tr = existing.get(key);
    if (tr) {
      existing.delete(key);
    } else {
      tr = h("tr", { dataset: { key } });
      for (const c of columns) {
        tr.append(h(c.head ? "th" : "td", { class: c.cls, scope: c.head ? "row" : undefined, dataset: { label: c.label } }));
      }
    }
    columns.forEach((c, j) => {
      const cell = tr.cells[j];
      const v = c.value(item);
      const sig = typeof v === "string" ? v : v.sig;
      if (cell.dataset.sig !== sig) {
        cell.dataset.sig = sig;
        cell.replaceChildren(typeof v === "string" ? v : v.node());
      }
    });
    if (tbody.rows[index] !== tr) tbody.insertBefore(tr, tbody.rows[index] ?? null);
    index += 1;
  }
  for (const tr of existing.values()) tr.remove();
}

/// A table with a caption, a header row and an empty body to fill with `syncRows`.
export function table(caption, columns, cls) {
  const tbody = h("tbody");
  const el = h(
    "table",
    { class: cls ? `data ${cls}` : "data" },
    h("caption", {}, caption),
    h("thead", {}, h("tr", {}, columns.map((c) => h("th", { scope: "col", class: c.cls }, c.label)))),
    tbody,
  );
  return { el, tbody };
}

/// Calls `refresh` now and whenever the coordinator reports a change (long poll on
/// `/v1/changes`), at most every `minGapMs`, and every `everyMs` regardless (clocks, ETA).
export async function live(refresh, { minGapMs = 250, everyMs = 5000 } = {}) {
  let version = null;
  let last = 0;
  const run = async () => {
    last = Date.now();
    try {
      await refresh();
    } catch (e) {
      console.warn("refresh failed", e);
    }
  };
  for (;;) {
    try {
      if (version === null) {
        version = await changes();
        await run();
        continue;
      }
      const next = await changes(version, everyMs);
      const changed = next !== version;
      version = next;
      if (!changed && Date.now() - last < everyMs) continue;
      const wait = minGapMs - (Date.now() - last);
      if (wait > 0) await sleep(wait);
      await run();
    } catch (e) {
      if (e.status === 401 || e.status === 403) {
        location.reload();
        return;
      }
      await sleep(2000);
    }
  }
}

export function sleep(ms) {
  return new Promise((resolve) => setTimeout(resolve, ms));
}

/// Parses CSV text (RFC 4180: quoted fields, doubled quotes, CRLF or LF) into an array of
/// objects keyed by the header row.
export function parseCsv(text) {
  const rows = [];
  let row = [];
  let field = "";
  let quoted = false;
  for (let i = 0; i < text.length; i += 1) {
    const c = text[i];
    if (quoted) {
      if (c === '"' && text[i + 1] === '"') {
        field += '"';
        i += 1;
      } else if (c === '"') {
        quoted = false;
      } else {
        field += c;
      }
    } else if (c === '"') {
      quoted = true;
    } else if (c === ",") {
      row.push(field);
      field = "";
    } else if (c === "\n" || c === "\r") {
      if (c === "\r" && text[i + 1] === "\n") i += 1;
      row.push(field);
      rows.push(row);
      row = [];
      field = "";
    } else {
      field += c;
    }
  }
  if (field !== "" || row.length) {
    row.push(field);
    rows.push(row);
  }
  const [head, ...body] = rows;
  if (!head) return [];
  return body.map((r) => Object.fromEntries(head.map((name, i) => [name, r[i]])));
}

/// A CSV field as a number (NaN and empty fields as null).
export function csvNumber(text) {
  const v = Number(text);
  return text === "" || text === undefined || Number.isNaN(v) ? null : v;
}

/// "Fig. 5.1 energy" from a figure's file name ("fig5_1_energy.svg").
export function figureCaption(name) {
  const m = /^fig([0-9A-Z]+)_([0-9]+)_(.*)\.svg$/.exec(name);
  return m ? `Fig. ${m[1]}.${m[2]} ${m[3].replaceAll("_", " ")}` : name;
}
