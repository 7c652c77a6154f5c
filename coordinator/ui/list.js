// The campaigns page: every campaign with its state, progress by work and ETA, jobs, and when
// it was submitted and finished; kept current by the change counter.

import { getJson } from "./api.js";
import { badge, duration, h, live, num, put, syncRows, table, timeEl } from "./ui.js";

function progress(c) {
  const percent = (100 * c.work.done) / Math.max(1, c.work.total);
  const eta = c.eta_s === null || c.eta_s === undefined ? "" : ` · ETA ${duration(c.eta_s)}`;
  return {
    sig: `${c.work.done}/${c.work.total}/${eta}`,
    node: () =>
      h(
        "div",
        { class: "progress-cell" },
        h("progress", { max: String(c.work.total || 1), value: String(c.work.done), "aria-label": `${c.name}: work done` }),
        h("span", { class: "num" }, `${num(percent, 1)} %${eta}`),
      ),
  };
}

const columns = [
  { label: "Id", cls: "num narrow", value: (c) => String(c.id) },
  {
    label: "Name",
    cls: "name",
    head: true,
    value: (c) => ({ sig: `${c.id}:${c.name}`, node: () => h("a", { href: `/ui/campaigns/${c.id}` }, c.name) }),
  },
  { label: "State", cls: "state", value: (c) => ({ sig: c.state, node: () => badge(c.state) }) },
  { label: "Progress (work)", cls: "progress", value: progress },
  {
    label: "Jobs done / all",
    cls: "num",
    value: (c) => {
      const j = c.jobs;
      const failed = j.failed ? ` (${j.failed} failed)` : "";
      return `${j.done} / ${j.queued + j.running + j.done + j.failed}${failed}`;
    },
  },
  { label: "Submitted", cls: "time", value: (c) => ({ sig: String(c.submitted_ms), node: () => timeEl(c.submitted_ms) }) },
  {
    label: "Finished",
    cls: "time",
    value: (c) =>
      c.finished_ms === null || c.finished_ms === undefined
        ? `running for ${duration(c.elapsed_s)}`
        : { sig: `f${c.finished_ms}`, node: () => timeEl(c.finished_ms) },
  },
];

export async function render(main, { role }) {
  const { el, tbody } = table("Campaigns, newest first", columns, "campaigns");
  const empty = h("p", { class: "empty", hidden: true }, "No campaigns yet. ");
  if (role === "submit") empty.append(h("a", { href: "/ui/submit" }, "Submit one"));
  put(
    main,
    h(
      "div",
      { class: "page-head" },
      h("h1", {}, "Campaigns"),
      role === "submit" ? h("a", { class: "button", href: "/ui/submit" }, "Submit a campaign") : null,
    ),
    h("section", { class: "card" }, h("div", { class: "scroll" }, el), empty),
  );
  await live(async () => {
    const campaigns = await getJson("/v1/campaigns");
    campaigns.reverse();
    syncRows(tbody, campaigns, (c) => c.id, columns);
    empty.hidden = campaigns.length > 0;
    main.dataset.ready = "1";
  });
}
