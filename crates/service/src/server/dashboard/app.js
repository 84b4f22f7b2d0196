// The dashboard: start runs, follow them over SSE, play them back, read their replans, ask
// why (not), overlay two runs, export what is drawn. State lives here; chart.js, road.js and
// views.js only draw, playback.js only keeps time, export.js only makes files.

import { api, startRun, checkFiles, cancelRun, ApiProblem, token, setToken } from "./api.js";
import { Chart, svg } from "./chart.js";
import { RoadView } from "./road.js";
import { Playback } from "./playback.js";
import { downloadPng, downloadSvg } from "./export.js";
import { h, num, replanItem, explanation, problem, runItem, summaryList, checkReport, decisionText, answerCard } from "./views.js";

const $ = (id) => document.getElementById(id);

// By order of first appearance of a stakeholder's name. Okabe-Ito's hues, darkened where
// needed so that every line keeps 3:1 against the chart's white and the held-back shading.
const PALETTE = ["#0072b2", "#c2410c", "#007a5a", "#b8488f", "#8a6100", "#1d232a", "#6a3d9a", "#2b7bb9"];
const colours = new Map();
function colour(name) {
  if (!colours.has(name)) colours.set(name, PALETTE[colours.size % PALETTE.length]);
  return colours.get(name);
}

/** The supervisor's decisions that hold back a replan a score asks for (shaded). */
const HELD = new Set(["held:disarmed", "held:too_soon", "held:max_replans", "held:as_predicted"]);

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

  get lastT() {
    return this.steps.length ? this.steps[this.steps.length - 1].t_s : 0;
  }

  /** Its own tally, fresher than the runs list's while it streams. */
  get tally() {
    const status = this.end ? this.end.status : this.source ? "running" : this.meta.status;
    return { steps: this.steps.length, replans: this.replans.length, t_s: this.steps.length ? this.lastT : null, status };
  }

  close() {
    if (this.source) this.source.close();
    this.source = null;
  }
}

const state = {
  main: null,
  compare: null,
  /** The time shown, s; null: the latest step (following a live run). */
  cursorT: null,
  /** The time window of the charts, [t0, t1] s; null: the whole run. */
  window: null,
  /** Stakeholders hidden from the score charts (by the legend). */
  hidden: new Set(),
  layout: "overlay",
  runs: [],
  next: null,
  renderPending: false,
  pendingT: null,
  urlWritten: 0,
};

const scoreChart = new Chart($("score-chart"), { label: "Scores over time", yLabel: "score", yMin: 0, yMax: 1.05, height: 250, onPick: pick, onWindow: setWindow });
const speedChart = new Chart($("speed-chart"), { label: "Ego speed over time", yLabel: "speed (m/s)", height: 170, onPick: pick, onWindow: setWindow });
const distanceChart = new Chart($("distance-chart"), { label: "Least clearance to any agent (between the bodies) over time", yLabel: "clearance (m)", height: 170, onPick: pick, onWindow: setWindow });
const roadView = new RoadView($("road"));
/** One chart per stakeholder, made when the panel layout first needs it. */
const panels = new Map();

const playback = new Playback({
  onTick: (t) => showTime(t),
  onEnd: () => {
    // Caught up with a live run: follow it; else stay at the end.
    if (state.main && state.main.source) setFollow(true);
    else syncPlayback();
    writeUrl();
  },
  end: () => (state.main ? state.main.lastT : 0),
});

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
    syncPlayback();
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
  playback.stop();
  state.main = run;
  state.cursorT = null;
  state.window = null;
  $("replans").replaceChildren();
  $("explain").replaceChildren();
  $("answer-body").replaceChildren(h("p", { class: "hint" }, "Choose a time: the answer appears here."));
  $("check-report").replaceChildren();
  $("main").dataset.run = String(run.id);
  if (push) writeUrl();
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
  writeUrl();
  follow(run);
  render();
  renderRuns();
}

