// The dashboard: start runs, follow them over SSE, play them back as a scene, read their
// decisions and replans, ask why (not), compare any number of runs, export figures. State
// lives here; chart.js, road.js and views.js only draw, playback.js only keeps time,
// export.js only makes files.

import { api, startRun, checkFiles, cancelRun, ApiProblem, token, setToken } from "./api.js";
import { Chart, svg } from "./chart.js";
import { RoadView, stepAt } from "./road.js";
import { Playback } from "./playback.js";
import { downloadPng, downloadSvg } from "./export.js";
import { h, num, replanItem, explanation, problem, runItem, summaryList, checkReport, decisionText, answerCard, decisionTable, outcomesTable } from "./views.js";

const $ = (id) => document.getElementById(id);

// By order of first appearance of a stakeholder's name. Okabe-Ito's hues, darkened where
// needed so that every line keeps 3:1 against the chart's white and the held-back shading.
const PALETTE = ["#0072b2", "#c2410c", "#007a5a", "#b8488f", "#8a6100", "#1d232a", "#6a3d9a", "#2b7bb9"];
const colours = new Map();
function colour(name) {
  if (!colours.has(name)) colours.set(name, PALETTE[colours.size % PALETTE.length]);
  return colours.get(name);
}
/** Each run's colour (its car, path, speed) and dash (its score lines), by its place. */
const RUN_COLOURS = ["#0b3d91", "#6a3d9a", "#8a4100", "#007a5a", "#b8488f", "#1d232a", "#8a6100", "#2b7bb9"];
const RUN_DASHES = [null, "long", "dot", "dashdot", "mid", "longdot", "short"];
/** What each dash looks like in a legend (the style sheet's `dash-*`). */
const DASH_ARRAYS = { long: "9 4", dot: "1.5 3", dashdot: "10 3 2 3", mid: "5 3", longdot: "14 3 2 3 2 3", short: "2 4" };

/** The supervisor's decisions that hold back a replan a score asks for (shaded). */
const HELD = new Set(["held:disarmed", "held:too_soon", "held:max_replans", "held:as_predicted"]);

