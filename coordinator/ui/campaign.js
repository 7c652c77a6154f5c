// One campaign: live progress by work with its ETA, the summary table per charging frequency
// and mode filled in as the weeks it summarises are solved, the failed jobs with their errors
// (retry), the workers holding leases with their last heartbeat, the jobs by state, cancel, the
// ch. 4-5 figures and the output files once it is done, and the spec as submitted.

import { ApiError, blobUrl, call, download, getJson, getText } from "./api.js";
import {
  ago,
  badge,
  duration,
  figureCaption,
  h,
  live,
  num,
  parseCsv,
  csvNumber,
  problemBox,
  put,
  syncRows,
  table,
  timeEl,
} from "./ui.js";

const MODE_LABEL = { route_by_route: "Route by route", grouped: "Grouped" };
const MODE_ORDER = ["route_by_route", "grouped"];
export const modeLabel = (mode) => MODE_LABEL[mode] || mode;

/// The summary table's columns: each a statistic of a summary cell, with its decimals. The
/// browser test formats /summary's JSON with these same rules and compares cell by cell.
const SUMMARY_COLUMNS = [
  { label: "Charges a week", key: "frequency" },
  { label: "Mode", key: "mode" },
  { label: "MPGe median (mi/gal‑e)", stat: "mpge", pick: "median", digits: 1 },
  { label: "MPGe range (mi/gal‑e)", stat: "mpge", pick: "range", digits: 1 },
  { label: "MPG median (mi/gal)", stat: "mpg", pick: "median", digits: 1 },
  { label: "Utility factor median", stat: "utility_factor", pick: "median", digits: 3 },
  { label: "Energy median (MJ)", stat: "energy_mj", pick: "median", digits: 1 },
  { label: "Fuel median (g)", stat: "fuel_g", pick: "median", digits: 0 },
  { label: "Battery energy median (kWh)", stat: "battery_kwh", pick: "median", digits: 2 },
  { label: "MPGe gain median (%)", stat: "mpge_gain_percent", pick: "median", digits: 1 },
];

function summaryValue(column, cell, pending) {
  if (column.key === "frequency") return String(cell.frequency);
  if (column.key === "mode") return modeLabel(cell.mode);
  if (pending) return "…";
  const s = cell[column.stat];
  if (column.pick === "range") {
    const lo = num(s.min, column.digits);
    const hi = num(s.max, column.digits);
    return lo === "—" && hi === "—" ? "—" : `${lo} – ${hi}`;
  }
  return num(s[column.pick], column.digits);
}

const cellKey = (c) => `${c.frequency}/${c.mode}`;
const cellOrder = (a, b) =>
  a.frequency - b.frequency || MODE_ORDER.indexOf(a.mode) - MODE_ORDER.indexOf(b.mode);

function summarySection() {
  const columns = SUMMARY_COLUMNS.map((c, i) => ({
    label: c.label,
    cls: i < 2 ? (i === 0 ? "num narrow" : "mode") : "num",
    head: i === 0,
    value: (row) => summaryValue(c, row.cell, row.pending),
  }));
  const { el, tbody } = table(
    "Per charging frequency and mode: the median week over the variations (MPGe also its range)",
    columns,
    "summary",
  );
  el.id = "summary-table";
  const note = h("p", { class: "help", "aria-live": "polite" });
  const empty = h("p", { class: "empty", hidden: true }, "This campaign has no summary table (its jobs are test jobs).");
  const legend = h(
    "p",
    { class: "help" },
    "— : no value (the utility factor is defined route by route only; a week without fuel has no MPG). " +
      "… : waiting for the week's results.",
  );
  const section = h("section", { class: "card", "aria-labelledby": "summary-h" },
    h("h2", { id: "summary-h" }, "Summary"), note, h("div", { class: "scroll" }, el), legend, empty);
  const update = (soFar) => {
    const rows = [
      ...soFar.cells.map((cell) => ({ cell, pending: false })),
      ...soFar.pending.map((cell) => ({ cell, pending: true })),
    ].sort((a, b) => cellOrder(a.cell, b.cell));
    syncRows(tbody, rows, (r) => cellKey(r.cell), columns);
    for (const tr of tbody.rows) {
      const row = rows.find((r) => cellKey(r.cell) === tr.dataset.key);
      tr.classList.toggle("pending", Boolean(row && row.pending));
      tr.dataset.pending = row && row.pending ? "1" : "0";
    }
    const total = rows.length;
    empty.hidden = total > 0;
    el.hidden = total === 0;
    legend.hidden = total === 0;
    note.textContent = soFar.pending.length
      ? `${soFar.cells.length} of ${total} rows known; a row fills in once every week it summarises is solved (…: waiting).`
      : total
        ? "Every row is known: these are the numbers of summary.json."
        : "";
    section.dataset.complete = soFar.complete ? "1" : "0";
  };
  return { section, update };
}

