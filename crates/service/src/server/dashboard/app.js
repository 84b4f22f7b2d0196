// The dashboard: start runs, follow them over SSE, read their replans, ask why (not), and
// overlay two runs. State lives here; chart.js, road.js and views.js only draw.

import { api, startRun, ApiProblem } from "./api.js";
import { Chart, svg } from "./chart.js";
import { RoadView } from "./road.js";
import { h, num, replanItem, explanation, problem, runItem, summaryList } from "./views.js";

const $ = (id) => document.getElementById(id);

// Colour-blind-safe (Okabe-Ito), by order of first appearance of a stakeholder's name.
const PALETTE = ["#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#000000", "#999933"];
const colours = new Map();
function colour(name) {
  if (!colours.has(name)) colours.set(name, PALETTE[colours.size % PALETTE.length]);
  return colours.get(name);
}

/** One run as the page knows it: its metadata, and the events received so far. */
class RunData {
  constructor(meta, key) {
    this.id = meta.id;
    this.meta = meta;
    this.key = key; // "main" (the open run) or "compare" (the overlaid one)
    this.steps = [];
    this.replans = [];
    this.stakeholders = [];
    this.end = null;
    this.scene = null;
    this.source = null;
    this.lastEventId = 0;
  }

  get label() {
    return `run ${this.id} (${this.meta.mode})`;
  }

  close() {
    if (this.source) this.source.close();
    this.source = null;
  }
}

const state = { main: null, compare: null, cursorT: null, runs: [], next: null, renderPending: false, pendingT: null };

const scoreChart = new Chart($("score-chart"), { label: "Scores over time", yLabel: "score", yMin: 0, yMax: 1.05, height: 250, onPick: pick });
const speedChart = new Chart($("speed-chart"), { label: "Ego speed over time", yLabel: "speed (m/s)", width: 440, height: 170, onPick: pick });
const distanceChart = new Chart($("distance-chart"), { label: "Least clearance to any agent (between the bodies) over time", yLabel: "clearance (m)", width: 440, height: 170, onPick: pick });
const roadView = new RoadView($("road"));

// ---------------------------------------------------------------- errors

function showProblem(p, where = $("errors")) {
  const prob = p instanceof ApiProblem ? p : new ApiProblem({ title: "Something went wrong", detail: String(p && p.message ? p.message : p) });
  const node = problem(prob, () => node.remove());
  where.append(node);
  node.querySelector("button")?.focus({ preventScroll: true });
}

function clearProblems() {
  $("errors").replaceChildren();
}

// ---------------------------------------------------------------- following a run

/** The least distance between the ego's body and any agent's at a step (null: no agent). */
function leastClearance(agents) {
  const c = (agents || []).map((a) => (a.signals ? a.signals.clearance : null)).filter(Number.isFinite);
  return c.length ? Math.min(...c) : null;
}

/** The least of one summary field over the agents (null: none has it). */
function leastOf(agents, field) {
  const v = (agents || []).map((a) => a[field]).filter(Number.isFinite);
  return v.length ? Math.min(...v) : null;
}

/** The parts of a step event the page keeps. */
function compactStep(s) {
  return {
    t_s: s.t_s,
    ego: s.ego,
    agents: s.agents,
    decision: s.decision,
    clearance_m: leastClearance(s.agents),
    scores: s.stakeholders.map((x) => ({ name: x.name, score: x.score, threshold: x.threshold })),
  };
}

/** Streams a run's events (a finished run replays them) into `run`, until `end`. */
function follow(run) {
  const source = new EventSource(`/v1/runs/${run.id}/events`);
  run.source = source;
  source.addEventListener("step", (ev) => {
    run.lastEventId = Number(ev.lastEventId);
    const s = JSON.parse(ev.data);
    if (run.stakeholders.length === 0) run.stakeholders = s.stakeholders.map((x) => x.name);
    run.steps.push(compactStep(s));
    scheduleRender();
  });
  source.addEventListener("replan", (ev) => {
    run.lastEventId = Number(ev.lastEventId);
    run.replans.push(JSON.parse(ev.data));
    scheduleRender();
  });
  source.addEventListener("end", (ev) => {
    run.end = JSON.parse(ev.data);
    // The stream closes after `end`; closing here keeps the browser from reconnecting.
    run.close();
    render();
    if (run === state.main && state.pendingT !== null) {
      const t = state.pendingT;
      state.pendingT = null;
      pick(t, true);
    }
    updateIdle();
    loadRuns();
  });
  source.addEventListener("error", () => {
    if (run.end || run.source !== source) return;
    if (source.readyState === EventSource.CLOSED) {
      run.close();
      showProblem(new ApiProblem({ title: "The event stream failed", detail: `The stream of run ${run.id} closed before its end event; reopen the run to continue.`, request: `GET /v1/runs/${run.id}/events` }));
      updateIdle();
    } else {
      // The browser reconnects by itself, with Last-Event-ID: no gap, no duplicate.
      $("run-status").textContent = `connection lost; reconnecting after event ${run.lastEventId}…`;
      settleIfOver(run, source);
    }
  });
}

