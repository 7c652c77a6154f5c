// The submit form: a campaign spec (a file or pasted text) and the files it names, posted as
// one bundle (application/vnd.phevlab.campaign+json: {spec, format, source, files}) exactly as
// `phevlab submit` posts it. A refusal is shown as the service answered it: status, detail, and
// the field path and allowed range (422) or the line and column (400).

import { call } from "./api.js";
import { h, problemBox, put } from "./ui.js";

const BUNDLE = "application/vnd.phevlab.campaign+json";

export async function render(main, { role }) {
  const readOnly = role !== "submit";
  const specFile = h("input", { id: "spec-file", name: "spec-file", type: "file", accept: ".yaml,.yml,.json,application/yaml,application/json", disabled: readOnly });
  const specText = h("textarea", {
    id: "spec-text",
    name: "spec-text",
    rows: "14",
    spellcheck: "false",
    disabled: readOnly,
    "aria-describedby": "spec-help",
  });
  const source = h("input", { id: "source", name: "source", type: "text", value: "campaign.yaml", disabled: readOnly, "aria-describedby": "source-help" });
  const extraFiles = h("input", { id: "named-files", name: "named-files", type: "file", multiple: true, disabled: readOnly, "aria-describedby": "files-help" });
  const fileList = h("ul", { class: "named-files" });
  const submit = h("button", { type: "submit", id: "submit", disabled: readOnly }, "Submit campaign");
  const result = h("div", { id: "result", class: "message", "aria-live": "polite" });
  const chosen = [];

  specFile.addEventListener("change", async () => {
    const file = specFile.files[0];
    if (!file) return;
    specText.value = await file.text();
    source.value = file.name;
  });
  extraFiles.addEventListener("change", () => {
    for (const file of extraFiles.files) {
      const path = h("input", { type: "text", value: file.name, "aria-label": `Path of ${file.name} relative to the spec` });
      const remove = h("button", { type: "button", class: "link" }, "Remove");
      const entry = { file, path };
      const li = h("li", {}, h("span", { class: "file-name" }, file.name), path, remove);
      remove.addEventListener("click", () => {
        chosen.splice(chosen.indexOf(entry), 1);
        li.remove();
      });
      chosen.push(entry);
      fileList.append(li);
    }
    extraFiles.value = "";
  });

  const form = h(
    "form",
    {
      class: "card submit-form",
      "aria-labelledby": "submit-h",
      on: {
        submit: async (event) => {
          event.preventDefault();
          put(result, h("p", {}, "Submitting…"));
          submit.disabled = true;
          try {
            const files = {};
            for (const { file, path } of chosen) files[path.value.trim() || file.name] = await file.text();
            const name = source.value.trim() || "campaign.yaml";
            const bundle = {
              spec: specText.value,
              format: /\.json$/i.test(name) ? "json" : "yaml",
              source: name,
              files,
            };
            const created = await call("POST", "/v1/campaigns", JSON.stringify(bundle), BUNDLE);
            const href = `/ui/campaigns/${created.id}`;
            put(
              result,
              h("p", { class: "ok" }, `Campaign ${created.id} ${created.resumed ? "resumed (the identical submission exists)" : "created"}: `, h("a", { href }, created.name)),
            );
            location.assign(href);
          } catch (e) {
            const box = problemBox(e);
            put(result, box);
            box.focus();
          } finally {
            submit.disabled = readOnly;
          }
        },
      },
    },
    h("h1", { id: "submit-h" }, "Submit a campaign"),
    readOnly ? h("p", { class: "problem", role: "note", id: "readonly-note" }, "Your token is read-only: it may watch campaigns but not submit them. Sign in with the submit token to submit.") : null,
    h("div", { class: "field" }, h("label", { for: "spec-file" }, "Campaign spec file (YAML or JSON)"), specFile),
    h(
      "div",
      { class: "field" },
      h("label", { for: "spec-text" }, "Spec"),
      specText,
      h("p", { id: "spec-help", class: "help" }, "Loaded from the file above, or typed or pasted here."),
    ),
    h(
      "div",
      { class: "field" },
      h("label", { for: "source" }, "Spec's file name"),
      source,
      h("p", { id: "source-help", class: "help" }, "Names in messages, and the folder the spec's relative paths start from."),
    ),
    h(
      "div",
      { class: "field" },
      h("label", { for: "named-files" }, "Files the spec names (vehicle, week, routes, maps)"),
      extraFiles,
      h(
        "p",
        { id: "files-help", class: "help" },
        "Each is sent under the path the spec names it by, relative to the spec's folder (edit it below). A spec naming only built-in inputs needs none.",
      ),
      fileList,
    ),
    h("div", { class: "actions" }, submit),
    result,
  );
  put(main, h("nav", { class: "crumbs", "aria-label": "Breadcrumb" }, h("a", { href: "/ui/" }, "Campaigns"), " › submit"), form);
  main.dataset.ready = "1";
}
