// HTML pieces of the page: replans, explanations, problems, the runs table. Text goes in
// through textContent only (never innerHTML), so nothing a file or a run says can inject
// markup.

/** An element with attributes and children (strings become text). */
export function h(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    e.append(c instanceof Node ? c : String(c));
  }
  return e;
}

/** A number for reading: `digits` decimals; "—" for a missing value. */
export function num(v, digits = 2) {
  return typeof v === "number" && Number.isFinite(v) ? v.toFixed(digits) : "—";
}

/** A traffic-rule weight: null is infinite (the oncoming lane forbidden). */
function weight(w) {
  return w === null || w === undefined ? "∞" : num(w, 2);
}

/** `{name: value}` as "name 0.70, other 1.00". */
function pairs(obj, digits = 2, unit = "") {
  const entries = Object.entries(obj || {});
  return entries.length ? entries.map(([k, v]) => `${k} ${num(v, digits)}${unit}`).join(", ") : "—";
}

/** A value a term read: yes/no for a bool, else the number. */
export function inputValue(i) {
  if (i.unit === "bool") return i.value === 1 ? "yes" : i.value === 0 ? "no" : num(i.value, 3);
  return num(i.value, 3);
}

/** Its unit, as a reader wants it: none for a yes/no value or a plain number. */
function inputUnit(i) {
  return i.unit === "bool" || i.unit === "1" ? "—" : i.unit;
}

/** One replan, as an article: the sentence, who and why, the values read, the planner. */
export function replanItem(rp, onShow) {
  const inputs = h(
    "table",
    { class: "inputs" },
    h("caption", {}, "Values the term read"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "name"), h("th", { scope: "col" }, "value"), h("th", { scope: "col" }, "unit"))),
    h("tbody", {}, rp.inputs.map((i) => h("tr", {}, h("td", {}, h("code", {}, i.name)), h("td", { class: "n" }, inputValue(i)), h("td", {}, inputUnit(i))))),
  );
  const p = rp.planner;
  const planner = [
    `search ${p.status.replace(/_/g, " ")}${p.detail ? ` (${p.detail})` : ""}`,
    `traffic-rule weight ${weight(p.traffic_rule_weight_before)} → ${weight(p.traffic_rule_weight_after)}`,
    p.vru_as_obstacle ? "VRU as an obstacle" : null,
    `${p.nodes_expanded} nodes expanded`,
    p.adopted ? "new path adopted" : "old path kept",
  ].filter(Boolean).join("; ");
  return h(
    "li",
    { class: "replan", "data-replan": rp.index, "data-stakeholder": rp.stakeholder },
    h("h3", {}, `Replan ${rp.index} at ${num(rp.t_s, 1)} s: ${rp.stakeholder_title} (${rp.stakeholder})`),
    h("p", { class: "sentence" }, rp.sentence),
    h(
      "dl",
      { class: "facts" },
      h("dt", {}, "stakeholder"), h("dd", {}, `${rp.stakeholder_title} (`, h("code", {}, rp.stakeholder), ")"),
      h("dt", {}, "term"), h("dd", {}, `${rp.term_title} (`, h("code", {}, rp.term), `) = ${num(rp.term_value, 3)}`),
      h("dt", {}, "score"), h("dd", { class: "below" }, `${num(rp.score, 3)} < threshold ${num(rp.threshold, 2)}`),
      h("dt", {}, "falling since"), h("dd", {}, rp.falling_since_s === null ? "dropped at once" : `${num(rp.falling_since_s, 1)} s`),
      rp.also_below.length ? [h("dt", {}, "also below"), h("dd", {}, rp.also_below.map((b) => `${b.stakeholder} ${num(b.score, 3)} < ${num(b.threshold, 2)}`).join(", "))] : null,
      h("dt", {}, "planner"), h("dd", {}, planner),
    ),
    inputs,
    h("button", { type: "button", class: "small", onclick: () => onShow(rp.t_s) }, `Show ${num(rp.t_s, 1)} s`),
  );
}