function clearCompare() {
  state.compare?.close();
  state.compare = null;
  writeUrl();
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

// ---------------------------------------------------------------- the time shown

/** Shows time `t_s` (null: the latest step) without asking anything. */
function showTime(t_s) {
  state.cursorT = t_s;
  for (const c of allCharts()) c.setCursor(t_s);
  renderRoad();
  syncPlayback();
  if (playback.playing && performance.now() - state.urlWritten > 1000) writeUrl();
}

/** Follows the latest step of the open run (true), or holds the time shown (false). */
function setFollow(on) {
  if (on) {
    playback.stop();
    state.cursorT = null;
    render();
    writeUrl();
  }
  syncPlayback();
}

function syncPlayback() {
  const run = state.main;
  $("playback").hidden = !run;
  if (!run) return;
  const end = run.lastT;
  const shown = state.cursorT === null ? end : Math.min(state.cursorT, end);
  const scrub = $("scrub");
  scrub.max = end.toFixed(1);
  scrub.value = shown.toFixed(1);
  $("clock").textContent = `${num(shown, 1)} s of ${num(end, 1)} s${run.source ? " (live)" : ""}`;
  const play = $("play");
  play.textContent = playback.playing ? "Pause" : "Play";
  play.setAttribute("aria-pressed", String(playback.playing));
  $("follow").setAttribute("aria-pressed", String(state.cursorT === null && !playback.playing));
  const w = state.window;
  $("window-info").textContent = w ? `showing ${num(w[0], 1)}–${num(w[1], 1)} s` : "";
}

function togglePlay() {
  const run = state.main;
  if (!run) return;
  if (playback.playing) {
    playback.stop();
    syncPlayback();
    writeUrl();
    return;
  }
  let from = state.cursorT ?? 0;
  if (from >= run.lastT - 1e-9) from = 0; // At the end: from the start.
  playback.speed = Number($("speed").value);
  playback.play(from);
  showTime(from);
}

function stepBy(dt) {
  if (!state.main) return;
  playback.stop();
  const now = state.cursorT ?? state.main.lastT;
  pick(Math.round(Math.min(Math.max(now + dt, 0), state.main.lastT) * 10) / 10, false);
}

function setWindow(w) {
  state.window = w;
  render();
}

/** The run, the comparison, the time and the layout in the address: a link to share. */
function writeUrl() {
  state.urlWritten = performance.now();
  if (!state.main) return;
  const q = new URLSearchParams();
  q.set("run", state.main.id);
  if (state.compare) q.set("compare", state.compare.id);
  if (state.cursorT !== null) q.set("t", state.cursorT.toFixed(1));
  if (state.layout !== "overlay") q.set("layout", state.layout);
  history.replaceState(null, "", `/?${q}`);
}

// ---------------------------------------------------------------- "why (not) here?"

function pick(t_s, explain) {
  playback.stop();
  state.cursorT = t_s;
  $("explain-t").value = t_s.toFixed(1);
  render();
  writeUrl();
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
    // The short answer goes beside the chart that was clicked, where the user looks; the
    // full table stays below. Nothing takes the focus.
    $("answer-body").replaceChildren(answerCard(e));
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

function allCharts() {
  return [scoreChart, speedChart, distanceChart, ...[...panels.values()].map((p) => p.chart)];
}

function series(run, value, id) {
  return {
    id,
    run: run.key,
    label: `${run.label}: ${id}`,
    short: run.key === "main" ? id : `${id}, run ${run.id}`,
    color: run.key === "main" ? "#0b3d91" : "#6a3d9a",
    dash: run.key === "main" ? null : "long",
    points: run.steps.map((s) => [s.t_s, value(s)]),
  };
}

/** A stakeholder's score and threshold series of a run (its index in the run's steps). */
function stakeholderSeries(run, name, i) {
  const c = colour(name);
  const other = run.key === "main" ? "" : `, run ${run.id}`;
  return [
    { id: `threshold:${name}`, run: run.key, label: `${run.label}: ${name}'s threshold`, short: `${name} threshold${other}`, readout: false, color: c, dash: "short", points: run.steps.map((s) => [s.t_s, s.scores[i].threshold]) },
    { id: `score:${name}`, run: run.key, label: `${run.label}: ${name}'s score`, short: `${name}${other}`, color: c, dash: run.key === "main" ? null : "long", points: run.steps.map((s) => [s.t_s, s.scores[i].score]) },
  ];
}

/** Spans of consecutive steps where the supervisor held back (the open run's). */
function heldSpans(run) {
  const out = [];
  if (!run) return out;
  let open = null;
  for (const s of run.steps) {
    if (HELD.has(s.decision)) {
      if (open && open.kind === s.decision) open.t1 = s.t_s;
      else {
        open = { t0: s.t_s, t1: s.t_s, kind: s.decision };
        out.push(open);
      }
    } else open = null;
  }
  for (const sp of out) {
    sp.t1 = Math.max(sp.t1, sp.t0 + 0.1);
    sp.label = `${num(sp.t0, 1)}–${num(sp.t1, 1)} s: ${decisionText(sp.kind)}`;
  }
  return out;
}

/** The thresholds of the stakeholders shown, one label per value (they often coincide). */
function thresholdLevels(run, names) {
  const byValue = new Map();
  if (!run || run.steps.length === 0) return [];
  const last = run.steps[run.steps.length - 1];
  run.stakeholders.forEach((name, i) => {
    if (!names.includes(name)) return;
    const v = last.scores[i].threshold;
    const key = v.toFixed(2);
    if (!byValue.has(key)) byValue.set(key, { v, names: [] });
    byValue.get(key).names.push(name);
  });
  return [...byValue.values()].map(({ v, names: n }) => ({ v, below: true, text: `threshold ${v.toFixed(2)}: ${n.join(", ")}` }));
}

function render() {
  state.renderPending = false;
  const all = runs();
  const tMax = Math.max(1, ...all.map((r) => r.lastT));
  renderHead();

  const names = [];
  for (const run of all) for (const n of run.stakeholders) if (!names.includes(n)) names.push(n);
  const shownNames = names.filter((n) => !state.hidden.has(n));
  const markers = [];
  for (const run of all) {
    for (const rp of run.replans) markers.push({ t_s: rp.t_s, run: run.key, label: `${run.key === "main" ? "" : `run ${run.id}: `}replan ${rp.index}` });
  }
  const spans = heldSpans(state.main);
  const common = { markers, tMax, window: state.window, cursorT: state.cursorT };

  const overlay = state.layout === "overlay";
  $("score-chart").hidden = !overlay;
  $("score-panels").hidden = overlay;
  if (overlay) {
    const scoreSeries = [];
    for (const run of all) run.stakeholders.forEach((name, i) => shownNames.includes(name) && scoreSeries.push(...stakeholderSeries(run, name, i)));
    scoreChart.render({ ...common, series: scoreSeries, spans, levels: thresholdLevels(state.main, shownNames) });
    for (const p of panels.values()) p.wrap.remove();
    panels.clear();
  } else {
    scoreChart.clear();
    renderPanels(all, shownNames, common, spans);
  }
  speedChart.render({ ...common, series: all.map((r) => series(r, (s) => s.ego.speed_mps, "speed")) });
  distanceChart.render({ ...common, series: all.map((r) => series(r, (s) => s.clearance_m, "clearance")) });
  renderLegend(names);
  renderHeld(spans);

  renderRoad();
  $("compare-key").hidden = !state.compare;
  renderReplans();
  renderComparison();
  renderRuns();
  syncPlayback();
}

/** The paper's layout: one chart per stakeholder, its threshold labelled. */
function renderPanels(all, names, common, spans) {
  for (const [name, p] of panels) {
    if (!names.includes(name)) {
      p.wrap.remove();
      panels.delete(name);
    }
  }
  for (const name of names) {
    let p = panels.get(name);
    if (!p) {
      const wrap = h("div", { class: "panel", "data-stakeholder": name });
      const head = h("div", { class: "section-head" }, h("h3", { class: "panel-title" }, name));
      const figure = h("figure", { class: "chart-box" });
      wrap.append(head, figure);
      $("score-panels").append(wrap);
      const chart = new Chart(figure, { label: `${name}'s score over time`, yLabel: "score", yMin: 0, yMax: 1.05, height: 140, onPick: pick, onWindow: setWindow });
      head.append(exportButtons(chart.root, `${name}'s score`, `scores-${name.replace(/[^A-Za-z0-9_-]+/g, "_")}`));
      p = { wrap, chart };
      panels.set(name, p);
    }
    $("score-panels").append(p.wrap); // Keeps the order of `names`.
    const series = [];
    for (const run of all) {
      const i = run.stakeholders.indexOf(name);
      if (i >= 0) series.push(...stakeholderSeries(run, name, i));
    }
    const main = state.main;
    const i = main ? main.stakeholders.indexOf(name) : -1;
    const last = main && main.steps.length && i >= 0 ? main.steps[main.steps.length - 1].scores[i] : null;
    const levels = last ? [{ v: last.threshold, below: true, text: `${name}'s threshold ${last.threshold.toFixed(2)}` }] : [];
    p.chart.render({ ...common, series, spans, levels });
  }
}

function renderRoad() {
  const scene = state.main?.scene || null;
  roadView.render(scene, runs().map((r) => ({ key: r.key, label: r.label, steps: r.steps, replans: r.replans })), state.cursorT);
  renderRoadCaption();
}

function swatch(color, dash) {
  const s = svg("svg", { viewBox: "0 0 28 8", class: "swatch", "aria-hidden": "true" });
  s.append(svg("line", { x1: 1, x2: 27, y1: 4, y2: 4, stroke: color, class: `line ${dash ? "dash-" + dash : ""}` }));
  return s;
}

/** The legend: a click hides or shows a stakeholder, "only" isolates it (again: all). */
function renderLegend(names) {
  const key = JSON.stringify([names, [...state.hidden], !!state.compare]);
  const list = $("score-legend");
  if (list.dataset.key === key) return; // Unchanged: keep the buttons (and a press on one).
  list.dataset.key = key;
  const items = names.map((name) => {
    const shown = !state.hidden.has(name);
    const only = shown && names.every((n) => n === name || state.hidden.has(n));
    return h(
      "li",
      { "data-stakeholder": name },
      h("button", { type: "button", class: "small toggle", "aria-pressed": String(shown), title: shown ? `Hide ${name}` : `Show ${name}`, onclick: () => toggleStakeholder(name) }, swatch(colour(name)), name),
      h("button", { type: "button", class: "small only", "aria-pressed": String(only), "aria-label": only ? "Show every stakeholder" : `Show only ${name}`, onclick: () => isolateStakeholder(name, names) }, only ? "all" : "only"),
    );
  });
  items.push(h("li", {}, swatch("#56606a", "short"), " threshold"));
  if (state.compare) items.push(h("li", {}, swatch("#56606a", "long"), ` ${state.compare.label}`));
  list.replaceChildren(...items);
}

function toggleStakeholder(name) {
  if (state.hidden.has(name)) state.hidden.delete(name);
  else state.hidden.add(name);
  render();
}

function isolateStakeholder(name, names) {
  const only = names.every((n) => n === name || state.hidden.has(n)) && !state.hidden.has(name);
  state.hidden = only ? new Set() : new Set(names.filter((n) => n !== name));
  render();
}

/** Where the supervisor held back, each with a link to its why-not. */
function renderHeld(spans) {
  const box = $("held");
  const key = JSON.stringify(spans.map((s) => [s.t0, s.t1, s.kind]));
  if (box.dataset.key === key) return;
  box.dataset.key = key;
  if (spans.length === 0) {
    box.replaceChildren();
    return;
  }
  box.replaceChildren(
    h("p", { class: "hint" }, h("span", { class: "held-key", "aria-hidden": "true" }), " Shaded: a score was below its threshold but the supervisor held back."),
    h(
      "ul",
      { class: "held-list" },
      spans.map((s) => h("li", { "data-span": s.kind }, `${s.label} `, h("button", { type: "button", class: "small", onclick: () => pick(s.t0, true) }, `Why not at ${num(s.t0, 1)} s?`))),
    ),
  );
}

/** PNG and SVG buttons for a drawing. */
function exportButtons(root, title, name) {
  const file = (ext) => `run-${state.main ? state.main.id : "none"}-${name}${state.cursorT === null ? "" : `-t${state.cursorT.toFixed(1)}`}.${ext}`;
  const fail = (e) => showProblem(new ApiProblem({ title: "The image could not be made", detail: String(e && e.message ? e.message : e) }));
  return h(
    "span",
    { class: "exports" },
    h("button", { type: "button", class: "small", "data-export": "png", "aria-label": `Download ${title} as PNG`, onclick: () => downloadPng(root, title, file("png")).catch(fail) }, "PNG"),
    h("button", { type: "button", class: "small", "data-export": "svg", "aria-label": `Download ${title} as SVG`, onclick: () => downloadSvg(root, title, file("svg")) }, "SVG"),
  );
}

function renderHead() {
  const run = state.main;
  $("downloads").hidden = !run;
  $("stop-button").hidden = !(run && run.source && !run.end);
  if (!run) return;
  const m = run.meta;
  const builtin = run.scene && run.scene.scenario_builtin;
  $("run-title").textContent = `Run ${m.id}: ${m.scenario} (${builtin ? "built-in scenario" : m.scenario_file}), ${m.mode}`;
  const created = m.created_at.replace("T", " ").replace(/\.\d+Z$/, " UTC");
  $("run-meta").textContent = `pace ${m.pace}; created ${created}; stakeholders ${m.stakeholders.join(", ")} (${m.stakeholder_files} files)`;
  const files = run.scene ? run.scene.stakeholder_files : [];
  $("run-files").textContent = files.length ? `Files: ${files.join(", ")}` : "";
  const last = run.steps[run.steps.length - 1];
  const status = run.tally.status;
  const progress = `${run.steps.length} steps, ${run.replans.length} replan${run.replans.length === 1 ? "" : "s"}${last ? `, t = ${num(last.t_s, 1)} s` : ""}`;
  $("run-status").textContent = `${status}: ${progress}${run.end && run.end.detail ? ` — ${run.end.detail}` : ""}`;
  $("run-status").dataset.status = status;
  const summary = summaryList(run.end ? run.end.summary : null, status);
  $("run-summary").replaceChildren(...(summary ? [summary] : []));
  const csv = $("steps-csv");
  csv.href = `/v1/runs/${m.id}/steps?format=csv`;
  csv.download = `run-${m.id}-steps.csv`;
  const json = $("steps-json");
  json.href = `/v1/runs/${m.id}/steps?format=json`;
  json.download = `run-${m.id}-steps.json`;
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
  const at = state.cursorT === null ? (s ? `the latest step, ${num(s.t_s, 1)} s` : "—") : `${num(state.cursorT, 1)} s (chosen)`;
  const w = roadView.window;
  const stretch = w ? ` The road is long: shown from y = ${num(w[0], 0)} m to ${num(w[1], 0)} m, following the car.` : "";
  $("road-caption").textContent = `Poses at ${at}. Thick: the path followed up to then, thin: the rest; dashed: the replanned path; dotted: the initial plan; the scale bar is in metres.${stretch}`;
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

/** How often the runs list asks for new runs (started elsewhere, e.g. with curl), ms. */
const RUNS_POLL_MS = 3000;

async function loadRuns(more = false) {
  try {
    const page = await api(more && state.next ? state.next : "/v1/runs?limit=10");
    if (more) {
      state.runs = [...state.runs, ...page.runs];
      state.next = page.next;
    } else if (state.runs.length > page.runs.length && page.runs.length) {
      // Older pages were loaded: keep them, refresh the first page, put new runs on top.
      const fresh = new Map(page.runs.map((r) => [r.id, r]));
      const oldest = Math.min(...page.runs.map((r) => r.id));
      state.runs = [...page.runs, ...state.runs.filter((r) => !fresh.has(r.id) && r.id < oldest)];
    } else {
      state.runs = page.runs;
      state.next = page.next;
    }
    renderRuns();
  } catch (e) {
    if (!more && state.runs.length) return; // A missed poll: the next one retries.
    showProblem(e);
  }
}

/**
 * The list, patched in place: an entry is rebuilt only when what it shows changed, so that
 * a press on one of its buttons is not lost to a redraw while a run streams.
 */
function renderRuns() {
  const openId = state.main ? state.main.id : null;
  const compareId = state.compare ? state.compare.id : null;
  const list = $("runs-list");
  const old = new Map([...list.children].map((li) => [li.dataset.run, li]));
  const items = state.runs.map((r) => {
    const live = r.id === openId ? state.main.tally : r.id === compareId ? state.compare.tally : null;
    const key = JSON.stringify([r, live, openId, compareId]);
    const existing = old.get(String(r.id));
    if (existing && existing.dataset.key === key) return existing;
    const li = runItem(r, { onOpen: (id) => openRun(id), onCompare: compareRun, openId, compareId, live });
    li.dataset.key = key;
    return li;
  });
  const same = items.length === list.children.length && items.every((li, i) => list.children[i] === li);
  if (!same) list.replaceChildren(...items);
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
$("quick-start").addEventListener("click", () => start({ mode: "supervised", pace: "max" }));

$("check-button").addEventListener("click", async () => {
  const out = $("check-report");
  out.replaceChildren();
  const files = [...$("stakeholder-files").files];
  if (files.length === 0) {
    out.append(h("p", { class: "hint" }, "Choose stakeholder files first: the check compiles them without running anything."));
    return;
  }
  try {
    const r = await checkFiles(files);
    if (r.ok) out.append(checkReport(r));
    else showProblem(new ApiProblem({ title: "The stakeholder files have errors", detail: `${r.errors} error${r.errors === 1 ? "" : "s"}, ${r.warnings} warning${r.warnings === 1 ? "" : "s"}; nothing was run.`, diagnostics: r.diagnostics }), out);
  } catch (e) {
    showProblem(e, out);
  }
});

$("stop-button").addEventListener("click", async () => {
  const run = state.main;
  if (!run) return;
  try {
    await cancelRun(run.id); // The stream then ends with the run's `end` event.
  } catch (e) {
    showProblem(e);
  }
});

// ---------------------------------------------------------------- playback and layout controls

$("play").addEventListener("click", togglePlay);
$("step-back").addEventListener("click", () => stepBy(-0.1));
$("step-fwd").addEventListener("click", () => stepBy(0.1));
$("follow").addEventListener("click", () => setFollow(true));
$("speed").addEventListener("change", () => playback.setSpeed(Number($("speed").value)));
$("scrub").addEventListener("input", () => {
  playback.stop();
  showTime(Number($("scrub").value));
});
$("scrub").addEventListener("change", () => writeUrl());
$("zoom-in").addEventListener("click", () => scoreChart.zoomAround(state.cursorT ?? midWindow(), 0.5));
$("zoom-out").addEventListener("click", () => scoreChart.zoomAround(state.cursorT ?? midWindow(), 2));
$("zoom-all").addEventListener("click", () => setWindow(null));
for (const radio of document.querySelectorAll("input[name=score-layout]")) {
  radio.addEventListener("change", () => {
    state.layout = radio.value;
    render();
    writeUrl();
  });
}
// Keys for the whole page, outside fields (a focused chart has its own arrows): k plays
// or pauses, comma and full stop step.
document.addEventListener("keydown", (ev) => {
  const t = ev.target;
  if (ev.ctrlKey || ev.metaKey || ev.altKey || (t && t.closest && t.closest("input, select, textarea, button, svg.chart"))) return;
  if (ev.key === "k") togglePlay();
  else if (ev.key === ",") stepBy(-0.1);
  else if (ev.key === ".") stepBy(0.1);
  else return;
  ev.preventDefault();
});

function midWindow() {
  const [t0, t1] = scoreChart.window;
  return (t0 + t1) / 2;
}

$("score-exports").append(exportButtons(scoreChart.root, "the scores", "scores"));
$("speed-exports").append(exportButtons(speedChart.root, "the speed", "speed"));
$("distance-exports").append(exportButtons(distanceChart.root, "the clearance", "clearance"));
$("road-exports").append(exportButtons(roadView.root, "the road", "road"));

// Charts are drawn at their box's pixel width: redraw when it changes (the window's resize
// too, in case the observer's callback came before the new layout).
function resizeAll() {
  for (const c of allCharts()) c.resize();
  roadView.resize();
}
new ResizeObserver(resizeAll).observe($("main"));
window.addEventListener("resize", () => setTimeout(resizeAll, 0));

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
  setInterval(() => {
    if (document.visibilityState === "visible") loadRuns();
  }, RUNS_POLL_MS);
  if (q.get("layout") === "panels") {
    state.layout = "panels";
    document.querySelector("input[name=score-layout][value=panels]").checked = true;
  }
  if (q.has("start")) {
    const mode = q.get("start");
    const pace = q.get("pace") || "max";
    const radio = document.querySelector(`input[name=mode][value="${CSS.escape(mode)}"]`);
    if (radio) radio.checked = true;
    await start({ mode, pace });
  } else if (q.has("run")) {
    // `t`: show and explain that time once the run's records are in (at once if it has
    // ended).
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

// The token field (servers with `--token-file`): kept in this browser, sent with every
// request. Set before boot so that its first requests and event streams carry it; a new
// token reloads the list (under `--auth-reads` it was refused without one).
{
  const field = document.getElementById("token");
  if (field) {
    field.value = token();
    // A session for the event streams first (a restarted server forgot the last one).
    if (field.value) await setToken(field.value);
    field.addEventListener("change", async () => {
      await setToken(field.value);
      loadRuns();
    });
  }
}

boot();