function progressSection() {
  const bar = h("progress", { id: "work-progress", max: "1", value: "0", "aria-labelledby": "progress-h" });
  const fields = {};
  const item = (key, label, wide) => {
    fields[key] = h("dd", { id: key });
    return h("div", { class: wide ? "wide" : undefined }, h("dt", {}, label), fields[key]);
  };
  const section = h(
    "section",
    { class: "card", "aria-labelledby": "progress-h" },
    h("h2", { id: "progress-h" }, "Progress"),
    h("div", { class: "bar" }, bar, h("span", { id: "work-percent", class: "num" }, "")),
    h(
      "dl",
      { class: "stats" },
      item("eta", "Time left (ETA)"),
      item("work", "Work done (stage-equivalents)"),
      item("jobs-done", "Jobs done"),
      item("jobs-running", "Running"),
      item("jobs-queued", "Queued"),
      item("jobs-failed", "Failed"),
      item("elapsed", "Elapsed"),
      item("job-time", "Job time (summed)"),
      item("submitted", "Submitted", true),
      item("finished", "Finished", true),
    ),
  );
  const update = (s) => {
    bar.max = Math.max(1, s.work.total);
    bar.value = s.work.done;
    const percent = (100 * s.work.done) / Math.max(1, s.work.total);
    put(document.getElementById("work-percent"), `${num(percent, 1)} %`);
    const set = (key, value) => {
      const el = fields[key];
      const text = typeof value === "string" ? value : null;
      if (text !== null) {
        if (el.textContent !== text) el.textContent = text;
      } else {
        put(el, value);
      }
    };
    const running = s.state === "queued" || s.state === "running";
    set("eta", running ? (s.eta_s === null || s.eta_s === undefined ? "after the first job" : duration(s.eta_s)) : "—");
    set("work", `${num(s.work.done, 0)} of ${num(s.work.total, 0)}`);
    set("jobs-done", String(s.jobs.done));
    set("jobs-running", String(s.jobs.running));
    set("jobs-queued", String(s.jobs.queued));
    set("jobs-failed", String(s.jobs.failed));
    set("elapsed", duration(s.elapsed_s));
    set("job-time", duration(s.job_time_s));
    if (!fields.submitted.dataset.ms || fields.submitted.dataset.ms !== String(s.submitted_ms)) {
      fields.submitted.dataset.ms = String(s.submitted_ms);
      put(fields.submitted, timeEl(s.submitted_ms));
    }
    const finished = s.finished_ms === null || s.finished_ms === undefined ? "" : String(s.finished_ms);
    if (fields.finished.dataset.ms !== finished) {
      fields.finished.dataset.ms = finished;
      put(fields.finished, finished ? timeEl(s.finished_ms) : "not yet");
    }
  };
  return { section, update };
}

const shortKey = (key) => (key.length > 14 ? `${key.slice(0, 12)}…` : key);

const JOB_COLUMNS = [
  { label: "#", cls: "num narrow", head: true, value: (j) => String(j.seq) },
  { label: "Key", cls: "key", value: (j) => ({ sig: j.key, node: () => h("code", { title: j.key }, shortKey(j.key)) }) },
  { label: "State", cls: "state", value: (j) => ({ sig: j.state, node: () => badge(j.state) }) },
  { label: "Attempts", cls: "num", value: (j) => `${j.attempts} / ${j.max_attempts}` },
  { label: "Worker", cls: "worker", value: (j) => j.worker || "—" },
  { label: "Work (stage-eq.)", cls: "num", value: (j) => num(j.work, 0) },
  {
    label: "Last heartbeat / ended",
    cls: "time",
    value: (j) => {
      const ms = j.state === "running" ? j.heartbeat_ms : (j.done_ms ?? j.failed_ms);
      const running = j.state === "running";
      return { sig: `${j.state}:${ms}`, node: () => (running ? ago(ms) : timeEl(ms)) };
    },
  },
  { label: "Solve time", cls: "num", value: (j) => duration(j.duration_s) },
];

