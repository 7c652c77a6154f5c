// The coordinator's API as the dashboard uses it: the user's token (kept in this tab's session
// storage, sent as a bearer header, never put in a URL), JSON requests whose failures become
// `ApiError`s carrying the RFC 9457 problem the service answered, the change counter's long
// poll, and downloads fetched with the token.

const TOKEN_KEY = "phevlab.token";

export function token() {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(value) {
  sessionStorage.setItem(TOKEN_KEY, value);
}

export function clearToken() {
  sessionStorage.removeItem(TOKEN_KEY);
}

/// A refusal of the service: its status and problem document ({title, detail, field, line,
/// column}).
export class ApiError extends Error {
  constructor(status, problem) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

function headers(extra) {
  const h = { Accept: "application/json", ...extra };
  const t = token();
  if (t) h.Authorization = `Bearer ${t}`;
  return h;
}

async function send(path, { method = "GET", body, contentType, signal } = {}) {
  const extra = contentType ? { "Content-Type": contentType } : {};
  let response;
  try {
    response = await fetch(path, {
      method,
      body,
      signal,
      headers: headers(extra),
      cache: "no-store",
      credentials: "omit",
    });
  } catch (e) {
    if (e.name === "AbortError") throw e;
    throw new ApiError(0, { title: "Network error", detail: `the coordinator did not answer (${e.message})` });
  }
  if (!response.ok) {
    let problem;
    try {
      problem = await response.json();
    } catch {
      problem = { title: response.statusText, detail: `HTTP ${response.status}` };
    }
    throw new ApiError(response.status, problem);
  }
  return response;
}

/// GET (or another method) a JSON document.
export async function getJson(path, options) {
  return (await send(path, options)).json();
}

/// GET a text document (CSV, SVG).
export async function getText(path, options) {
  return (await send(path, options)).text();
}

/// POST or DELETE, answered with JSON.
export async function call(method, path, body, contentType) {
  return (await send(path, { method, body, contentType })).json();
}

/// The role of the token in this session: "submit" or "read" (throws 401/403 otherwise).
export async function role() {
  return (await getJson("/v1/role")).role;
}

/// Waits until the coordinator's change counter passes `after` (or `waitMs` runs out).
export async function changes(after, waitMs, signal) {
  const query = after === undefined ? "" : `?after=${after}&wait_ms=${waitMs}`;
  return (await getJson(`/v1/changes${query}`, { signal })).version;
}

/// An object URL for a document fetched with the token (a figure), to show in an <img>.
export async function blobUrl(path, type) {
  const blob = await (await send(path)).blob();
  return URL.createObjectURL(type ? new Blob([blob], { type }) : blob);
}

/// Fetches a file with the token and hands it to the browser as a download named `filename`.
export async function download(path, filename) {
  const url = await blobUrl(path);
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}
