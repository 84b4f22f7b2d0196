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

/** One replan, as an article: the sentence, who and why, the values read, the planner. */
export function replanItem(rp, onShow) {
  const inputs = h(
    "table",
    { class: "inputs" },
    h("caption", {}, "Values the term read"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "name"), h("th", { scope: "col" }, "value"), h("th", { scope: "col" }, "unit"))),
    h("tbody", {}, rp.inputs.map((i) => h("tr", {}, h("td", {}, h("code", {}, i.name)), h("td", { class: "n" }, num(i.value, 3)), h("td", {}, i.unit)))),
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

/** One entry of the runs list. */
export function runItem(run, { onOpen, onCompare, openId, compareId }) {
  const t = run.t_s === null ? "" : ` · ${num(run.t_s, 1)} s`;
  return h(
    "li",
    { "data-run": run.id, class: run.id === openId ? "open" : run.id === compareId ? "compared" : null },
    h("button", { type: "button", class: "small", onclick: () => onOpen(run.id), "aria-current": run.id === openId ? "true" : null }, `Open run ${run.id}`),
    " ",
    h("button", { type: "button", class: "small", onclick: () => onCompare(run.id), "aria-label": `Compare run ${run.id} with the open run`, disabled: run.id === openId || openId === null }, "Compare"),
    h("div", { class: "run-line" }, `${run.mode} · ${run.status}${t} · ${run.replans} replan${run.replans === 1 ? "" : "s"}`),
  );
}

/** A summary in one line per fact. */
export function summaryList(s) {
  if (!s) return null;
  const end = s.reached_goal ? `reached the goal at ${num(s.time_to_goal_s, 1)} s` : `ended: ${s.end.replace(/_/g, " ")} at ${num(s.simulated_s, 1)} s`;
  return h(
    "ul",
    { class: "summary" },
    h("li", {}, `${end}${s.collision ? ", COLLISION" : ", no collision"}${s.off_road ? ", off road" : ""}`),
    h("li", {}, `${s.replans.length} replan${s.replans.length === 1 ? "" : "s"}; lowest scores: ${pairs(s.min_score)}`),
    h("li", {}, `deepest into the oncoming lane ${num(s.max_oncoming_intrusion_m, 2)} m, for ${num(s.time_in_oncoming_lane_s, 1)} s`),
    (s.agents || []).map((a) =>
      h("li", {}, `${a.kind} ${a.id}: closest ${num(a.min_clearance_m, 2)} m between the bodies${Number.isFinite(a.ego_speed_at_min_clearance_mps) ? ` at ${num(a.ego_speed_at_min_clearance_mps * 3.6, 0)} km/h` : ""}`),
    ),
    s.mpc_fallbacks ? h("li", {}, `${s.mpc_fallbacks} tracker fallbacks`) : null,
  );
}