/**
 * A run cut off by a crash has no `end` event: its stream closes after the last event, and
 * the browser would reconnect for ever. Once the run says it is over and every event it
 * recorded has arrived, stop and show its status.
 */
async function settleIfOver(run, source) {
  let meta;
  try {
    meta = await api(`/v1/runs/${run.id}`);
  } catch (e) {
    return; // The server is away: keep reconnecting.
  }
  if (run.source !== source || run.end || meta.status === "running" || meta.last_event_id > run.lastEventId) return;
  run.close();
  run.meta = meta;
  run.end = { status: meta.status, summary: meta.summary, detail: meta.detail || "the run has no end event" };
  render();
  updateIdle();
}

async function loadRun(id, key) {
  const meta = await api(`/v1/runs/${encodeURIComponent(id)}`);
  const run = new RunData(meta, key);
  try {
    run.scene = await api(`/dashboard/runs/${meta.id}/scene`);
  } catch (e) {
    showProblem(e);
  }
  return run;
}

async function openRun(id, { push = true } = {}) {
  clearProblems();
  setState("loading");
  let run;
  try {
    run = await loadRun(id, "main");
  } catch (e) {
    showProblem(e);
    setState(state.main ? (state.main.source ? "live" : "idle") : "empty");
    return;
  }
  state.main?.close();
  if (state.compare && state.compare.id === run.id) {
    state.compare.close();
    state.compare = null;
  }
  state.main = run;
  state.cursorT = null;
  $("replans").replaceChildren();
  $("explain").replaceChildren();
  $("main").dataset.run = String(run.id);
  if (push) history.replaceState(null, "", `/?run=${run.id}${state.compare ? `&compare=${state.compare.id}` : ""}`);
  setState("live");
  follow(run);
  render();
  renderRuns();
}

async function compareRun(id) {
  if (!state.main) return;
  let run;
  try {
    run = await loadRun(id, "compare");
  } catch (e) {
    showProblem(e);
    return;
  }
  state.compare?.close();
  state.compare = run;
  history.replaceState(null, "", `/?run=${state.main.id}&compare=${run.id}`);
  follow(run);
  render();
  renderRuns();
}

function clearCompare() {
  state.compare?.close();
  state.compare = null;
  if (state.main) history.replaceState(null, "", `/?run=${state.main.id}`);
  render();
  renderRuns();
  updateIdle();
}

function setState(s) {
  $("main").dataset.state = s;
}

/** Idle once no stream is open (the browser test waits for this). */
function updateIdle() {
  const streaming = [state.main, state.compare].some((r) => r && r.source);
  setState(state.main ? (streaming ? "live" : "idle") : "empty");
}

// ---------------------------------------------------------------- "why (not) here?"

function pick(t_s, explain) {
  state.cursorT = t_s;
  $("explain-t").value = t_s.toFixed(1);
  render();
  if (explain) explainAt(t_s);
}

async function explainAt(t_s) {
  const run = state.main;
  if (!run) return;
  const out = $("explain");
  out.replaceChildren(h("p", { class: "muted" }, `Asking why (not) at ${num(t_s, 1)} s…`));
  try {
    const e = await api(`/v1/runs/${run.id}/explain?t=${encodeURIComponent(t_s)}`);
    if (state.main !== run) return;
    out.replaceChildren(explanation(e));
  } catch (err) {
    out.replaceChildren();
    showProblem(err, out);
  }
}

// ---------------------------------------------------------------- drawing

function scheduleRender() {
  if (state.renderPending) return;
  state.renderPending = true;
  // A timer rather than requestAnimationFrame: it also fires in a background tab and in a
  // headless browser, and ~12 frames/s is plenty for 10 steps/s of simulated time.
  setTimeout(render, 80);
}

function runs() {
  return [state.main, state.compare].filter(Boolean);
}

function series(run, value, id) {
  return {
    id,
    run: run.key,
    label: `${run.label}: ${id}`,
    color: run.key === "main" ? "#0b3d91" : "#8a3ffc",
    dash: run.key === "main" ? null : "long",
    points: run.steps.map((s) => [s.t_s, value(s)]),
  };
}