function jobsSection(id) {
  let state = null;
  let chosen = false;
  const { el, tbody } = table("Jobs of the chosen state, in plan order (at most 100)", JOB_COLUMNS, "jobs");
  const more = h("p", { class: "help" });
  const tabs = {};
  const tabList = h("div", { class: "tabs", role: "group", "aria-label": "Job state" });
  for (const s of ["queued", "running", "done", "failed", "cancelled"]) {
    tabs[s] = h(
      "button",
      {
        type: "button",
        "aria-pressed": "false",
        dataset: { state: s },
        on: {
          click: () => {
            state = s;
            chosen = true;
            for (const [k, b] of Object.entries(tabs)) b.setAttribute("aria-pressed", k === s ? "true" : "false");
            refresh();
          },
        },
      },
      s,
      h("span", { class: "count" }, ""),
    );
    tabList.append(tabs[s]);
  }
  const section = h(
    "section",
    { class: "card", "aria-labelledby": "jobs-h" },
    h("h2", { id: "jobs-h" }, "Jobs by state"),
    tabList,
    h("div", { class: "scroll" }, el),
    more,
  );
  const refresh = async () => {
    const page = await getJson(`/v1/campaigns/${id}/jobs?state=${state}&limit=100`);
    syncRows(tbody, page.jobs, (j) => j.job_id, JOB_COLUMNS);
    more.textContent =
      page.total > page.jobs.length
        ? `Showing ${page.jobs.length} of ${page.total} ${state} jobs.`
        : page.total === 0
          ? `No ${state} jobs.`
          : "";
  };
  const update = async (status) => {
    const j = status.jobs;
    if (!chosen) {
      // Until the user picks a state: the jobs someone is waiting for (running, else failed,
      // else done).
      state = j.running ? "running" : j.failed ? "failed" : j.done ? "done" : j.queued ? "queued" : "cancelled";
      for (const [k, b] of Object.entries(tabs)) b.setAttribute("aria-pressed", k === state ? "true" : "false");
    }
    for (const [s, b] of Object.entries(tabs)) {
      const n = j[s];
      b.querySelector(".count").textContent = n === undefined ? "" : ` ${n}`;
    }
    await refresh();
  };
  return { section, update };
}

const WORKER_COLUMNS = [
  { label: "Worker", cls: "worker", head: true, value: (w) => w.worker },
  { label: "Jobs held", cls: "num", value: (w) => w.jobs.map((j) => `#${j.seq}`).join(", ") },
  { label: "Lease taken", cls: "time", value: (w) => ({ sig: String(w.claimed_ms), node: () => ago(w.claimed_ms) }) },
  { label: "Last heartbeat", cls: "time", value: (w) => ({ sig: String(w.heartbeat_ms), node: () => ago(w.heartbeat_ms) }) },
  {
    label: "Lease runs out",
    cls: "time",
    value: (w) => ({ sig: String(w.expires_ms), node: () => timeEl(w.expires_ms) }),
  },
];

function workersSection(id) {
  const { el, tbody } = table("Workers holding leases on this campaign's jobs", WORKER_COLUMNS, "workers");
  const empty = h("p", { class: "empty" }, "No worker holds a lease now.");
  const section = h(
    "section",
    { class: "card", "aria-labelledby": "workers-h" },
    h("h2", { id: "workers-h" }, "Workers"),
    h("div", { class: "scroll" }, el),
    empty,
  );
  const update = async (status) => {
    let running = [];
    if (status.jobs.running > 0) {
      running = (await getJson(`/v1/campaigns/${id}/jobs?state=running&limit=1000`)).jobs;
    }
    const byWorker = new Map();
    for (const j of running) {
      const name = j.worker || "(unnamed)";
      const w = byWorker.get(name) || { worker: name, jobs: [], claimed_ms: null, heartbeat_ms: null, expires_ms: null };
      w.jobs.push(j);
      w.claimed_ms = Math.max(w.claimed_ms ?? 0, j.claimed_ms ?? 0) || null;
      w.heartbeat_ms = Math.max(w.heartbeat_ms ?? 0, j.heartbeat_ms ?? 0) || null;
      w.expires_ms = Math.max(w.expires_ms ?? 0, j.lease_expires_ms ?? 0) || null;
      byWorker.set(name, w);
    }
    const workers = [...byWorker.values()].sort((a, b) => a.worker.localeCompare(b.worker));
    syncRows(tbody, workers, (w) => w.worker, WORKER_COLUMNS);
    el.hidden = workers.length === 0;
    empty.hidden = workers.length > 0;
  };
  return { section, update };
}

