// One charging variation (its week in each mode and its regions: energy, fuel, battery energy,
// SoC and travel time, the layout of Tables A.1/A.2), or the sample week (Table 4.3 route by
// route in both modes, and its SoC traces: Figs. 4.4 and 4.5).

import { getJson, getText } from "./api.js";
import { duration, h, num, parseCsv, csvNumber, problemBox, put, qty, syncRows, table } from "./ui.js";
import { figureGrid, modeLabel } from "./campaign.js";

function crumbs(id, here) {
  return h(
    "nav",
    { class: "crumbs", "aria-label": "Breadcrumb" },
    h("a", { href: "/ui/" }, "Campaigns"),
    " › ",
    h("a", { href: `/ui/campaigns/${id}` }, `campaign ${id}`),
    ` › ${here}`,
  );
}

const REGION_COLUMNS = [
  { label: "Region", cls: "label", head: true, value: (r) => r.label },
  { label: "Routes", cls: "routes", value: (r) => `${r.first_route} – ${r.last_route}` },
  { label: "Distance (km)", cls: "num", value: (r) => num(r.distance_km, 1) },
  { label: "Energy (MJ)", cls: "num", value: (r) => num(r.energy_mj, 1) },
  { label: "Fuel (g)", cls: "num", value: (r) => num(r.fuel_g, 0) },
  { label: "Battery energy (kWh)", cls: "num", value: (r) => num(r.battery_kwh, 2) },
  { label: "SoC at end (%)", cls: "num", value: (r) => num(r.soc_end_percent, 1) },
  { label: "Travel time", cls: "num", value: (r) => duration(r.travel_time_s) },
  { label: "MPGe (mi/gal‑e)", cls: "num", value: (r) => num(r.mpge, 1) },
  { label: "Utility factor", cls: "num", value: (r) => num(r.utility_factor, 3) },
];

function weekFacts(row) {
  const fact = (label, value) => h("div", {}, h("dt", {}, label), h("dd", {}, value));
  return h(
    "dl",
    { class: "stats" },
    fact("Energy", qty(row.energy_mj, 1, "MJ")),
    fact("Fuel", qty(row.fuel_g, 0, "g")),
    fact("Battery energy", qty(row.battery_kwh, 2, "kWh")),
    fact("MPGe", qty(row.mpge, 1, "mi/gal-e")),
    fact("MPG", qty(row.mpg, 1, "mi/gal")),
    fact("Utility factor", num(row.utility_factor, 3)),
    fact("Distance", qty(row.distance_km, 1, "km")),
    fact("Travel time", duration(row.travel_time_s)),
  );
}

async function renderVariation(main, id, n) {
  let v;
  try {
    v = await getJson(`/v1/campaigns/${id}/variations/${n}`);
  } catch (e) {
    put(main, crumbs(id, `variation ${n}`), h("h1", {}, `Variation ${n}`), problemBox(e));
    return;
  }
  const charges = v.modes[0] ? v.modes[0].charge_points.replaceAll(";", ", ") : "";
  const sections = [];
  for (const row of v.modes) {
    const regions = v.regions.filter((r) => r.mode === row.mode);
    const tableName = row.mode === "grouped" ? "Table A.2 layout" : "Table A.1 layout";
    const { el, tbody } = table(`${modeLabel(row.mode)}: the week's regions between charges (${tableName})`, REGION_COLUMNS, "regions");
    syncRows(tbody, regions, (r) => r.region, REGION_COLUMNS);
    sections.push(
      h(
        "section",
        { class: "card", "aria-labelledby": `mode-${row.mode}` },
        h("h2", { id: `mode-${row.mode}` }, modeLabel(row.mode)),
        weekFacts(row),
        h("div", { class: "scroll" }, el),
      ),
    );
  }
  const nav = h(
    "nav",
    { class: "pager", "aria-label": "Other variations" },
    n > 0 ? h("a", { href: `/ui/campaigns/${id}/variations/${n - 1}`, rel: "prev" }, `‹ Variation ${n - 1}`) : h("span", {}),
    h("a", { href: `/ui/campaigns/${id}/sample` }, "Sample week"),
    h("a", { href: `/ui/campaigns/${id}/variations/${n + 1}`, rel: "next" }, `Variation ${n + 1} ›`),
  );
  put(
    main,
    crumbs(id, `variation ${n}`),
    h("h1", {}, `Variation ${n}: ${v.frequency} charges a week, draw ${v.variation}`),
    h("p", { class: "help" }, charges ? `Charges after routes ${charges} (route numbers of the week's list).` : "No charge during the week."),
    sections,
    nav,
  );
  main.dataset.ready = "1";
}

const SAMPLE_COLUMNS = [
  { label: "Route", cls: "label", head: true, value: (r) => r.route },
  { label: "Distance (km)", cls: "num", value: (r) => num(csvNumber(r.distance_m) / 1000, 2) },
  { label: "Fuel, route by route (g)", cls: "num", value: (r) => num(csvNumber(r.fuel_g_route_by_route), 0) },
  { label: "Fuel, grouped (g)", cls: "num", value: (r) => num(csvNumber(r.fuel_g_grouped), 0) },
  { label: "Battery, route by route (kWh)", cls: "num", value: (r) => num(csvNumber(r.battery_kwh_route_by_route), 2) },
  { label: "Battery, grouped (kWh)", cls: "num", value: (r) => num(csvNumber(r.battery_kwh_grouped), 2) },
  { label: "Time, route by route", cls: "num", value: (r) => duration(csvNumber(r.travel_time_s_route_by_route)) },
  { label: "Time, grouped", cls: "num", value: (r) => duration(csvNumber(r.travel_time_s_grouped)) },
  { label: "SoC at end, route by route (%)", cls: "num", value: (r) => num(100 * csvNumber(r.soc_end_route_by_route), 1) },
  { label: "SoC at end, grouped (%)", cls: "num", value: (r) => num(100 * csvNumber(r.soc_end_grouped), 1) },
];

async function renderSample(main, id) {
  let files;
  let rows;
  try {
    files = await getJson(`/v1/campaigns/${id}/files`);
    rows = files.includes("sample.csv") ? parseCsv(await getText(`/v1/campaigns/${id}/files/sample.csv`)) : [];
  } catch (e) {
    put(main, crumbs(id, "sample week"), h("h1", {}, "Sample week"), problemBox(e));
    return;
  }
  const traces = files
    .filter((f) => f.startsWith("figures/fig4_") && f.endsWith(".svg"))
    .map((f) => f.slice("figures/".length));
  const parts = [crumbs(id, "sample week"), h("h1", {}, "The sample week (Table 4.3)")];
  if (rows.length === 0) {
    parts.push(h("p", { class: "empty" }, "This campaign has no sample week (its spec sets outputs.sample: false)."));
  } else {
    const { el, tbody } = table("Each route of the three-day sample in both modes, and the sample's total", SAMPLE_COLUMNS, "sample");
    syncRows(tbody, rows, (r) => r.route, SAMPLE_COLUMNS);
    parts.push(h("section", { class: "card" }, h("div", { class: "scroll" }, el)));
  }
  if (traces.length) {
    parts.push(
      h("section", { class: "card", "aria-labelledby": "traces-h" }, h("h2", { id: "traces-h" }, "SoC traces"), figureGrid(id, traces, () => 820, true)),
    );
  }
  put(main, parts);
  main.dataset.ready = "1";
}

export async function render(main, { params, path }) {
  const [id, n] = params;
  if (path.endsWith("/sample")) await renderSample(main, id);
  else await renderVariation(main, id, n);
}