/** The answer of GET /v1/runs/{id}/explain: the sentence and every stakeholder's state. */
export function explanation(e) {
  const rows = e.stakeholders.map((s) =>
    h(
      "tr",
      { class: s.below ? "below" : null, "data-stakeholder": s.name },
      h("th", { scope: "row" }, s.title, " ", h("code", {}, s.name),
        h("div", { class: "detail" }, `terms: ${pairs(s.terms, 3)}`),
        Object.keys(s.accumulators || {}).length ? h("div", { class: "detail" }, `timers: ${pairs(s.accumulators, 1, " s")}`) : null),
      h("td", { class: "n" }, num(s.score, 3)),
      h("td", { class: "n" }, num(s.threshold, 2)),
      h("td", { class: "n" }, (s.margin >= 0 ? "+" : "") + num(s.margin, 3)),
      h("td", {}, s.would_cross_at_s === null ? (s.below ? "below now" : "not within the horizon") : `${num(s.would_cross_at_s, 1)} s`),
    ),
  );
  return h(
    "div",
    { class: "explanation", "data-t": num(e.t_s, 1) },
    h("p", { class: "sentence" }, e.sentence),
    h("p", { class: "muted" }, `Step ${e.step} at ${num(e.t_s, 1)} s (asked: ${num(e.requested_t_s, 2)} s); decision `, h("code", {}, e.decision),
      e.why_not ? `; nearest its threshold: ${e.why_not.nearest} (margin ${num(e.why_not.margin, 3)})` : "",
      `; crossings projected ${num(e.horizon_s, 0)} s ahead.`),
    h(
      "table",
      { class: "states" },
      h("thead", {}, h("tr", {}, ["stakeholder", "score", "threshold", "margin", "would cross at"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, rows),
    ),
    e.replan ? h("p", {}, `Replan ${e.replan.index} was made at this step: ${e.replan.sentence}`) : null,
  );
}

/** An API problem, readably: title, detail, every invalid field and located diagnostic. */
export function problem(p, onDismiss) {
  const items = [];
  for (const e of p.errors || []) {
    items.push(h("li", {}, h("code", {}, e.key), `: ${e.message}`, e.allowed ? ` (allowed: ${e.allowed})` : ""));
  }
  const diags = (p.diagnostics || []).map((d) =>
    h(
      "li",
      { class: `diagnostic ${d.severity}` },
      h("span", { class: "where" }, `${d.file}:${d.line}:${d.column}`), " ",
      h("strong", {}, `${d.severity}[${d.code}]`), ` ${d.message}`,
      d.hint ? h("div", { class: "hint" }, `hint: ${d.hint}`) : null,
      d.rendered ? h("pre", {}, d.rendered) : null,
    ),
  );
  return h(
    "div",
    { class: "problem", "data-status": p.status || 0 },
    h("h3", {}, p.status ? `${p.title} (${p.status})` : p.title),
    h("p", {}, p.detail),
    p.request ? h("p", { class: "muted" }, "Request: ", h("code", {}, p.request),
      p.type ? [" — ", h("a", { href: p.type }, "what this means")] : null) : null,
    items.length ? h("ul", { class: "errors" }, items) : null,
    diags.length ? h("ol", { class: "diagnostics" }, diags) : null,
    h("button", { type: "button", class: "small", onclick: onDismiss }, "Dismiss"),
  );
}

/** "14:03:22" (local time) of an RFC 3339 instant; the date too when not today. */
export function when(rfc3339) {
  const d = new Date(rfc3339);
  if (Number.isNaN(d.getTime())) return rfc3339;
  const time = d.toLocaleTimeString([], { hour: "2-digit", minute: "2-digit", second: "2-digit", hour12: false });
  const today = new Date().toDateString() === d.toDateString();
  return today ? time : `${d.toLocaleDateString()} ${time}`;
}

/**
 * One entry of the runs list: its id, when it was created, its scenario and file, the
 * controller and pace, and how far it got (`live`: the page's own tally of a run it is
 * streaming, fresher than the list's).
 */
export function runItem(run, { onOpen, onCompare, openId, compared, live }) {
  const steps = live ? live.steps : run.steps;
  const replans = live ? live.replans : run.replans;
  const t_s = live ? live.t_s : run.t_s;
  const status = live ? live.status : run.status;
  const t = t_s === null || t_s === undefined ? "" : ` at ${num(t_s, 1)} s`;
  const files = run.stakeholder_files === "embedded" ? "the paper's stakeholders" : "own stakeholder files";
  // `scenario.toml` is the server's name for a scenario sent as JSON text (the built-in one
  // included): nobody chose it, so it is not shown.
  const file = run.scenario_file === "scenario.toml" ? "" : ` (${run.scenario_file})`;
  const inComparison = compared.includes(run.id);
  return h(
    "li",
    { "data-run": run.id, "data-status": status, "data-steps": steps, class: run.id === openId ? "open" : inComparison ? "compared" : null },
    h("button", { type: "button", class: "small", onclick: () => onOpen(run.id), "aria-current": run.id === openId ? "true" : null }, `Open run ${run.id}`),
    " ",
    h("button", { type: "button", class: "small compare", onclick: () => onCompare(run.id), "aria-pressed": String(inComparison), "aria-label": inComparison ? `Stop comparing run ${run.id}` : `Compare run ${run.id} with the open run`, disabled: run.id === openId || openId === null }, inComparison ? "Compared" : "Compare"),
    h("div", { class: "run-line" }, h("time", { datetime: run.created_at }, when(run.created_at)), ` · ${run.scenario}${file} · ${files}`),
    h(
      "div",
      { class: "run-line" },
      `${run.mode}, pace ${run.pace} · `,
      h("span", { class: status === "running" ? "running" : null }, status),
      `${t} · ${replans} replan${replans === 1 ? "" : "s"}`,
    ),
  );
}

/**
 * A summary in one line per fact. `status` is the run's (a run stopped from outside says
 * so in the status's words: cancelled, or interrupted when the server stopped).
 */
export function summaryList(s, status) {
  if (!s) return null;
  let end;
  if (s.reached_goal) end = `reached the goal at ${num(s.time_to_goal_s, 1)} s`;
  else if (s.end === "cancelled") {
    const how = status === "interrupted" ? "interrupted (the server stopped)" : "cancelled";
    end = `${how} after ${num(s.simulated_s, 1)} s of simulated time`;
  } else end = `ended: ${s.end.replace(/_/g, " ")} at ${num(s.simulated_s, 1)} s`;
  return h(
    "ul",
    { class: "summary" },
    h("li", {}, `${end}${s.collision ? ", COLLISION" : ", no collision"}${s.off_road ? ", off road" : ""}`),
    h("li", {}, `${s.replans.length} replan${s.replans.length === 1 ? "" : "s"}; lowest scores: ${pairs(s.min_score, 3)}`),
    h("li", {}, `deepest into the oncoming lane ${num(s.max_oncoming_intrusion_m, 2)} m, for ${num(s.time_in_oncoming_lane_s, 1)} s`),
    (s.agents || []).map((a) =>
      h("li", {}, `${a.kind} ${a.id}: closest ${num(a.min_clearance_m, 2)} m between the bodies${Number.isFinite(a.min_clearance_t_s) ? ` at ${num(a.min_clearance_t_s, 1)} s` : ""}${Number.isFinite(a.ego_speed_at_min_clearance_mps) ? `, the car at ${num(a.ego_speed_at_min_clearance_mps * 3.6, 0)} km/h` : ""}`),
    ),
    s.mpc_fallbacks ? h("li", {}, `${s.mpc_fallbacks} tracker fallbacks`) : null,
  );
}

/** The report of POST /v1/stakeholders/check: every diagnostic, else what was found. */
export function checkReport(r) {
  if (!r.ok) return null; // Shown as a problem, with its diagnostics.
  const warnings = r.warnings ? ` (${r.warnings} warning${r.warnings === 1 ? "" : "s"})` : "";
  return h(
    "div",
    { class: "check-ok", "data-ok": "true" },
    h("p", {}, h("strong", {}, "No error"), `${warnings}: ${r.stakeholders.length} stakeholder${r.stakeholders.length === 1 ? "" : "s"}.`),
    h(
      "ul",
      {},
      r.stakeholders.map((s) =>
        h("li", { "data-stakeholder": s.name }, h("code", {}, s.name), ` ${s.title}${s.for_each ? ` (one per ${s.for_each})` : ""}: threshold ${num(s.threshold, 2)}, ${s.rule} of ${s.terms.map((t) => t.name).join(", ")} — ${s.file}`),
      ),
    ),
  );
}

/** What the supervisor did at a step, in words. */
export function decisionText(d) {
  switch (d) {
    case "aligned":
      return "aligned: every score at or above its threshold";
    case "replan":
      return "replanned at this step";
    case "held:disarmed":
      return "held back, disarmed: it has replanned for this misalignment already and re-arms once every score recovers";
    case "held:too_soon":
      return "held back, too soon: inside the minimum interval since the last replan";
    case "held:max_replans":
      return "held back, budget used: the run may not replan again";
    case "held:as_predicted":
      return "held back, as predicted: a score is below its threshold, but no lower than the chosen response predicted";
    case "held:supervision_off":
      return "not acted on: a baseline run records scores only";
    case "held:run_ended":
      return "the run ended at this step";
    default:
      return d;
  }
}

/** The short answer beside the chart: the sentence, the decision, who is nearest. */
export function answerCard(e) {
  const below = e.stakeholders.filter((s) => s.below);
  return h(
    "div",
    { class: "answer-card", "data-t": num(e.t_s, 1) },
    h("p", { class: "sentence" }, e.sentence),
    h("p", {}, `Decision at ${num(e.t_s, 1)} s: ${decisionText(e.decision)}.`),
    below.length ? h("p", { class: "below" }, `Below the threshold: ${below.map((s) => `${s.name} ${num(s.score, 3)} < ${num(s.threshold, 2)}`).join(", ")}.`) : null,
    e.why_not ? h("p", {}, `Nearest its threshold: ${e.why_not.nearest} (margin ${num(e.why_not.margin, 3)}).`) : null,
    h("p", {}, h("a", { href: "#why-h" }, "Every stakeholder's state, below")),
  );
}

// ---------------------------------------------------------------- the decision

/** Margins are compared to this tolerance, as the rule does (supervisor/decision.rs `TIE`). */
const TIE = 0.01;
/** Progress breaks the remaining ties when it differs by more than this, m (the same rule). */
const PROGRESS_TIE_M = 0.5;

/** A candidate's predicted margins (least score minus threshold), least first. */
function sortedMargins(c) {
  return c.predicted.map((p) => ({ who: p.stakeholder, m: p.least - p.threshold })).sort((a, b) => a.m - b.m);
}

/**
 * Whether candidate `c` tied with the winner `w` on the objective, and if so what broke the
 * tie: the next-least margin, then progress, else the order (the rule keeps the first of
 * equals; keeping the current plan comes first and wins every tie).
 */
export function tieWith(c, w, objective) {
  if (c === w || c.objective === null || w.objective === null) return null;
  if (c.floors_broken.length !== w.floors_broken.length || Math.abs(c.objective - w.objective) > TIE) return null;
  if (objective === "maximin") {
    const a = sortedMargins(w);
    const b = sortedMargins(c);
    for (let i = 1; i < Math.min(a.length, b.length); i++) {
      if (Math.abs(a[i].m - b[i].m) > TIE) {
        return `tied on the least margin (${num(c.objective, 3)}); broken by the next-least: ${b[i].who} ${num(b[i].m, 3)} against the winner's ${a[i].who} ${num(a[i].m, 3)}`;
      }
    }
  }
  if (Number.isFinite(c.progress_m) && Number.isFinite(w.progress_m) && Math.abs(c.progress_m - w.progress_m) > PROGRESS_TIE_M) {
    return `tied on the objective (${num(c.objective, 3)}); broken by progress: ${num(c.progress_m, 1)} m against the winner's ${num(w.progress_m, 1)} m`;
  }
  return `tied on the objective (${num(c.objective, 3)}) and on every tie-break; the rule keeps the first of equals${w.name === "keep" ? " (keeping the current plan wins every tie)" : ""}`;
}

/**
 * The decision of replan `rp` as a table, one row per candidate: its name in words, planned,
 * each stakeholder's least predicted score (and when), the least body clearance per agent,
 * the floors it breaks, the objective's value, why it lost; the winner marked, ties said.
 * A click (or Enter) on a row selects it (`onSelect(name)`), to draw its path.
 */
export function decisionTable(rp, { selected, onSelect, when }) {
  const d = rp.decision;
  const winner = d.candidates.find((c) => c.chosen) || d.candidates.find((c) => c.name === d.chosen);
  const names = d.candidates.find((c) => c.predicted.length)?.predicted.map((p) => p.stakeholder) || [];
  const agents = Object.keys(d.candidates.find((c) => Object.keys(c.least_clearance_m || {}).length)?.least_clearance_m || {});
  const head = h(
    "tr",
    {},
    h("th", { scope: "col" }, "candidate"),
    h("th", { scope: "col" }, "planned"),
    names.map((n) => h("th", { scope: "col" }, `${n}: least (at)`)),
    agents.map((a) => h("th", { scope: "col" }, `clearance to ${a}`)),
    h("th", { scope: "col" }, "floors broken"),
    h("th", { scope: "col" }, `${d.objective}`),
    h("th", { scope: "col" }, "why not"),
  );
  const rows = d.candidates.map((c) => {
    const tie = winner ? tieWith(c, winner, d.objective) : null;
    const lost = c.chosen ? h("span", { class: "winner" }, "✔ chosen") : tie ? h("span", { class: "tie" }, tie, c.why_not ? `. ${c.why_not}` : "") : c.why_not || "—";
    const pick = () => onSelect(c.name);
    return h(
      "tr",
      { class: c.chosen ? "chosen" : null, "data-candidate": c.name, "aria-selected": String(c.name === selected), tabindex: 0, onclick: pick, onkeydown: (ev) => (ev.key === "Enter" || ev.key === " ") && (ev.preventDefault(), pick()) },
      h("th", { scope: "row" }, c.description, " ", h("code", {}, c.name)),
      h("td", {}, c.planned ? "yes" : "no"),
      names.map((n) => {
        const p = c.predicted.find((x) => x.stakeholder === n);
        return h("td", { class: `n${p && p.least < p.threshold ? " below" : ""}` }, p ? `${num(p.least, 2)} (${num(p.at_s, 1)} s)` : "—");
      }),
      agents.map((a) => h("td", { class: "n" }, c.least_clearance_m && Number.isFinite(c.least_clearance_m[a]) ? `${num(c.least_clearance_m[a], 2)} m` : "—")),
      h("td", {}, c.floors_broken.length ? c.floors_broken.join(", ") : "none"),
      h("td", { class: "n" }, num(c.objective, 3)),
      h("td", {}, lost),
    );
  });
  return h(
    "div",
    { class: "decision", "data-replan": rp.index },
    h("p", { class: "muted" }, `Replan ${rp.index} at ${num(rp.t_s, 1)} s (`, h("span", { class: "when" }, when), `): ${d.candidates.length} candidates predicted ${num(d.horizon_s, 0)} s ahead, judged by ${d.objective}. Select a row to draw its path in the scene.`),
    h("div", { class: "table-scroll" }, h("table", { class: "candidates" }, h("caption", {}, `The candidates of replan ${rp.index}`), h("thead", {}, head), h("tbody", {}, rows))),
    h("p", { class: "decision-sentence" }, d.sentence),
  );
}

// ---------------------------------------------------------------- many runs' outcomes

/**
 * The outcomes of `runs` ([{label, end: {summary}}]) side by side: goal, collision, least
 * clearance per agent, replans by whom, each stakeholder's lowest score; a cell that differs
 * from the first run's is marked, with the difference for a number.
 */
export function outcomesTable(runs) {
  const sums = runs.map((r) => r.end && r.end.summary);
  const agents = [...new Set(sums.flatMap((s) => (s ? s.agents.map((a) => a.id) : [])))];
  const names = [...new Set(sums.flatMap((s) => (s ? Object.keys(s.min_score) : [])))];
  const byWhom = (s) => {
    const counts = new Map();
    for (const r of s.replans) counts.set(r.stakeholder, (counts.get(r.stakeholder) || 0) + 1);
    return s.replans.length ? `${s.replans.length}: ${[...counts].map(([k, n]) => `${k} ×${n}`).join(", ")}` : "none";
  };
  const rows = [
    ["goal reached at", (s) => (s.reached_goal ? s.time_to_goal_s : null), (s) => (s.reached_goal ? `${num(s.time_to_goal_s, 1)} s` : `no (${s.end.replace(/_/g, " ")})`), "s"],
    ["collision", (s) => s.collision, (s) => (s.collision ? "yes" : "no")],
    ["replans, by whom", (s) => byWhom(s), byWhom],
    ...agents.map((id) => {
      const v = (s) => s.agents.find((a) => a.id === id)?.min_clearance_m ?? null;
      return [`least clearance to ${id}`, v, (s) => (v(s) === null ? "—" : `${num(v(s), 2)} m`), "m"];
    }),
    ...names.map((n) => [`lowest score: ${n}`, (s) => s.min_score[n] ?? null, (s) => num(s.min_score[n], 3), ""]),
    ["into the oncoming lane", (s) => s.max_oncoming_intrusion_m, (s) => `${num(s.max_oncoming_intrusion_m, 2)} m`, "m"],
  ];
  const first = sums[0];
  return h(
    "table",
    { class: "states outcomes" },
    h("caption", {}, runs.length === 2 ? "The two runs side by side" : `${runs.length} runs side by side (marked: differs from ${runs[0].label})`),
    h("thead", {}, h("tr", {}, h("th", {}, ""), runs.map((r) => h("th", { scope: "col", "data-run": r.id }, r.label)))),
    h(
      "tbody",
      {},
      rows.map(([label, value, text, unit]) =>
        h(
          "tr",
          { "data-row": label },
          h("th", { scope: "row" }, label),
          sums.map((s, i) => {
            if (!s) return h("td", {}, "running…");
            const v = value(s);
            const base = first ? value(first) : null;
            const differs = i > 0 && first && JSON.stringify(v) !== JSON.stringify(base);
            const delta = differs && typeof v === "number" && typeof base === "number" && unit !== undefined ? ` (${v - base >= 0 ? "+" : "−"}${num(Math.abs(v - base), unit === "" ? 3 : 2)}${unit ? ` ${unit}` : ""})` : "";
            return h("td", { class: differs ? "differs" : null }, text(s) + delta);
          }),
        ),
      ),
    ),
  );
}