function failedSection(id, role, onChange) {
  const list = h("div", { class: "failures" });
  const message = h("div", { class: "message", "aria-live": "polite" });
  const retry = h(
    "button",
    {
      type: "button",
      id: "retry",
      hidden: role !== "submit",
      on: {
        click: async () => {
          retry.disabled = true;
          try {
            const answer = await call("POST", `/v1/campaigns/${id}/retry`, "{}", "application/json");
            put(message, h("p", { class: "ok" }, `${answer.requeued} failed job(s) queued again.`));
            await onChange();
          } catch (e) {
            put(message, problemBox(e));
          } finally {
            retry.disabled = false;
          }
        },
      },
    },
    "Retry failed jobs",
  );
  const section = h(
    "section",
    { class: "card failed", "aria-labelledby": "failed-h", hidden: true },
    h("div", { class: "section-head" }, h("h2", { id: "failed-h" }, "Failed jobs"), retry),
    list,
    message,
  );
  const shown = new Map();
  const update = async (status) => {
    section.hidden = status.jobs.failed === 0 && shown.size === 0;
    retry.hidden = role !== "submit" || status.state === "cancelled" || status.jobs.failed === 0;
    const failed = status.jobs.failed > 0 ? (await getJson(`/v1/campaigns/${id}/jobs?state=failed&limit=100`)).jobs : [];
    const keep = new Set(failed.map((j) => j.job_id));
    for (const [jobId, el] of shown) {
      if (!keep.has(jobId)) {
        el.remove();
        shown.delete(jobId);
      }
    }
    for (const j of failed) {
      const title = `Job #${j.seq} (id ${j.job_id}) failed after ${j.attempts} of ${j.max_attempts} attempts`;
      const sig = `${title}|${j.error}|${j.worker}`;
      let el = shown.get(j.job_id);
      if (el && el.dataset.sig === sig) continue;
      const open = el ? el.open : false;
      const fresh = h(
        "details",
        { class: "failure", dataset: { jobId: String(j.job_id), sig } },
        h("summary", {}, title),
        h(
          "dl",
          { class: "facts" },
          h("dt", {}, "Worker"),
          h("dd", {}, j.worker || "—"),
          h("dt", {}, "Failed at"),
          h("dd", {}, timeEl(j.failed_ms)),
          h("dt", {}, "Key"),
          h("dd", {}, h("code", {}, j.key)),
        ),
        h("p", { class: "label" }, "Error"),
        h("pre", { class: "error-text" }, j.error || "(no error text)"),
      );
      fresh.open = open;
      if (el) el.replaceWith(fresh);
      else list.append(fresh);
      shown.set(j.job_id, fresh);
    }
    section.hidden = failed.length === 0;
  };
  return { section, update };
}

/// Figures under `figures/` as <img>s from blobs fetched with the token, each once it scrolls
/// near the viewport; the box keeps the figure's aspect ratio before it loads (no shift).
export function figureGrid(id, names, height, wide) {
  const grid = h("div", { class: wide ? "figures wide" : "figures" });
  const observer = new IntersectionObserver(
    (entries) => {
      for (const entry of entries) {
        if (!entry.isIntersecting) continue;
        observer.unobserve(entry.target);
        const img = entry.target;
        blobUrl(`/v1/campaigns/${id}/figures/${img.dataset.name}`, "image/svg+xml")
          .then((url) => {
            img.src = url;
            img.closest("a").href = url;
          })
          .catch((e) => {
            img.alt = `${img.alt} (could not load: ${e.message})`;
          });
      }
    },
    { rootMargin: "400px" },
  );
  const number = (name) => (/^fig([0-9A-Z]+)_([0-9]+)_/.exec(name) || []).slice(1);
  const sorted = [...names].sort((a, b) => {
    const [ca, na] = number(a);
    const [cb, nb] = number(b);
    return (ca || "").localeCompare(cb || "") || Number(na) - Number(nb) || a.localeCompare(b);
  });
  for (const name of sorted) {
    const caption = figureCaption(name);
    const img = h("img", { alt: caption, width: "900", height: String(height(name)), dataset: { name } });
    const link = h("a", { class: "frame", target: "_blank", rel: "noopener", title: `${caption}: open at full size` }, img);
    grid.append(h("figure", {}, link, h("figcaption", {}, caption)));
    observer.observe(img);
  }
  return grid;
}