/** One run as the page knows it: its metadata, and the events received so far. */
class RunData {
  constructor(meta, key, place) {
    this.id = meta.id;
    this.meta = meta;
    this.key = key; // "main" (the open run), "compare", "compare-2", ... (the compared ones)
    this.place = place;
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

  get short() {
    return `run ${this.id}`;
  }

  get colour() {
    return RUN_COLOURS[this.place % RUN_COLOURS.length];
  }

  get dash() {
    return RUN_DASHES[this.place % RUN_DASHES.length];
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
  /** The compared runs, in the order they were added. */
  others: [],
  /** The time shown, s; null: the latest step (following a live run). */
  cursorT: null,
  /** The time window of the charts, [t0, t1] s; null: the whole run. */
  window: null,
  /** Stakeholders hidden from the score charts (by the legend). */
  hidden: new Set(),
  layout: "overlay",
  /** The compared runs' scenes side by side (else drawn over the open run's). */
  sideBySide: false,
  /** The candidate selected in the decision table (its name), for the decision shown. */
  candidate: null,
  runs: [],
  next: null,
  renderPending: false,
  pendingT: null,
  urlWritten: 0,
  explainTimer: null,
  /** Frames shown since the playback started, and their script's time, ms. */
  frames: { n: 0, ms: 0 },
};

const scoreChart = new Chart($("score-chart"), { label: "Scores over time", yLabel: "score (0–1)", yMin: 0, yMax: 1.05, height: 250, onPick: pick, onWindow: setWindow });
const speedChart = new Chart($("speed-chart"), { label: "Ego speed over time", yLabel: "speed (m/s)", height: 170, onPick: pick, onWindow: setWindow });
const distanceChart = new Chart($("distance-chart"), { label: "Least clearance to any agent (between the bodies) over time", yLabel: "clearance (m)", height: 170, onPick: pick, onWindow: setWindow });
const roadView = new RoadView($("road"), { label: "The scene from above", onView: sceneViewChanged });
/** One chart per stakeholder, made when the panel layout first needs it. */
const panels = new Map();
/** One scene per run, side by side, made when first needed. */
const sceneViews = new Map();

const playback = new Playback({
  onTick: (t) => {
    if (playback.playing) readClock();
    showTime(t);
  },
  onEnd: () => {
    // Caught up with a live run: follow it; else stay at the end.
    if (state.main && state.main.source) setFollow(true);
    else syncPlayback();
    writeUrl();
  },
  end: () => (state.main ? state.main.lastT : 0),
});

// ---------------------------------------------------------------- errors

/**
 * Shows a problem in `where` (next to the control that caused it; the top of the page for
 * the rest), scrolled into view without taking the focus from where the user is.
 */
function showProblem(p, where = $("errors")) {
  const prob = p instanceof ApiProblem ? p : new ApiProblem({ title: "Something went wrong", detail: String(p && p.message ? p.message : p) });
  const node = problem(prob, () => node.remove());
  where.append(node);
  node.scrollIntoView({ block: "nearest" });
}

function clearProblems() {
  for (const id of ["errors", "start-errors", "open-errors"]) $(id).replaceChildren();
}

// ---------------------------------------------------------------- following a run

/** The least distance between the ego's body and any agent's at a step (null: no agent). */
function leastClearance(agents) {
  const c = (agents || []).map((a) => (a.signals ? a.signals.clearance : null)).filter(Number.isFinite);
  return c.length ? Math.min(...c) : null;
}

/** The parts of a step event the page keeps. */
function compactStep(s) {
  return {
    t_s: s.t_s,
    ego: s.ego,
    agents: s.agents.map((a) => ({ x_m: a.x_m, y_m: a.y_m, heading_rad: a.heading_rad, speed_mps: a.speed_mps, signals: { clearance: a.signals ? a.signals.clearance : null } })),
    decision: s.decision,
    path: s.reference ? s.reference.path : 0,
    plan: s.reference && s.reference.plan ? s.reference.plan : null,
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

async function loadRun(id, key, place) {
  const meta = await api(`/v1/runs/${encodeURIComponent(id)}`);
  const run = new RunData(meta, key, place);
  try {
    run.scene = await api(`/dashboard/runs/${meta.id}/scene`);
  } catch (e) {
    showProblem(e);
  }
  return run;
}

async function openRun(id, { push = true, where = $("errors") } = {}) {
  clearProblems();
  setState("loading");
  let run;
  try {
    run = await loadRun(id, "main", 0);
  } catch (e) {
    showProblem(e, where);
    setState(state.main ? (state.main.source ? "live" : "idle") : "empty");
    return;
  }
  state.main?.close();
  for (const r of state.others) r.close();
  state.others = [];
  playback.stop();
  state.main = run;
  state.cursorT = null;
  state.window = null;
  state.candidate = null;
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

/** Adds run `id` to the comparison, or takes it out when it is in. */
async function compareRun(id, { write = true } = {}) {
  if (!state.main || String(id) === String(state.main.id)) return;
  const there = state.others.find((r) => String(r.id) === String(id));
  if (there) {
    removeCompare(there);
    return;
  }
  let run;
  try {
    run = await loadRun(id, "", 0);
  } catch (e) {
    showProblem(e, $("open-errors"));
    return;
  }
  if (state.others.some((r) => r.id === run.id)) return;
  state.others.push(run);
  placeOthers();
  if (write) writeUrl();
  follow(run);
  render();
  renderRuns();
}

/** Keys and places by order: the first compared run is `compare` (place 1), then `compare-2`. */
function placeOthers() {
  state.others.forEach((r, i) => {
    r.key = i === 0 ? "compare" : `compare-${i + 1}`;
    r.place = i + 1;
  });
}

function removeCompare(run) {
  run.close();
  state.others = state.others.filter((r) => r !== run);
  sceneViews.get(run.id)?.wrap.remove();
  sceneViews.delete(run.id);
  placeOthers();
  writeUrl();
  render();
  renderRuns();
  updateIdle();
}

function clearCompare() {
  for (const r of [...state.others]) removeCompare(r);
}

function setState(s) {
  $("main").dataset.state = s;
  // The first time all that is shown is in and drawn, on the page's clock (the browser tests
  // report the page's load time from it).
  if ((s === "idle" || s === "empty") && performance.getEntriesByName("dashboard:ready").length === 0) {
    performance.mark("dashboard:ready");
  }
}

/** Idle once no stream is open (the browser test waits for this). */
function updateIdle() {
  const streaming = runs().some((r) => r.source);
  setState(state.main ? (streaming ? "live" : "idle") : "empty");
}

// ---------------------------------------------------------------- the time shown

/** Shows time `t_s` (null: the latest step) without asking anything (a playback frame). */
function showTime(t_s) {
  const began = performance.now();
  state.cursorT = t_s;
  for (const c of allCharts()) c.setCursor(t_s);
  renderRoad();
  renderDecision();
  followWhy();
  syncPlayback();
  if (playback.playing && performance.now() - state.urlWritten > 1000) writeUrl();
  // What a frame costs in script, ms, on average since the playback started (the browser
  // test reads it beside the frame rate).
  const f = state.frames;
  f.n += 1;
  f.ms += performance.now() - began;
  $("playback").dataset.frameMs = (f.ms / f.n).toFixed(2);
}

/**
 * "Why (not) here?" follows the time shown: its field at once, its answer once the time
 * rests (not at every frame of a playback).
 */
function followWhy() {
  const t = state.cursorT ?? (state.main ? state.main.lastT : null);
  if (t === null) return;
  if ($("explain-t").value !== t.toFixed(1)) $("explain-t").value = t.toFixed(1);
  clearTimeout(state.explainTimer);
  if (playback.playing || !state.main || state.main.source) return;
  state.explainTimer = setTimeout(() => explainAt(Math.round(t * 10) / 10), 350);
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

/** Sets a text or an attribute only when it changes (a playback frame touches little). */
function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}

function setAttr(el, name, value) {
  if (el.getAttribute(name) !== value) el.setAttribute(name, value);
}

function syncPlayback() {
  const run = state.main;
  $("playback").hidden = !run;
  if (!run) return;
  const end = run.lastT;
  const shown = state.cursorT === null ? end : Math.min(state.cursorT, end);
  const scrub = $("scrub");
  if (scrub.max !== end.toFixed(1)) scrub.max = end.toFixed(1);
  if (scrub.value !== shown.toFixed(1)) scrub.value = shown.toFixed(1);
  setText($("clock"), `${num(shown, 1)} s of ${num(end, 1)} s${run.source ? " (live)" : ""}`);
  const play = $("play");
  setText(play, playback.playing ? "Pause" : "Play");
  setAttr(play, "aria-pressed", String(playback.playing));
  setAttr($("follow"), "aria-pressed", String(state.cursorT === null && !playback.playing));
  const w = state.window;
  setText($("window-info"), w ? `showing ${num(w[0], 1)}–${num(w[1], 1)} s` : "");
}

function togglePlay() {
  const run = state.main;
  if (!run) return;
  if (playback.playing) {
    playback.stop();
    syncPlayback();
    writeUrl();
    followWhy();
    return;
  }
  let from = state.cursorT ?? 0;
  if (from >= run.lastT - 1e-9) from = 0; // At the end: from the start.
  playback.speed = Number($("speed").value);
  state.frames = { n: 0, ms: 0 };
  playback.play(from);
  readClock();
  showTime(from);
}

/**
 * Writes the playback clock's reading: the time shown and the wall time it was read at, ms
 * (the browser test checks the speed from two readings, whatever the frame rate; the end's
 * clamped reading is not one).
 */
function readClock() {
  $("playback").dataset.clock = `${playback.t} ${playback.wall}`;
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
  writeUrl();
}

/** The end of the longest run shown, s. */
function tMax() {
  return Math.max(1, ...runs().map((r) => r.lastT));
}

/** Zooms the charts' time window by `factor` (< 1: in) about the time shown, any layout. */
function zoomBy(factor) {
  const end = tMax();
  const [t0, t1] = state.window || [0, end];
  const at = state.cursorT ?? (t0 + t1) / 2;
  const span = Math.min(Math.max((t1 - t0) * factor, 1), end);
  if (span >= end - 1e-9) return setWindow(null);
  const f = t1 > t0 ? (at - t0) / (t1 - t0) : 0.5;
  const start = Math.min(Math.max(at - f * span, 0), end - span);
  setWindow([start, start + span]);
}

/** The whole view in the address, to share: runs, time, layout, what is hidden, zoom, speed. */
function writeUrl() {
  state.urlWritten = performance.now();
  if (!state.main) return;
  const q = new URLSearchParams();
  q.set("run", state.main.id);
  if (state.others.length) q.set("compare", state.others.map((r) => r.id).join(","));
  if (state.cursorT !== null) q.set("t", state.cursorT.toFixed(1));
  if (state.layout !== "overlay") q.set("layout", state.layout);
  if (state.hidden.size) q.set("hide", [...state.hidden].join(","));
  if (state.window) q.set("window", state.window.map((v) => v.toFixed(2)).join(","));
  const speed = $("speed").value;
  if (speed !== "1") q.set("speed", speed);
  const v = roadView.view;
  if (v.zoom !== 1) q.set("zoom", v.zoom.toFixed(3));
  if (v.follow !== null) q.set("follow", v.follow ? "1" : "0");
  if (v.centre && !v.follow) q.set("centre", v.centre.map((c) => c.toFixed(2)).join(","));
  if (state.sideBySide) q.set("scenes", "side");
  if (state.candidate) q.set("candidate", state.candidate);
  history.replaceState(null, "", `/?${q.toString().replace(/%2C/g, ",")}`);
}

/** Reads the view the address keeps (the part that needs no run loaded). */
function readUrl(q) {
  if (q.get("layout") === "panels") {
    state.layout = "panels";
    document.querySelector("input[name=score-layout][value=panels]").checked = true;
  }
  if (q.has("hide")) state.hidden = new Set(q.get("hide").split(",").filter(Boolean));
  const w = (q.get("window") || "").split(",").map(Number);
  if (w.length === 2 && w.every(Number.isFinite) && w[1] > w[0]) state.window = w;
  const speed = q.get("speed");
  if (speed && [...$("speed").options].some((o) => o.value === speed)) $("speed").value = speed;
  const view = {};
  const zoom = Number(q.get("zoom"));
  if (q.has("zoom") && zoom > 0) view.zoom = zoom;
  if (q.has("follow")) view.follow = q.get("follow") === "1";
  const c = (q.get("centre") || "").split(",").map(Number);
  if (c.length === 2 && c.every(Number.isFinite)) view.centre = c;
  roadView.view = { ...roadView.view, ...view };
  state.sideBySide = q.get("scenes") === "side";
  $("scenes-side").checked = state.sideBySide;
  state.candidate = q.get("candidate");
}

function sceneViewChanged(view) {
  for (const s of sceneViews.values()) s.view.setView({ zoom: view.zoom, follow: view.follow });
  syncSceneControls();
  writeUrl();
}

// ---------------------------------------------------------------- "why (not) here?"

function pick(t_s, explain) {
  playback.stop();
  state.cursorT = t_s;
  $("explain-t").value = t_s.toFixed(1);
  clearTimeout(state.explainTimer);
  render();
  writeUrl();
  if (explain) explainAt(t_s);
  else followWhy();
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
    // The short answer goes beside the scene, where the user looks; the full table stays
    // below. Nothing takes the focus.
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
  // A timer rather than requestAnimationFrame: it also fires in a background tab, and ~12
  // frames/s is plenty for a stream of 10 steps/s of simulated time.
  setTimeout(render, 80);
}

function runs() {
  return [state.main, ...state.others].filter(Boolean);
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
    color: run.colour,
    dash: run.dash,
    points: run.steps.map((s) => [s.t_s, value(s)]),
  };
}

/** A stakeholder's score and threshold series of a run (its index in the run's steps). */
function stakeholderSeries(run, name, i) {
  const c = colour(name);
  const other = run.key === "main" ? "" : `, run ${run.id}`;
  return [
    { id: `threshold:${name}`, run: run.key, label: `${run.label}: ${name}'s threshold`, short: `${name} threshold${other}`, readout: false, color: c, dash: "short", points: run.steps.map((s) => [s.t_s, s.scores[i].threshold]) },
    { id: `score:${name}`, run: run.key, label: `${run.label}: ${name}'s score`, short: `${name}${other}`, color: c, dash: run.dash, points: run.steps.map((s) => [s.t_s, s.scores[i].score]) },
  ];
}

/**
 * Spans of consecutive steps of the open run where the supervisor held back while one of
 * `names` was below its threshold: a panel shades only its own stakeholder's.
 */
function heldSpans(run, names) {
  const out = [];
  if (!run) return out;
  const idx = names.map((n) => run.stakeholders.indexOf(n)).filter((i) => i >= 0);
  let open = null;
  for (const s of run.steps) {
    const below = idx.some((i) => s.scores[i] && s.scores[i].score < s.scores[i].threshold);
    if (HELD.has(s.decision) && below) {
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

function stakeholderNames() {
  const names = [];
  for (const run of runs()) for (const n of run.stakeholders) if (!names.includes(n)) names.push(n);
  return names;
}

function render() {
  state.renderPending = false;
  const all = runs();
  renderHead();

  const names = stakeholderNames();
  const shownNames = names.filter((n) => !state.hidden.has(n));
  const markers = [];
  for (const run of all) {
    for (const rp of run.replans) markers.push({ t_s: rp.t_s, run: run.key === "main" ? "main" : "compare", label: `${run.key === "main" ? "" : `run ${run.id}: `}replan ${rp.index}` });
  }
  const common = { markers, tMax: tMax(), window: state.window, cursorT: state.cursorT };

  const overlay = state.layout === "overlay";
  $("score-chart").hidden = !overlay;
  $("score-panels").hidden = overlay;
  const spans = heldSpans(state.main, shownNames);
  if (overlay) {
    const scoreSeries = [];
    for (const run of all) run.stakeholders.forEach((name, i) => shownNames.includes(name) && scoreSeries.push(...stakeholderSeries(run, name, i)));
    scoreChart.render({ ...common, series: scoreSeries, spans, levels: thresholdLevels(state.main, shownNames) });
    for (const p of panels.values()) p.wrap.remove();
    panels.clear();
  } else {
    scoreChart.clear();
    renderPanels(all, shownNames, common);
  }
  speedChart.render({ ...common, series: all.map((r) => series(r, (s) => s.ego.speed_mps, "speed")) });
  distanceChart.render({ ...common, series: all.map((r) => series(r, (s) => s.clearance_m, "clearance")) });
  renderLegend(names);
  renderHeld(spans);

  renderRoad();
  renderDecision();
  $("compare-key").hidden = state.others.length === 0;
  $("scenes-choice").hidden = state.others.length === 0;
  renderReplans();
  renderComparison();
  renderRuns();
  syncPlayback();
}

/** The paper's layout: one chart per stakeholder, its threshold labelled, its own holds. */
function renderPanels(all, names, common) {
  for (const [name, p] of panels) {
    if (!names.includes(name)) {
      p.wrap.remove();
      panels.delete(name);
    }
  }
  for (const [index, name] of names.entries()) {
    let p = panels.get(name);
    if (!p) {
      const wrap = h("div", { class: "panel", "data-stakeholder": name });
      const head = h("div", { class: "section-head" }, h("h3", { class: "panel-title" }, name));
      const figure = h("figure", { class: "chart-box" });
      wrap.append(head, figure);
      $("score-panels").append(wrap);
      const chart = new Chart(figure, { label: `${name}'s score over time`, yLabel: "score (0–1)", yMin: 0, yMax: 1.05, height: 140, onPick: pick, onWindow: setWindow });
      head.append(exportButtons(() => panelFigure(name), `${name}'s score`, `scores-${name.replace(/[^A-Za-z0-9_-]+/g, "_")}`));
      p = { wrap, chart };
      panels.set(name, p);
    }
    // Keeps the order of `names`, moving a panel only when it is out of place: a move
    // between a button's press and release would lose the click.
    const box = $("score-panels");
    if (box.children[index] !== p.wrap) box.insertBefore(p.wrap, box.children[index] || null);
    const series = [];
    for (const run of all) {
      const i = run.stakeholders.indexOf(name);
      if (i >= 0) series.push(...stakeholderSeries(run, name, i));
    }
    const main = state.main;
    const i = main ? main.stakeholders.indexOf(name) : -1;
    const last = main && main.steps.length && i >= 0 ? main.steps[main.steps.length - 1].scores[i] : null;
    const levels = last ? [{ v: last.threshold, below: true, text: `${name}'s threshold ${last.threshold.toFixed(2)}` }] : [];
    p.chart.render({ ...common, series, spans: heldSpans(main, [name]), levels });
  }
}

/** The replan whose decision is shown: the one in force at the time shown, else the nearest. */
function decisionShown() {
  const run = state.main;
  if (!run) return null;
  const judged = run.replans.filter((r) => r.decision);
  if (!judged.length) return null;
  const t = state.cursorT ?? run.lastT;
  const before = judged.filter((r) => r.t_s <= t + 1e-9);
  if (before.length) return { replan: before[before.length - 1], inForce: true, when: "in force at the time shown" };
  return { replan: judged[0], inForce: false, when: `the nearest: ${num(judged[0].t_s - t, 1)} s after the time shown` };
}

function renderDecision() {
  const box = $("decision");
  const shown = decisionShown();
  const run = state.main;
  const selected = shown ? state.candidate || shown.replan.decision.chosen : null;
  const key = JSON.stringify([run ? run.id : null, shown ? shown.replan.index : null, shown ? shown.inForce : null, selected, run ? run.replans.length : 0]);
  if (box.dataset.key === key) {
    // The same table: only how far the nearest replan is changes (at every playback frame).
    const when = box.querySelector(".decision .when");
    if (when && shown) setText(when, shown.when);
    return;
  }
  box.dataset.key = key;
  if (!shown) {
    const paper = run && run.replans.length;
    box.replaceChildren(h("p", { class: "hint" }, paper ? "This run's replans judged no candidates (the paper's policy makes one plan per replan): the plan in force is drawn in the scene." : "No decision yet: the candidates of the replan in force (or the nearest) appear here, for runs whose policy judges candidates."));
    return;
  }
  const names = shown.replan.decision.candidates.map((c) => c.name);
  box.replaceChildren(
    decisionTable(shown.replan, {
      selected: names.includes(selected) ? selected : shown.replan.decision.chosen,
      when: shown.when,
      onSelect: (name) => {
        state.candidate = name;
        renderDecision();
        renderRoad();
        writeUrl();
      },
    }),
  );
}

function renderRoad() {
  const shown = decisionShown();
  const candidates = shown ? { replan: shown.replan, selected: state.candidate || shown.replan.decision.chosen } : null;
  const all = runs().map((r) => ({ key: r.key, label: r.label, short: r.short, colour: r.colour, steps: r.steps, replans: r.replans }));
  const side = state.sideBySide && state.others.length > 0;
  $("road").hidden = side;
  $("scenes").hidden = !side;
  if (side) {
    for (const run of runs()) {
      let s = sceneViews.get(run.id);
      if (!s) {
        const wrap = h("figure", { class: "chart-box", id: `scene-${run.id}`, "data-run": run.id });
        const caption = h("figcaption", {});
        wrap.append(caption);
        $("scenes").append(wrap);
        const view = new RoadView(wrap, { label: `The scene of run ${run.id}`, onView: (v) => roadView.setView({ zoom: v.zoom, follow: v.follow }) || sceneViewChanged(v) });
        view.view = { ...view.view, zoom: roadView.view.zoom, follow: roadView.view.follow };
        s = { wrap, caption, view };
        sceneViews.set(run.id, s);
      }
      $("scenes").append(s.wrap); // In the runs' order.
      s.caption.textContent = run.label;
      const me = all.find((r) => r.key === run.key);
      s.view.render({ scene: run.scene, runs: [me], cursorT: state.cursorT, candidates: run === state.main ? candidates : null, height: 280 });
    }
  } else {
    roadView.render({ scene: state.main?.scene || null, runs: all, cursorT: state.cursorT, candidates });
  }
  syncSceneControls();
  renderRoadCaption();
}

function syncSceneControls() {
  setAttr($("scene-follow"), "aria-pressed", String(!!roadView.followNow));
}

function swatch(color, dash) {
  const s = svg("svg", { viewBox: "0 0 28 8", class: "swatch", "aria-hidden": "true" });
  s.append(svg("line", { x1: 1, x2: 27, y1: 4, y2: 4, stroke: color, class: `line ${dash ? "dash-" + dash : ""}` }));
  return s;
}

/** The legend: a click hides or shows a stakeholder, "only" isolates it (again: all). */
function renderLegend(names) {
  const key = JSON.stringify([names, [...state.hidden], state.others.map((r) => r.id)]);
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
  for (const r of state.others) items.push(h("li", { "data-run": r.id }, swatch("#56606a", r.dash), ` ${r.label}`));
  list.replaceChildren(...items);
}

function toggleStakeholder(name) {
  if (state.hidden.has(name)) state.hidden.delete(name);
  else state.hidden.add(name);
  render();
  writeUrl();
}

function isolateStakeholder(name, names) {
  const only = names.every((n) => n === name || state.hidden.has(n)) && !state.hidden.has(name);
  state.hidden = only ? new Set() : new Set(names.filter((n) => n !== name));
  render();
  writeUrl();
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

// ---------------------------------------------------------------- figures

/** "Run 3 (cyclist_overtake, supervised)", and the runs compared with it. */
function figureTitle(what, atTime) {
  const m = state.main ? state.main.meta : null;
  const who = m ? `Run ${m.id} (${m.scenario}, ${m.mode})` : "No run";
  const vs = state.others.length ? ` vs ${state.others.map((r) => r.label).join(", ")}` : "";
  const t = atTime ? ` at ${num(state.cursorT ?? (state.main ? state.main.lastT : 0), 1)} s` : "";
  return `${who}${vs}: ${what}${t}`;
}

/** The runs' keys in a legend: solid, then each compared run's dash. */
function runKeys(colourOf) {
  return runs().map((r) => ({ label: r.label, color: colourOf ? colourOf(r) : "#56606a", dash: r.dash ? DASH_ARRAYS[r.dash] : null }));
}

function scoreLegend(names, spans) {
  const items = names.map((n) => ({ label: n, color: colour(n) }));
  items.push({ label: "threshold", color: "#56606a", dash: DASH_ARRAYS.short, width: 1.5 });
  if (state.others.length) items.push(...runKeys());
  if (runs().some((r) => r.replans.length)) items.push({ label: "replan", color: "#a3261b", dash: "4 3", width: 1.5 });
  if (spans.length) items.push({ label: "held back while below the threshold", kind: "band", color: "#fdf0dc" });
  if (state.cursorT !== null) items.push({ label: `time shown (${num(state.cursorT, 1)} s)`, color: "#1d232a", width: 1.5 });
  return items;
}

function scoresFigure() {
  if (state.layout === "panels") return panelsFigure();
  const names = stakeholderNames().filter((n) => !state.hidden.has(n));
  return { title: figureTitle("stakeholders' scores"), parts: [{ root: scoreChart.root }], legend: scoreLegend(names, heldSpans(state.main, names)) };
}

function panelFigure(name) {
  return { title: figureTitle(`${name}'s score`), parts: [{ root: panels.get(name).chart.root }], legend: scoreLegend([name], heldSpans(state.main, [name])) };
}

function panelsFigure() {
  const names = [...panels.keys()];
  return { name: "scores-panels", title: figureTitle("stakeholders' scores, one panel each"), parts: names.map((n) => ({ root: panels.get(n).chart.root, heading: n })), legend: scoreLegend(names, heldSpans(state.main, names)) };
}

function lineFigure(chart, what) {
  const legend = runKeys((r) => r.colour);
  if (state.cursorT !== null) legend.push({ label: `time shown (${num(state.cursorT, 1)} s)`, color: "#1d232a", width: 1.5 });
  return { title: figureTitle(what), parts: [{ root: chart.root }], legend };
}

function sceneFigure() {
  const side = state.sideBySide && state.others.length > 0;
  const parts = side ? runs().map((r) => ({ root: sceneViews.get(r.id).view.root, heading: r.label })) : [{ root: roadView.root }];
  const kinds = new Set(runs().flatMap((r) => (r.scene ? r.scene.agents.map((a) => a.kind) : [])));
  const legend = runs().map((r) => ({ label: `the car, ${r.label}`, kind: "box", color: r.key === "main" ? "#0b3d91" : "#6a3d9a", fill: r.key === "main" ? "#7fb3ff" : "none", dash: r.key === "main" ? null : "4 2" }));
  legend.push({ label: "its path (thick: up to the time shown)", color: "#0b3d91", width: 3 });
  legend.push({ label: "the plan in force", color: "#b45309", dash: "8 5", width: 4 });
  if (decisionShown()) legend.push({ label: "the selected candidate", color: "#8a4100", width: 3 });
  if (kinds.has("cyclist") || kinds.has("pedestrian")) legend.push({ label: "cyclist or pedestrian", kind: "box", color: "#7c2d12", fill: "#c2410c" });
  if (kinds.has("car") || kinds.has("obstacle")) legend.push({ label: "car or obstacle", kind: "box", color: "#1d232a", fill: "#3d454d" });
  if (kinds.size) legend.push({ label: "predicted path of an agent", color: "#c2410c", dash: "6 3" }, { label: "an agent's trail", color: "#c2410c", dash: "1 3" });
  legend.push({ label: "velocity (1 s ahead)", color: "#1d232a", width: 1.5 });
  legend.push({ label: "goal region", kind: "box", color: "#1f7a4d", fill: "none", dash: "5 3" });
  return { title: figureTitle("the scene", true), parts, legend };
}

/** PNG and SVG buttons for a figure (`figure()` makes it when pressed). */
function exportButtons(figure, title, name) {
  const file = (f, ext) => `run-${state.main ? state.main.id : "none"}-${f.name || name}${state.cursorT === null ? "" : `-t${state.cursorT.toFixed(1)}`}.${ext}`;
  const fail = (e) => showProblem(new ApiProblem({ title: "The image could not be made", detail: String(e && e.message ? e.message : e) }));
  const png = () => {
    const f = figure();
    downloadPng(f, file(f, "png")).catch(fail);
  };
  const svgFile = () => {
    const f = figure();
    downloadSvg(f, file(f, "svg"));
  };
  return h(
    "span",
    { class: "exports" },
    h("button", { type: "button", class: "small", "data-export": "png", "aria-label": `Download ${title} as PNG`, onclick: png }, "PNG"),
    h("button", { type: "button", class: "small", "data-export": "svg", "aria-label": `Download ${title} as SVG`, onclick: svgFile }, "SVG"),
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
  const key = JSON.stringify(state.others.map((r) => [r.id, r.end ? r.end.status : null]));
  const info = $("compare-info");
  if (info.dataset.key !== key) {
    info.dataset.key = key;
    info.replaceChildren(
      ...(state.others.length
        ? [`Compared: ${state.others.map((c) => `${c.label}${c.end ? `, ${c.end.status}` : ", loading"}`).join("; ")}. `, h("button", { type: "button", class: "small", onclick: clearCompare }, "Stop comparing")]
        : []),
    );
  }
}

function renderRoadCaption() {
  const run = state.main;
  const s = run && run.steps.length ? stepAt(run.steps, state.cursorT) : null;
  const at = state.cursorT === null ? (s ? `the latest step, ${num(s.t_s, 1)} s` : "—") : `${num(state.cursorT, 1)} s (chosen)`;
  const follow = roadView.followNow ? " The view follows the car." : "";
  setText($("road-caption"), `At ${at}: every body with its heading and velocity (the arrow: 1 s of travel), the plan in force (dashed orange), where the car predicts each agent (dashed), the trails, and the decision's selected candidate. Wheel or + − zoom, drag pans.${follow}`);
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
  const all = runs();
  const key = JSON.stringify(all.map((r) => [r.id, !!r.end]));
  if (box.dataset.key === key) return;
  box.dataset.key = key;
  if (all.length < 2 || !all.some((r) => r.end)) {
    box.replaceChildren();
    return;
  }
  box.replaceChildren(outcomesTable(all));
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
    showProblem(e, $("open-errors"));
  }
}

/**
 * The list, patched in place: an entry is rebuilt only when what it shows changed, so that
 * a press on one of its buttons is not lost to a redraw while a run streams.
 */
function renderRuns() {
  const openId = state.main ? state.main.id : null;
  const compared = state.others.map((r) => r.id);
  const list = $("runs-list");
  const old = new Map([...list.children].map((li) => [li.dataset.run, li]));
  const items = state.runs.map((r) => {
    const mine = runs().find((x) => x.id === r.id);
    const live = mine ? mine.tally : null;
    // What this entry shows (not the whole comparison: another run's change keeps it).
    const key = JSON.stringify([r, live, r.id === openId, openId === null, compared.includes(r.id)]);
    const existing = old.get(String(r.id));
    if (existing && existing.dataset.key === key) return existing;
    const li = runItem(r, { onOpen: (id) => openRun(id, { where: $("open-errors") }), onCompare: (id) => compareRun(id), openId, compared, live });
    li.dataset.key = key;
    return li;
  });
  // Same entries in the same places: swap only the rebuilt ones (moving every entry would
  // cancel a press on one whose button is not rebuilt).
  if (items.length === list.children.length && items.every((li, i) => li === list.children[i] || li.dataset.run === list.children[i].dataset.run)) {
    items.forEach((li, i) => li !== list.children[i] && list.children[i].replaceWith(li));
  } else list.replaceChildren(...items);
  $("runs-empty").hidden = state.runs.length > 0;
  $("runs-more").hidden = !state.next;
}

// ---------------------------------------------------------------- starting runs

/** The paper's experiment as a file: `scenarios/cyclist_overtake.toml`, as the server has it. */
async function paperScenario() {
  const response = await fetch("/dashboard/cyclist_overtake.toml");
  if (!response.ok) throw new ApiProblem({ title: "The paper's scenario could not be read", status: response.status, request: "GET /dashboard/cyclist_overtake.toml" });
  return new File([await response.text()], "cyclist_overtake.toml", { type: "text/plain" });
}

/** Starts a run; a problem is shown in `where` (beside the control that started it). */
async function start(options, where = $("errors")) {
  clearProblems();
  const button = $("start-button");
  button.disabled = true;
  try {
    const created = await startRun(options);
    await openRun(created.id);
    // After opening (which clears the old problems): the compiler's warnings, if any.
    const warnings = created.warnings || [];
    if (warnings.length) {
      showProblem(new ApiProblem({ title: "The stakeholder files have warnings", detail: "The run started regardless.", diagnostics: warnings }), where);
    }
    loadRuns();
  } catch (e) {
    showProblem(e, where);
  } finally {
    button.disabled = false;
  }
}

/** The paper's experiment (its scenario file, the embedded stakeholders). */
async function startPaper(mode, pace, where) {
  let scenario;
  try {
    scenario = await paperScenario();
  } catch (e) {
    showProblem(e, where);
    return;
  }
  await start({ mode, pace, scenario, stakeholders: [] }, where);
}

$("start-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const form = ev.target;
  const scenario = form.elements.scenario.files[0] || null;
  const stakeholders = [...form.elements.stakeholders.files];
  const mode = form.elements.mode.value;
  const pace = form.elements.pace.value;
  if (!scenario && stakeholders.length === 0) startPaper(mode, pace, $("start-errors"));
  else start({ mode, pace, scenario, stakeholders }, $("start-errors"));
});

$("explain-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const t = Number($("explain-t").value);
  if ($("explain-t").value === "" || !Number.isFinite(t)) return;
  pick(t, true);
});

$("runs-refresh").addEventListener("click", () => loadRuns());
$("quick-start").addEventListener("click", () => startPaper("supervised", "max", $("errors")));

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
$("speed").addEventListener("change", () => {
  playback.setSpeed(Number($("speed").value));
  writeUrl();
});
$("scrub").addEventListener("input", () => {
  playback.stop();
  showTime(Number($("scrub").value));
});
$("scrub").addEventListener("change", () => writeUrl());
$("zoom-in").addEventListener("click", () => zoomBy(0.5));
$("zoom-out").addEventListener("click", () => zoomBy(2));
$("zoom-all").addEventListener("click", () => setWindow(null));
$("scene-follow").addEventListener("click", () => roadView.setFollow(!roadView.followNow));
$("scene-fit").addEventListener("click", () => roadView.fit());
$("scene-zoom-in").addEventListener("click", () => roadView.zoomAt(1.25, null));
$("scene-zoom-out").addEventListener("click", () => roadView.zoomAt(0.8, null));
$("scenes-side").addEventListener("change", () => {
  state.sideBySide = $("scenes-side").checked;
  renderRoad();
  writeUrl();
});
for (const radio of document.querySelectorAll("input[name=score-layout]")) {
  radio.addEventListener("change", () => {
    state.layout = radio.value;
    render();
    writeUrl();
  });
}
// Keys for the whole page, outside fields (a focused chart or scene has its own): k plays
// or pauses, comma and full stop step.
document.addEventListener("keydown", (ev) => {
  const t = ev.target;
  if (ev.ctrlKey || ev.metaKey || ev.altKey || (t && t.closest && t.closest("input, select, textarea, button, svg.chart, svg.road, tr[tabindex]"))) return;
  if (ev.key === "k") togglePlay();
  else if (ev.key === ",") stepBy(-0.1);
  else if (ev.key === ".") stepBy(0.1);
  else return;
  ev.preventDefault();
});

$("score-exports").append(exportButtons(scoresFigure, "the scores", "scores"));
$("speed-exports").append(exportButtons(() => lineFigure(speedChart, "the car's speed"), "the speed", "speed"));
$("distance-exports").append(exportButtons(() => lineFigure(distanceChart, "the least clearance to an agent, between the bodies"), "the clearance", "clearance"));
$("road-exports").append(exportButtons(sceneFigure, "the scene", "scene"));

// Charts are drawn at their box's pixel width: redraw when it changes (the window's resize
// too, in case the observer's callback came before the new layout).
function resizeAll() {
  for (const c of allCharts()) c.resize();
  roadView.resize();
  for (const s of sceneViews.values()) s.view.resize();
}
new ResizeObserver(resizeAll).observe($("main"));
window.addEventListener("resize", () => setTimeout(resizeAll, 0));

$("runs-more").addEventListener("click", () => loadRuns(true));
$("open-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const id = $("open-id").value.trim();
  if (id) openRun(id, { where: $("open-errors") });
});

// ---------------------------------------------------------------- deep links

async function boot() {
  const q = new URLSearchParams(location.search);
  loadRuns();
  setInterval(() => {
    if (document.visibilityState === "visible") loadRuns();
  }, RUNS_POLL_MS);
  readUrl(q);
  if (q.has("start")) {
    const mode = q.get("start");
    const pace = q.get("pace") || "max";
    const radio = document.querySelector(`input[name=mode][value="${CSS.escape(mode)}"]`);
    if (radio) radio.checked = true;
    await startPaper(mode, pace, $("errors"));
  } else if (q.has("run")) {
    // `t`: show and explain that time once the run's records are in (at once if it has
    // ended).
    const t = q.has("t") ? Number(q.get("t")) : NaN;
    if (Number.isFinite(t)) state.pendingT = t;
    const keep = { hidden: state.hidden, window: state.window, candidate: state.candidate };
    await openRun(q.get("run"), { push: false });
    Object.assign(state, keep);
    if (state.main && state.main.meta.status !== "running" && state.pendingT !== null) {
      state.pendingT = null;
      pick(t, true);
    }
  }
  for (const id of (q.get("compare") || "").split(",").filter(Boolean)) {
    if (state.main) await compareRun(id, { write: false });
  }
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
