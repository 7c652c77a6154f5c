// The dashboard's entry: finds the page for this path, makes sure this tab has a token the
// service accepts (asking for it once; it stays in this tab's session storage), shows the role
// it has, then draws the page. Every page is drawn from the API's JSON by its own module.

import { ApiError, clearToken, role, setToken, token } from "./api.js";
import { h, problemBox, put, tick } from "./ui.js";

const pages = [
  [/^\/ui\/?$/, () => import("./list.js"), "Campaigns"],
  [/^\/ui\/submit$/, () => import("./submit.js"), "Submit a campaign"],
  [/^\/ui\/campaigns\/(\d+)$/, () => import("./campaign.js"), "Campaign"],
  [/^\/ui\/campaigns\/(\d+)\/variations\/(\d+)$/, () => import("./variation.js"), "Variation"],
  [/^\/ui\/campaigns\/(\d+)\/sample$/, () => import("./variation.js"), "Sample week"],
];

function findPage() {
  for (const [pattern, load, title] of pages) {
    const m = pattern.exec(location.pathname);
    if (m) return { load, title, params: m.slice(1).map(Number) };
  }
  return null;
}

function markCurrentNav() {
  for (const a of document.querySelectorAll("header nav a")) {
    if (a.getAttribute("href") === location.pathname) a.setAttribute("aria-current", "page");
  }
}

/// Asks for a token; resolves once the service accepts the one typed.
function signIn(main, refusal) {
  return new Promise((resolve) => {
    const input = h("input", {
      id: "token",
      name: "token",
      type: "password",
      autocomplete: "off",
      required: true,
      spellcheck: "false",
      "aria-describedby": "token-help",
    });
    const message = h("div", { class: "message", "aria-live": "polite" });
    if (refusal) put(message, problemBox(refusal));
    const form = h(
      "form",
      {
        class: "card signin",
        on: {
          submit: async (event) => {
            event.preventDefault();
            setToken(input.value.trim());
            try {
              resolve(await role());
            } catch (e) {
              clearToken();
              put(message, problemBox(e));
              input.select();
            }
          },
        },
      },
      h("h1", {}, "Sign in"),
      h("label", { for: "token" }, "Token"),
      input,
      h(
        "p",
        { id: "token-help", class: "help" },
        "The coordinator's submit token, or its read token to watch without submitting. It is kept " +
          "in this browser tab only and sent as an Authorization header.",
      ),
      h("button", { type: "submit" }, "Sign in"),
      message,
    );
    put(main, form);
    input.focus();
  });
}

function showSession(role) {
  const session = document.getElementById("session");
  const label = role === "submit" ? "Submit role" : "Read-only";
  const signOut = h(
    "button",
    {
      type: "button",
      class: "link",
      on: {
        click: () => {
          clearToken();
          location.reload();
        },
      },
    },
    "Sign out",
  );
  put(session, h("span", { class: `role role-${role}` }, label), token() ? signOut : null);
  document.body.dataset.role = role;
}

async function main() {
  const mainEl = document.getElementById("main");
  markCurrentNav();
  const page = findPage();
  if (!page) {
    put(mainEl, h("h1", {}, "Not found"), h("p", {}, "No dashboard page here. "), h("a", { href: "/ui/" }, "All campaigns"));
    return;
  }
  let myRole;
  try {
    myRole = await role();
  } catch (e) {
    if (!(e instanceof ApiError) || (e.status !== 401 && e.status !== 403)) {
      put(mainEl, problemBox(e));
      return;
    }
    myRole = await signIn(mainEl, token() ? e : null);
  }
  showSession(myRole);
  document.title = `${page.title} · phevlab`;
  put(mainEl, h("p", { class: "loading" }, "Loading…"));
  const module = await page.load();
  tick();
  await module.render(mainEl, { role: myRole, params: page.params, path: location.pathname });
}

main();