function downloadLink(id, name) {
  return h(
    "a",
    {
      href: `/v1/campaigns/${id}/files/${name}`,
      class: "download",
      download: name,
      on: {
        click: async (event) => {
          event.preventDefault();
          try {
            await download(`/v1/campaigns/${id}/files/${name}`, name.split("/").pop());
          } catch (e) {
            event.target.after(problemBox(e));
          }
        },
      },
    },
    name,
  );
}

/// The campaign's variations (from variations.csv: the n-th distinct frequency and variation
/// is variation n of the API) with their MPGe per mode, linking to each one's page.
function variationsTable(id, csv) {
  const rows = parseCsv(csv);
  const order = [];
  const byKey = new Map();
  for (const r of rows) {
    const key = `${r.frequency}/${r.variation}`;
    if (!byKey.has(key)) {
      byKey.set(key, { n: order.length, frequency: r.frequency, variation: r.variation, charges: r.charge_points, mpge: {} });
      order.push(key);
    }
    byKey.get(key).mpge[r.mode] = csvNumber(r.mpge);
  }
  const columns = [
    { label: "n", cls: "num narrow", head: true, value: (v) => String(v.n) },
    { label: "Charges a week", cls: "num", value: (v) => v.frequency },
    { label: "Variation", cls: "num", value: (v) => v.variation },
    { label: "Charges after routes", cls: "charges", value: (v) => v.charges.replaceAll(";", ", ") || "—" },
    { label: "MPGe route by route (mi/gal‑e)", cls: "num", value: (v) => num(v.mpge.route_by_route, 1) },
    { label: "MPGe grouped (mi/gal‑e)", cls: "num", value: (v) => num(v.mpge.grouped, 1) },
    {
      label: "Regions",
      cls: "link",
      value: (v) => ({ sig: String(v.n), node: () => h("a", { href: `/ui/campaigns/${id}/variations/${v.n}` }, `Variation ${v.n}`) }),
    },
  ];
  const { el, tbody } = table("Every charging variation of the study", columns, "variations");
  syncRows(tbody, order.map((k) => byKey.get(k)), (v) => v.n, columns);
  return el;
}

function resultsSection(id) {
  const waiting = h("p", { class: "help" }, "The figures, the variations and the output files appear once every job is done.");
  const body = h("div", {}, waiting);
  const section = h("section", { class: "card", "aria-labelledby": "results-h" }, h("h2", { id: "results-h" }, "Results"), body);
  let loaded = false;
  const update = async (status) => {
    if (status.state === "failed") {
      waiting.textContent = "Some jobs failed, so the outputs cannot be assembled: retry the failed jobs to finish it.";
    } else if (status.state === "cancelled") {
      waiting.textContent = "Cancelled: it has no outputs. Submit it again to run it anew.";
    }
    if (loaded || status.state !== "done") return;
    loaded = true;
    const files = await getJson(`/v1/campaigns/${id}/files`);
    const downloads = ["summary.json", "variations.csv", "regions.csv", "sample.csv", "results.csv"].filter((f) => files.includes(f));
    const figures = files
      .filter((f) => f.startsWith("figures/") && f.endsWith(".svg"))
      .map((f) => f.slice("figures/".length))
      .filter((f) => !f.startsWith("fig4_"));
    const parts = [
      h("h3", {}, "Output files"),
      downloads.length
        ? h("ul", { class: "downloads" }, downloads.map((f) => h("li", {}, downloadLink(id, f))))
        : h("p", { class: "empty" }, "No output files."),
    ];
    if (files.includes("sample.csv")) {
      parts.push(h("p", {}, h("a", { href: `/ui/campaigns/${id}/sample` }, "The sample week (Table 4.3) and its SoC traces (Figs. 4.4, 4.5)")));
    }
    if (files.includes("variations.csv")) {
      const csv = await getText(`/v1/campaigns/${id}/files/variations.csv`);
      parts.push(h("h3", {}, "Variations"), h("div", { class: "scroll tall" }, variationsTable(id, csv)));
    }
    if (figures.length) {
      parts.push(h("h3", {}, "Figures (ch. 5)"), figureGrid(id, figures, () => 520));
    }
    put(body, parts);
  };
  return { section, update };
}