function render() {
  state.renderPending = false;
  const all = runs();
  const tMax = Math.max(1, ...all.map((r) => (r.steps.length ? r.steps[r.steps.length - 1].t_s : 0)));
  renderHead();

  const scoreSeries = [];
  const markers = [];
  for (const run of all) {
    run.stakeholders.forEach((name, i) => {
      const c = colour(name);
      const at = (s) => s.scores[i];
      scoreSeries.push({ id: `threshold:${name}`, run: run.key, label: `${run.label}: ${name}'s threshold`, color: c, dash: "short", points: run.steps.map((s) => [s.t_s, at(s).threshold]) });
      scoreSeries.push({ id: `score:${name}`, run: run.key, label: `${run.label}: ${name}'s score`, color: c, dash: run.key === "main" ? null : "long", points: run.steps.map((s) => [s.t_s, at(s).score]) });
    });
    for (const rp of run.replans) markers.push({ t_s: rp.t_s, run: run.key, label: `${run.key === "main" ? "" : `run ${run.id}: `}replan ${rp.index}` });
  }
  scoreChart.render({ series: scoreSeries, markers, tMax, cursorT: state.cursorT });
  speedChart.render({ series: all.map((r) => series(r, (s) => s.ego.speed_mps, "speed")), markers, tMax, cursorT: state.cursorT });
  distanceChart.render({ series: all.map((r) => series(r, (s) => s.clearance_m, "clearance")), markers, tMax, cursorT: state.cursorT });
  renderLegend(all);

  const scene = state.main?.scene || null;
  roadView.render(scene, all.map((r) => ({ key: r.key, label: r.label, steps: r.steps, replans: r.replans })), state.cursorT);
  renderRoadCaption();
  $("compare-key").hidden = !state.compare;
  renderReplans();
  renderComparison();
}

function swatch(color, dash) {
  const s = svg("svg", { viewBox: "0 0 28 8", class: "swatch", "aria-hidden": "true" });
  s.append(svg("line", { x1: 1, x2: 27, y1: 4, y2: 4, stroke: color, class: `line ${dash ? "dash-" + dash : ""}` }));
  return s;
}

function renderLegend(all) {
  const items = [];
  const seen = new Set();
  for (const run of all) {
    for (const name of run.stakeholders) {
      if (seen.has(name)) continue;
      seen.add(name);
      items.push(h("li", { "data-stakeholder": name }, swatch(colour(name)), ` ${name}`));
    }
  }
  items.push(h("li", {}, swatch("#555", "short"), " threshold"));
  if (state.compare) items.push(h("li", {}, swatch("#555", "long"), ` ${state.compare.label}`));
  $("score-legend").replaceChildren(...items);
}

function renderHead() {
  const run = state.main;
  if (!run) return;
  const m = run.meta;
  $("run-title").textContent = `Run ${m.id}: ${m.scenario} (${m.scenario_file}), ${m.mode}`;
  const created = m.created_at.replace("T", " ").replace(/\.\d+Z$/, " UTC");
  $("run-meta").textContent = `pace ${m.pace}; created ${created}; stakeholders ${m.stakeholders.join(", ")} (${m.stakeholder_files} files)`;
  const last = run.steps[run.steps.length - 1];
  const status = run.end ? run.end.status : run.source ? "running" : m.status;
  const progress = `${run.steps.length} steps, ${run.replans.length} replan${run.replans.length === 1 ? "" : "s"}${last ? `, t = ${num(last.t_s, 1)} s` : ""}`;
  $("run-status").textContent = `${status}: ${progress}${run.end && run.end.detail ? ` — ${run.end.detail}` : ""}`;
  $("run-status").dataset.status = status;
  const summary = summaryList(run.end ? run.end.summary : null);
  $("run-summary").replaceChildren(...(summary ? [summary] : []));
  const c = state.compare;
  $("compare-info").replaceChildren(
    ...(c
      ? [`Overlaid (dashed): ${c.label}${c.end ? `, ${c.end.status}` : ", loading"}. `, h("button", { type: "button", class: "small", onclick: clearCompare }, "Stop comparing")]
      : []),
  );
}

function renderRoadCaption() {
  const run = state.main;
  const s = run && run.steps.length ? run.steps[run.steps.length - 1] : null;
  const at = state.cursorT === null ? (s ? `the latest step, ${num(s.t_s, 1)} s` : "—") : `${num(state.cursorT, 1)} s (chosen on the chart)`;
  $("road-caption").textContent = `Poses at ${at}. Solid: the path followed; dashed: the replanned path; dotted: the initial plan.`;
}

