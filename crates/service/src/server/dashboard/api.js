// The page's client of the JSON API: every failure becomes an ApiProblem, whether the
// server answered with application/problem+json, with something else, or not at all.

/** An API error (RFC 9457 problem document), or a failure to reach the API. */
export class ApiProblem extends Error {
  constructor(problem) {
    super(problem.detail || problem.title || "request failed");
    this.name = "ApiProblem";
    this.type = problem.type || null;
    this.title = problem.title || "Request failed";
    this.status = problem.status || 0;
    this.detail = problem.detail || "";
    this.diagnostics = problem.diagnostics || [];
    this.errors = problem.errors || [];
    this.request = problem.request || "";
  }
}

async function problemOf(response, request) {
  const type = response.headers.get("content-type") || "";
  const text = await response.text();
  if (type.includes("json")) {
    try {
      return new ApiProblem({ ...JSON.parse(text), request });
    } catch (_) {
      // Not JSON after all: fall through to the raw text.
    }
  }
  return new ApiProblem({
    title: `HTTP ${response.status} ${response.statusText}`.trim(),
    status: response.status,
    detail: text.slice(0, 500),
    request,
  });
}

const TOKEN_KEY = "reasonable_token";

/** The bearer token the user entered (servers with `--token-file`), or "". */
export function token() {
  try {
    return localStorage.getItem(TOKEN_KEY) || "";
  } catch (_) {
    return "";
  }
}

/**
 * Keeps the token for this server (in this origin's storage, which pages of other ports
 * cannot read): sent as `Authorization: Bearer` by `api`. For the event streams (an
 * EventSource cannot set headers) the server is asked for a session cookie: it sets it
 * `HttpOnly` and `SameSite=Strict` (no script reads it), and it holds a random id good for
 * reads only, not the token. An empty value ends the session.
 */
export async function setToken(value) {
  const t = (value || "").trim();
  const before = token();
  try {
    if (t) localStorage.setItem(TOKEN_KEY, t); else localStorage.removeItem(TOKEN_KEY);
  } catch (_) {
    // Storage refused (private mode): the token lasts for this page only.
  }
  const bearer = t || before;
  const init = {
    method: t ? "POST" : "DELETE",
    headers: bearer ? { Authorization: `Bearer ${bearer}` } : {},
  };
  try {
    await fetch("/dashboard/session", init);
  } catch (_) {
    // The server cannot be reached: the next request says so.
  }
}

/** JSON from `path` (GET unless `init` says otherwise); throws ApiProblem. */
export async function api(path, init = {}) {
  const request = `${init.method || "GET"} ${path}`;
  const auth = token() ? { Authorization: `Bearer ${token()}` } : {};
  let response;
  try {
    response = await fetch(path, {
      ...init,
      headers: { Accept: "application/json", ...auth, ...(init.headers || {}) },
    });
  } catch (e) {
    throw new ApiProblem({
      title: "The server cannot be reached",
      detail: `${e.message}. Is \`reasonable serve\` running?`,
      request,
    });
  }
  if (!response.ok) throw await problemOf(response, request);
  return response.json();
}

/**
 * Starts a run. `form` holds `mode`, `pace` and optionally `scenario` (a File) and
 * `stakeholders` (Files). Without files, the paper's experiment: an empty scenario and the
 * server's embedded stakeholders.
 */
export function startRun({ mode, pace, scenario, stakeholders }) {
  const files = stakeholders || [];
  if (!scenario && files.length === 0) {
    return api("/v1/runs", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ scenario: "", mode, pace: paceValue(pace) }),
    });
  }
  const body = new FormData();
  body.append("scenario", scenario || new Blob([""], { type: "text/plain" }), scenario ? scenario.name : "scenario.toml");
  for (const f of files) body.append("stakeholders", f, f.name);
  body.append("mode", mode);
  body.append("pace", String(pace));
  return api("/v1/runs", { method: "POST", body });
}

/** The JSON form takes a number for a real-time factor; anything else goes as sent. */
function paceValue(pace) {
  const n = Number(pace);
  return pace !== "" && pace !== "max" && Number.isFinite(n) ? n : pace;
}

/** Compiles stakeholder files (Files) without running anything: the check report. */
export function checkFiles(files) {
  const body = new FormData();
  for (const f of files) body.append("stakeholders", f, f.name);
  return api("/v1/stakeholders/check", { method: "POST", body });
}

/** Stops a running run between two steps: the run, cancelled. */
export function cancelRun(id) {
  return api(`/v1/runs/${encodeURIComponent(id)}/cancel`, { method: "POST" });
}