function specSection(id) {
  const pre = h("pre", { class: "spec" }, "");
  const files = h("p", { class: "help" });
  const details = h("details", { class: "card spec-details" }, h("summary", {}, h("h2", {}, "Spec as submitted")), files, pre);
  let loaded = false;
  details.addEventListener("toggle", async () => {
    if (!details.open || loaded) return;
    loaded = true;
    try {
      const bundle = await getJson(`/v1/campaigns/${id}/spec`);
      pre.textContent = bundle.spec;
      const names = Object.keys(bundle.files || {});
      files.textContent = `${bundle.source} (${bundle.format})${names.length ? `, with ${names.length} files: ${names.join(", ")}` : ", naming built-in inputs only"}`;
    } catch (e) {
      loaded = false;
      put(files, problemBox(e));
    }
  });
  return details;
}

export async function render(main, { role, params }) {
  const [id] = params;
  let status;
  try {
    status = await getJson(`/v1/campaigns/${id}`);
  } catch (e) {
    put(main, h("h1", {}, `Campaign ${id}`), problemBox(e), h("p", {}, h("a", { href: "/ui/" }, "All campaigns")));
    return;
  }
  const title = h("h1", { id: "campaign-name" }, status.name);
  const stateBadge = h("span", { id: "campaign-state" }, badge(status.state));
  const actionMessage = h("div", { class: "message", "aria-live": "polite" });
  const dialog = h(
    "dialog",
    { id: "cancel-dialog", "aria-labelledby": "cancel-h" },
    h("form", { method: "dialog" },
      h("h2", { id: "cancel-h" }, "Cancel this campaign?"),
      h("p", {}, "Its queued and running jobs are cancelled and their leases stop being current; finished results are kept. A cancelled campaign is not resumed: submit it again to run it anew."),
      h("div", { class: "actions" },
        h("button", { value: "keep", class: "secondary" }, "Keep it running"),
        h("button", { value: "cancel", class: "danger", id: "confirm-cancel" }, "Cancel the campaign"))),
  );
  const cancel = h("button", { type: "button", id: "cancel", class: "danger", hidden: true, on: { click: () => dialog.showModal() } }, "Cancel campaign");
  let refreshAll = async () => {};
  dialog.addEventListener("close", async () => {
    if (dialog.returnValue !== "cancel") return;
    try {
      await call("DELETE", `/v1/campaigns/${id}`);
      put(actionMessage, h("p", { class: "ok" }, "Cancelled."));
      await refreshAll();
    } catch (e) {
      put(actionMessage, problemBox(e));
    }
    cancel.focus();
  });
  const progress = progressSection();
  const summary = summarySection();
  const failed = failedSection(id, role, () => refreshAll());
  const workers = workersSection(id);
  const jobs = jobsSection(id);
  const results = resultsSection(id);
  // Drawn whole once the first answers are in (the summary's rows, the jobs), so nothing
  // already on screen moves when they arrive.
  const loading = h("p", { class: "loading" }, "Loading…");
  const content = h("div", { hidden: true });
  put(main, loading, content);
  put(
    content,
    h("nav", { class: "crumbs", "aria-label": "Breadcrumb" }, h("a", { href: "/ui/" }, "Campaigns"), ` › campaign ${id}`),
    h("div", { class: "page-head" }, h("div", { class: "title" }, title, stateBadge), h("div", { class: "actions" }, cancel)),
    role === "read" ? h("p", { class: "help readonly-note" }, "Read-only: you can watch this campaign but not cancel or retry it.") : null,
    actionMessage,
    dialog,
    progress.section,
    summary.section,
    failed.section,
    workers.section,
    jobs.section,
    results.section,
    specSection(id),
  );
  let soFarDone = -1;
  const reveal = () => {
    if (content.hidden) {
      loading.remove();
      content.hidden = false;
    }
  };
  refreshAll = async () => {
    try {
      status = await getJson(`/v1/campaigns/${id}`);
      if (title.textContent !== status.name) title.textContent = status.name;
      if (stateBadge.textContent !== status.state) put(stateBadge, badge(status.state));
      cancel.hidden = role !== "submit" || !(status.state === "queued" || status.state === "running");
      progress.update(status);
      const tasks = [failed.update(status), workers.update(status), jobs.update(status)];
      if (status.jobs.done !== soFarDone) {
        tasks.push(
          getJson(`/v1/campaigns/${id}/summary-so-far`)
            .then((s) => {
              summary.update(s);
              soFarDone = status.jobs.done;
            })
            .catch((e) => {
              if (!(e instanceof ApiError)) throw e;
            }),
        );
      }
      await Promise.all(tasks);
      await results.update(status);
      main.dataset.state = status.state;
      main.dataset.ready = "1";
    } finally {
      reveal();
    }
  };
  await live(refreshAll);
}