function renderReplans() {
  const list = $("replans");
  const run = state.main;
  if (!run) return;
  if (list.children.length !== run.replans.length) {
    list.replaceChildren(...run.replans.map((rp) => replanItem(rp, (t) => pick(t, true))));
  }
  $("no-replans").hidden = run.replans.length > 0 || !run.end;
}

function renderComparison() {
  const box = $("comparison");
  const a = state.main;
  const b = state.compare;
  if (!a || !b || !a.end || !b.end) {
    box.replaceChildren();
    return;
  }
  const sa = a.end.summary;
  const sb = b.end.summary;
  if (!sa || !sb) {
    box.replaceChildren();
    return;
  }
  const row = (label, f) => h("tr", {}, h("th", { scope: "row" }, label), h("td", {}, f(sa)), h("td", {}, f(sb)));
  const names = [...new Set([...Object.keys(sa.min_score), ...Object.keys(sb.min_score)])];
  box.replaceChildren(
    h(
      "table",
      { class: "states" },
      h("caption", {}, "The two runs side by side"),
      h("thead", {}, h("tr", {}, h("th", {}, ""), h("th", { scope: "col" }, a.label), h("th", { scope: "col" }, b.label))),
      h(
        "tbody",
        {},
        row("goal reached at", (s) => (s.reached_goal ? `${num(s.time_to_goal_s, 1)} s` : `no (${s.end})`)),
        row("replans", (s) => String(s.replans.length)),
        names.map((n) => row(`lowest score: ${n}`, (s) => num(s.min_score[n], 3))),
        row("into the oncoming lane", (s) => `${num(s.max_oncoming_intrusion_m, 2)} m`),
        row("least clearance (bodies)", (s) => `${num(leastOf(s.agents, "min_clearance_m"), 2)} m`),
        row("collision", (s) => (s.collision ? "yes" : "no")),
      ),
    ),
  );
}

// ---------------------------------------------------------------- runs list

async function loadRuns(more = false) {
  try {
    const page = await api(more && state.next ? state.next : "/v1/runs?limit=10");
    state.runs = more ? [...state.runs, ...page.runs] : page.runs;
    state.next = page.next;
    renderRuns();
  } catch (e) {
    showProblem(e);
  }
}

function renderRuns() {
  const openId = state.main ? state.main.id : null;
  const compareId = state.compare ? state.compare.id : null;
  $("runs-list").replaceChildren(...state.runs.map((r) => runItem(r, { onOpen: (id) => openRun(id), onCompare: compareRun, openId, compareId })));
  $("runs-empty").hidden = state.runs.length > 0;
  $("runs-more").hidden = !state.next;
}

// ---------------------------------------------------------------- starting runs

async function start(options) {
  clearProblems();
  const button = $("start-button");
  button.disabled = true;
  try {
    const created = await startRun(options);
    await openRun(created.id);
    // After opening (which clears the old problems): the compiler's warnings, if any.
    const warnings = created.warnings || [];
    if (warnings.length) {
      showProblem(new ApiProblem({ title: "The stakeholder files have warnings", detail: "The run started regardless.", diagnostics: warnings }));
    }
    loadRuns();
  } catch (e) {
    showProblem(e);
  } finally {
    button.disabled = false;
  }
}

$("start-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const form = ev.target;
  const scenario = form.elements.scenario.files[0] || null;
  const stakeholders = [...form.elements.stakeholders.files];
  start({ mode: form.elements.mode.value, pace: form.elements.pace.value, scenario, stakeholders });
});

$("explain-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const t = Number($("explain-t").value);
  if ($("explain-t").value === "" || !Number.isFinite(t)) return;
  pick(t, true);
});

$("runs-refresh").addEventListener("click", () => loadRuns());
$("runs-more").addEventListener("click", () => loadRuns(true));
$("open-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const id = $("open-id").value.trim();
  if (id) openRun(id);
});

// ---------------------------------------------------------------- deep links

async function boot() {
  const q = new URLSearchParams(location.search);
  loadRuns();
  if (q.has("start")) {
    const mode = q.get("start");
    const pace = q.get("pace") || "max";
    const radio = document.querySelector(`input[name=mode][value="${CSS.escape(mode)}"]`);
    if (radio) radio.checked = true;
    await start({ mode, pace });
  } else if (q.has("run")) {
    // `t`: explain that time once the run's records are in (at once if it has ended).
    const t = q.has("t") ? Number(q.get("t")) : NaN;
    if (Number.isFinite(t)) state.pendingT = t;
    await openRun(q.get("run"), { push: false });
    if (state.main && state.main.meta.status !== "running" && state.pendingT !== null) {
      state.pendingT = null;
      pick(t, true);
    }
  }
  if (q.has("compare") && state.main) await compareRun(q.get("compare"));
}

boot();
