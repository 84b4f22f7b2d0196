// The scene player: the road from above as the run's scene describes it (world-coordinate
// polygons for surfaces, polylines for markings: GET /dashboard/runs/{id}/scene), and at the
// time shown every body as a box with its heading and velocity, the plan in force, each
// agent's predicted path, the trails, the goal and, when a decision is selected, that
// candidate's path. Nothing assumes a straight road: the view fits the scene's bounds.
//
// The view is a scale (px per metre), a centre in the world and a rotation: a road much
// longer than wide is turned so that it runs left to right (a quarter turn clockwise, never
// mirrored). Wheel zooms about the pointer, a drag pans, and with the focus: arrows pan,
// + and − zoom, 0 fits, f follows the car. Following keeps the car in view at the time shown.
// Drawn in screen coordinates at the box's pixel size, so text and lines keep their size.

import { svg } from "./chart.js";

/** The height of the scene's drawing, px. */
export const SCENE_HEIGHT = 340;
const PAD = 10;
/** Least share of the height the road's width takes in the default view (else follow). */
const ROAD_SHARE = 0.45;
/** Zoom limits, relative to the default view. */
const ZOOM_MIN = 0.25;
const ZOOM_MAX = 12;

/** The step nearest to `t_s` (steps sorted by time), or null. */
export function stepAt(steps, t_s) {
  if (steps.length === 0) return null;
  if (t_s === null || t_s === undefined) return steps[steps.length - 1];
  let lo = 0;
  let hi = steps.length - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (steps[mid].t_s < t_s) lo = mid + 1;
    else hi = mid;
  }
  if (lo > 0 && Math.abs(steps[lo - 1].t_s - t_s) <= Math.abs(steps[lo].t_s - t_s)) lo -= 1;
  return steps[lo];
}

/** The index of the last step at or before `t_s` (-1: none). */
function indexAt(steps, t_s) {
  let lo = 0;
  let hi = steps.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (steps[mid].t_s <= t_s + 1e-9) lo = mid + 1;
    else hi = mid;
  }
  return lo - 1;
}

/**
 * The plan in force at step `s` of `run`: the points of its path (`reference.plan`, given at
 * the step where the path changed) and the path's index. Runs recorded before the records
 * carried plans fall back to the replans' paths.
 */
export function planAt(run, s) {
  if (!s) return null;
  const i = run.steps.indexOf(s);
  for (let j = i; j >= 0; j--) {
    const p = run.steps[j].plan;
    if (p) return { index: run.steps[j].path, points: p };
  }
  const rp = [...run.replans].reverse().find((r) => r.t_s <= s.t_s + 1e-9 && r.new_path.length);
  if (rp) return { index: s.path, points: rp.new_path };
  const first = run.replans[0];
  return first && first.old_path.length ? { index: 0, points: first.old_path } : null;
}

/**
 * Where the car predicts agent `meta` (a scene agent) from `state` (a step's agent) at
 * `t_s`, over its prediction horizon: points `[x, y]` from now on, as the planner assumes
 * (constant velocity from the state seen; a route as scripted).
 */
export function predictedPath(meta, state, t_s) {
  const p = meta.prediction;
  if (!p || !(p.horizon_s > 0)) return [];
  const t1 = t_s + p.horizon_s;
  if (p.model === "route" && p.route && p.route.length) {
    // From where it is drawn (on its route), along the route's knots to the horizon.
    const pts = [[state.x_m, state.y_m]];
    for (const k of p.route) if (k.t_s > t_s && k.t_s < t1) pts.push([k.x_m, k.y_m]);
    pts.push(routeAt(p.route, t1));
    return pts;
  }
  const d = state.speed_mps * p.horizon_s;
  return [
    [state.x_m, state.y_m],
    [state.x_m + d * Math.cos(state.heading_rad), state.y_m + d * Math.sin(state.heading_rad)],
  ];
}

/** A route's position at `t` (standing before its first and after its last knot). */
function routeAt(route, t) {
  if (t <= route[0].t_s) return [route[0].x_m, route[0].y_m];
  for (let i = 1; i < route.length; i++) {
    const a = route[i - 1];
    const b = route[i];
    if (t <= b.t_s) {
      const f = (t - a.t_s) / (b.t_s - a.t_s);
      return [a.x_m + (b.x_m - a.x_m) * f, a.y_m + (b.y_m - a.y_m) * f];
    }
  }
  const last = route[route.length - 1];
  return [last.x_m, last.y_m];
}

/** World corners of a box of `body` (width, length, centre ahead of the reference point). */
function boxCorners(x, y, heading, body) {
  const c = Math.cos(heading);
  const s = Math.sin(heading);
  const cx = x + c * body.centre_ahead_m;
  const cy = y + s * body.centre_ahead_m;
  const hl = body.length_m / 2;
  const hw = body.width_m / 2;
  return [
    [hl, hw],
    [-hl, hw],
    [-hl, -hw],
    [hl, -hw],
  ].map(([a, b]) => [cx + c * a - s * b, cy + s * a + c * b]);
}

/** A round length: 1, 2 or 5 times a power of ten, at least `raw`. */
export function roundUp(raw) {
  const mag = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw - 1e-12) || raw;
}

/** Every point of a scene's road, goal and the runs' cars: what the default view covers. */
function sceneBounds(scene, runs) {
  const b = { ...scene.road.bounds };
  const add = (x, y) => {
    b.min_x_m = Math.min(b.min_x_m, x);
    b.max_x_m = Math.max(b.max_x_m, x);
    b.min_y_m = Math.min(b.min_y_m, y);
    b.max_y_m = Math.max(b.max_y_m, y);
  };
  const g = scene.goal;
  add(g.x_m - g.length_m, g.y_m - g.length_m);
  add(g.x_m + g.length_m, g.y_m + g.length_m);
  for (const run of runs) for (const s of [run.steps[0], run.steps[run.steps.length - 1]]) if (s) add(s.ego.x_m, s.ego.y_m);
  return b;
}

export class RoadView {
  /**
   * `figure`: the element to draw in; `opts.onView(view)`: the user zoomed, panned or
   * toggled following (the page keeps it in its address); `opts.label`: the accessible name.
   */
  constructor(figure, opts = {}) {
    this.figure = figure;
    this.opts = opts;
    this.root = svg("svg", {
      class: "road",
      role: "img",
      tabindex: 0,
      "aria-label": `${opts.label || "The scene from above"}: wheel or + and − zoom, drag or the arrow keys pan, 0 fits, f follows the car`,
    });
    figure.append(this.root);
    this.last = null;
    /** `zoom` relative to the default view; `centre` [x, y] when not following. */
    this.view = { zoom: 1, centre: null, follow: null };
    this.drag = null;
    this.frames = 0;
    // The figure's width, read once per change of its size (not at every frame, which would
    // lay the page out again at each one).
    this.measured = null;
    new ResizeObserver(() => {
      this.measured = null;
      this.resize();
    }).observe(figure);
    this.root.addEventListener("wheel", (ev) => this.wheel(ev), { passive: false });
    this.root.addEventListener("pointerdown", (ev) => this.pointerDown(ev));
    this.root.addEventListener("pointermove", (ev) => this.pointerMove(ev));
    this.root.addEventListener("pointerup", () => (this.drag = null));
    this.root.addEventListener("keydown", (ev) => this.key(ev));
  }

  measure() {
    if (this.measured === null) {
      const w = Math.round(this.figure.clientWidth || 0);
      // Not cached while the figure is not laid out (hidden): it is read again once shown.
      if (w <= 0) return 600;
      this.measured = Math.max(w, 280);
    }
    return this.measured;
  }

  resize() {
    if (this.last && this.measure() !== this.width) this.redraw();
  }

  redraw() {
    if (this.last) this.render(this.last);
  }

  /** Sets the view (from the address): `{zoom, centre, follow}`. */
  setView(v) {
    this.view = { ...this.view, ...v };
    this.redraw();
  }

  changed() {
    this.redraw();
    this.opts.onView?.(this.view);
  }

  /** The fitted frame: rotation, default scale, and the centre of the bounds. */
  frame(scene, runs, W, H) {
    const b = sceneBounds(scene, runs);
    const spanX = b.max_x_m - b.min_x_m;
    const spanY = b.max_y_m - b.min_y_m;
    // Long along y in a wide box: turn a quarter clockwise (world +y to the right).
    const turned = spanY > spanX * 1.5 && W > H;
    const [along, across] = turned ? [spanY, spanX] : [spanX, spanY];
    const fit = Math.min((W - 2 * PAD) / along, (H - 2 * PAD) / across);
    const roadK = (ROAD_SHARE * (H - 2 * PAD)) / across;
    const k = Math.max(fit, Math.min(roadK, (H - 2 * PAD) / across));
    return { turned, k, whole: k <= fit * 1.0001, centre: [(b.min_x_m + b.max_x_m) / 2, (b.min_y_m + b.max_y_m) / 2] };
  }

  /** World to screen and back for the view in force. */
  transform(f, k, centre, W, H) {
    const [cx, cy] = centre;
    if (f.turned) {
      return {
        sx: (x, y) => W / 2 + (y - cy) * k,
        sy: (x, y) => H / 2 + (x - cx) * k,
        world: (px, py) => [cx + (py - H / 2) / k, cy + (px - W / 2) / k],
      };
    }
    return {
      sx: (x, y) => W / 2 + (x - cx) * k,
      sy: (x, y) => H / 2 - (y - cy) * k,
      world: (px, py) => [cx + (px - W / 2) / k, cy - (py - H / 2) / k],
    };
  }

  wheel(ev) {
    if (!this.last) return;
    ev.preventDefault();
    const factor = ev.deltaY > 0 ? 0.8 : 1.25;
    this.zoomAt(factor, this.clientToWorld(ev.clientX, ev.clientY));
  }

  clientToWorld(clientX, clientY) {
    const r = this.root.getBoundingClientRect();
    if (!this.tf || !(r.width > 0)) return null;
    return this.tf.world(((clientX - r.left) * this.width) / r.width, ((clientY - r.top) * this.height) / r.height);
  }

  /** Zooms by `factor` keeping the world point `at` (default: the centre) where it is. */
  zoomAt(factor, at) {
    const v = this.view;
    const zoom = Math.min(Math.max(v.zoom * factor, ZOOM_MIN), ZOOM_MAX);
    const f = zoom / v.zoom;
    const c = this.centreNow;
    if (at && c && !v.follow) v.centre = [at[0] + (c[0] - at[0]) / f, at[1] + (c[1] - at[1]) / f];
    v.zoom = zoom;
    this.changed();
  }

  pan(dxPx, dyPx) {
    const c = this.centreNow;
    if (!c || !this.tf) return;
    const k = this.scale;
    const [a, b] = this.turnedNow ? [dyPx / k, dxPx / k] : [dxPx / k, -dyPx / k];
    this.view.centre = [c[0] - a, c[1] - b];
    this.view.follow = false;
    this.changed();
  }

  pointerDown(ev) {
    if (ev.button !== 0) return;
    this.drag = { x: ev.clientX, y: ev.clientY };
    this.root.setPointerCapture?.(ev.pointerId);
  }

  pointerMove(ev) {
    if (!this.drag) return;
    const r = this.root.getBoundingClientRect();
    const s = r.width > 0 ? this.width / r.width : 1;
    const dx = (ev.clientX - this.drag.x) * s;
    const dy = (ev.clientY - this.drag.y) * s;
    if (Math.abs(dx) + Math.abs(dy) < 2) return;
    this.drag = { x: ev.clientX, y: ev.clientY };
    this.pan(dx, dy);
  }

  key(ev) {
    const step = 40;
    const moves = { ArrowLeft: [step, 0], ArrowRight: [-step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] };
    if (moves[ev.key]) this.pan(...moves[ev.key]);
    else if (ev.key === "+" || ev.key === "=") this.zoomAt(1.25, null);
    else if (ev.key === "-" || ev.key === "_") this.zoomAt(0.8, null);
    else if (ev.key === "0") this.fit();
    else if (ev.key === "f") this.setFollow(!this.followNow);
    else return;
    ev.preventDefault();
  }

  /** The default view: fitted, following the car when the road does not fit whole. */
  fit() {
    this.view = { zoom: 1, centre: null, follow: null };
    this.changed();
  }

  setFollow(on) {
    this.view.follow = on;
    if (on) this.view.centre = null;
    this.changed();
  }

  /**
   * Draws `d`: `scene` (a run's scene), `runs` [{key, label, colour, steps, replans}] (the
   * first is the scene's own run; the others' cars and paths are drawn over it),
   * `cursorT` (null: the latest step), `candidates` {replan, selected} (the decision shown).
   */
  render(d) {
    this.last = d;
    const { scene, runs, cursorT } = d;
    const root = this.root;
    root.replaceChildren();
    if (!scene) return;
    this.frames += 1;
    root.dataset.frames = String(this.frames);
    const W = (this.width = this.measure());
    const H = (this.height = d.height || SCENE_HEIGHT);
    root.setAttribute("viewBox", `0 0 ${W} ${H}`);
    root.setAttribute("width", W);
    root.setAttribute("height", H);
    const main = runs[0];
    const s0 = main ? stepAt(main.steps, cursorT) : null;
    const f = this.frame(scene, runs, W, H);
    const follow = this.view.follow ?? !f.whole;
    const k = f.k * this.view.zoom;
    let centre = this.view.centre || f.centre;
    if (follow && s0) {
      // The car a third of the way in, looking ahead along its heading.
      const ahead = ((f.turned ? W : H) * 0.17) / k;
      centre = [s0.ego.x_m + ahead * Math.cos(s0.ego.heading_rad), s0.ego.y_m + ahead * Math.sin(s0.ego.heading_rad)];
    }
    this.centreNow = centre;
    this.scale = k;
    this.turnedNow = f.turned;
    this.followNow = follow;
    const tf = (this.tf = this.transform(f, k, centre, W, H));
    root.dataset.follow = String(follow);
    root.dataset.scale = k.toFixed(3);
    root.dataset.centre = `${centre[0].toFixed(2)} ${centre[1].toFixed(2)}`;
    root.dataset.t = s0 ? s0.t_s.toFixed(1) : "";
    // What moves with the time shown is drawn at every frame; the rest (the ground, the
    // whole paths, the decision's candidates) only when the view's scale or the data change,
    // and is moved by a translation while the view follows the car.
    const dec = d.candidates;
    const decKey = dec && dec.replan ? `${dec.replan.index}:${dec.selected}` : "";
    const key = [scene.run, W, H, k.toFixed(6), f.turned, follow ? "follow" : centre.join(), decKey, ...runs.map((r) => `${r.key}:${r.steps.length}:${r.replans.length}`)].join("|");
    if (key !== this.staticKey) {
      this.staticKey = key;
      this.anchor = follow ? f.centre : centre;
      const tf0 = this.transform(f, k, this.anchor, W, H);
      this.staticLayer = this.drawStatic(scene, runs, tf0, k, W, H, dec, main);
    }
    const tf0 = this.transform(f, k, this.anchor, W, H);
    const dx = tf.sx(0, 0) - tf0.sx(0, 0);
    const dy = tf.sy(0, 0) - tf0.sy(0, 0);
    this.staticLayer.g.setAttribute("transform", `translate(${dx.toFixed(1)},${dy.toFixed(1)})`);
    const labels = new Labels(W, H, this.staticLayer.boxes.map((bx) => ({ ...bx, x: bx.x + dx, y: bx.y + dy })));
    const { poly, line } = drawing(tf);

    root.append(svg("rect", { x: 0, y: 0, width: W, height: H, class: "road-bg" }));
    const clipId = `${this.figure.id || "scene"}-clip`;
    const defs = svg("defs");
    const clip = svg("clipPath", { id: clipId });
    clip.append(svg("rect", { x: 0, y: 0, width: W, height: H }));
    defs.append(clip);
    root.append(defs);
    const world = svg("g", { "clip-path": `url(#${clipId})` });
    root.append(world);
    world.append(this.staticLayer.g);

    // Each run's plan in force at the time shown, and its path up to then.
    const plans = svg("g", { class: "plans" });
    runs.forEach((run, ri) => {
      const s = stepAt(run.steps, cursorT);
      const plan = planAt(run, s);
      if (plan && plan.points.length > 1) {
        const el = line(plan.points, { class: `plan ${run.key}`, "data-layer": `plan-${run.key}`, "data-path": plan.index }, `${run.label}: the plan in force at ${s.t_s.toFixed(1)} s (path ${plan.index})`);
        el.style.stroke = ri === 0 ? "" : run.colour;
        plans.append(el);
      }
      const upto = s ? indexAt(run.steps, s.t_s) : -1;
      const done = line(
        run.steps.slice(0, upto + 1).map((x) => [x.ego.x_m, x.ego.y_m]),
        { class: `trace-done ${run.key}`, "data-layer": `trace-done-${run.key}` },
        `${run.label}: up to the time shown`,
      );
      if (run.key !== "main") done.style.stroke = run.colour;
      plans.append(done);
    });
    world.append(plans);

    // Agents (of the scene's own run): trails, predicted paths, boxes with heading and speed.
    const agents = svg("g", { class: "agents" });
    const bodies = svg("g", { class: "bodies" });
    if (main && s0) {
      const upto = indexAt(main.steps, s0.t_s);
      (scene.agents || []).forEach((meta, j) => {
        const a = s0.agents && s0.agents[j];
        if (!a) return;
        const trail = [];
        for (let i = Math.max(0, upto - 600); i <= upto; i++) {
          const st = main.steps[i].agents && main.steps[i].agents[j];
          if (st) trail.push([st.x_m, st.y_m]);
        }
        const moved = trail.some(([x, y]) => Math.hypot(x - trail[0][0], y - trail[0][1]) > 0.05);
        if (trail.length > 1 && moved) agents.append(line(trail, { class: `trail ${meta.kind}`, "data-layer": `trail-${meta.id}` }, `${meta.kind} ${meta.id}: where it went`));
        const pred = predictedPath(meta, a, s0.t_s);
        if (pred.length > 1 && Math.hypot(pred[pred.length - 1][0] - pred[0][0], pred[pred.length - 1][1] - pred[0][1]) > 0.05) {
          const p = line(pred, { class: `predicted ${meta.kind}`, "data-layer": `predicted-${meta.id}`, "data-points": pred.map(([x, y]) => `${x.toFixed(3)},${y.toFixed(3)}`).join(" ") }, `${meta.kind} ${meta.id}: where the car predicts it over ${meta.prediction.horizon_s} s (${meta.prediction.model.replace(/_/g, " ")})`);
          agents.append(p);
          const [ex, ey] = pred[pred.length - 1];
          agents.append(svg("circle", { cx: tf.sx(ex, ey).toFixed(1), cy: tf.sy(ex, ey).toFixed(1), r: 2.5, class: `predicted-end ${meta.kind}` }));
        }
        const vulnerable = meta.kind === "cyclist" || meta.kind === "pedestrian";
        const heading = Number.isFinite(a.heading_rad) ? a.heading_rad : Math.PI / 2;
        const corners = boxCorners(a.x_m, a.y_m, heading, meta.body);
        const box = poly(corners, { class: `agent ${meta.kind}${vulnerable ? " vru" : ""}`, "data-layer": j === 0 && vulnerable ? "vru" : `agent-${meta.id}`, "data-agent": meta.id });
        box.append(svg("title", {}, `${meta.kind} ${meta.id} at ${s0.t_s.toFixed(1)} s, ${a.speed_mps.toFixed(2)} m/s`));
        bodies.append(box);
        arrows(bodies, tf, a.x_m, a.y_m, heading, meta.body, a.speed_mps, `velocity ${meta.kind}`, `velocity-${meta.id}`);
        const c = centroid(corners);
        labels.add(tf.sx(...c), tf.sy(...c) - 14, `${meta.kind} ${meta.id}`, "agent-label", true, { "data-agent-label": meta.id });
      });
    }
    world.append(agents);
    runs.forEach((run, ri) => {
      const s = stepAt(run.steps, cursorT);
      if (!s) return;
      const corners = boxCorners(s.ego.x_m, s.ego.y_m, s.ego.heading_rad, scene.ego);
      const ego = poly(corners, { class: `ego ${run.key}`, "data-layer": `ego-${run.key}`, "data-t": s.t_s.toFixed(1) });
      if (ri > 0) ego.style.stroke = run.colour;
      ego.append(svg("title", {}, `${run.label}: the car at ${s.t_s.toFixed(1)} s, ${s.ego.speed_mps.toFixed(2)} m/s`));
      bodies.append(ego);
      arrows(bodies, tf, s.ego.x_m, s.ego.y_m, s.ego.heading_rad, scene.ego, s.ego.speed_mps, `velocity ego ${run.key}`, `velocity-ego-${run.key}`);
      if (runs.length > 1) {
        const c = centroid(corners);
        labels.add(tf.sx(...c), tf.sy(...c) + 20, run.short || run.label, `ego-label ${run.key}`, true);
      }
    });
    world.append(bodies);
    world.append(labels.layer);

    // Axes in metres (which world axis runs along each edge), and a scale bar.
    this.axes(root, f, tf, W, H, k);
  }

  /** What does not move with the time shown, drawn with `tf` (see `render`). */
  drawStatic(scene, runs, tf, k, W, H, dec, main) {
    const g = svg("g", { class: "static" });
    // Unbounded: the view moves over these.
    const labels = new Labels(Infinity, Infinity);
    const { poly, line } = drawing(tf);
    // The ground: surfaces, then markings, then the goal.
    const egoHeading = main && main.steps.length ? main.steps[0].ego.heading_rad : Math.PI / 2;
    const ground = svg("g", { class: "ground" });
    for (const sf of scene.road.surfaces) {
      let cls = sf.kind;
      if (sf.kind === "lane" && sf.direction_rad !== null) cls += Math.cos(sf.direction_rad - egoHeading) >= 0 ? " own" : " oncoming";
      ground.append(poly(sf.polygon, { class: cls, "data-ground": sf.kind, "data-lane": sf.lane ?? "" }));
    }
    for (const m of scene.road.markings) {
      ground.append(line(m.line, { class: `marking ${m.kind.replace(/_/g, "-")} ${m.style}`, "data-layer": m.kind === "centre_line" ? "centre-line" : `marking-${m.kind}` }));
    }
    const gl = scene.goal;
    ground.append(poly(boxCorners(gl.x_m, gl.y_m, gl.heading_rad, { width_m: gl.width_m, length_m: gl.length_m, centre_ahead_m: 0 }), { class: "goal", "data-layer": "goal" }));
    labels.add(tf.sx(gl.x_m, gl.y_m), tf.sy(gl.x_m, gl.y_m), "goal", "goal-label", true);
    g.append(ground);

    // The decision shown: that replan's candidates (thin), the selected one labelled.
    const cands = svg("g", { class: "candidates" });
    if (dec && dec.replan && dec.replan.decision) {
      dec.replan.decision.candidates.forEach((c, i) => {
        if (!c.path || c.path.length < 2) return;
        const selected = c.name === dec.selected;
        cands.append(line(c.path, { class: `candidate${selected ? " selected" : ""}${c.chosen ? " chosen" : ""}`, "data-layer": `candidate-${dec.replan.index}-${i}`, "data-candidate": c.name }, `replan ${dec.replan.index}: ${c.name}${c.chosen ? " (chosen)" : ""}`));
        if (selected) {
          const [ex, ey] = c.path[Math.min(c.path.length - 1, Math.round(c.path.length * 0.75))];
          labels.add(tf.sx(ex, ey), tf.sy(ex, ey), `${c.chosen ? "chosen: " : ""}${c.name}`, "candidate-label", true, { "data-candidate-label": c.name });
        }
      });
    }
    g.append(cands);

    // The cars' whole paths, thin, with a mark every second (every 5 or 10 when far out).
    const paths = svg("g", { class: "paths" });
    for (const run of runs) {
      const a = line(run.steps.map((x) => [x.ego.x_m, x.ego.y_m]), { class: `trace ${run.key}`, "data-layer": `trace-${run.key}` }, `${run.label}: the path followed`);
      if (run.key !== "main") a.style.stroke = run.colour;
      paths.append(a);
      const every = k >= 6 ? 1 : k >= 2 ? 5 : 10;
      for (const x of run.steps) {
        const whole = Math.round(x.t_s);
        if (Math.abs(x.t_s - whole) > 1e-6 || whole % every !== 0) continue;
        const px = tf.sx(x.ego.x_m, x.ego.y_m);
        const py = tf.sy(x.ego.x_m, x.ego.y_m);
        const dot = svg("circle", { cx: px.toFixed(1), cy: py.toFixed(1), r: 2.2, class: `time-mark ${run.key}` });
        if (run.key !== "main") dot.style.fill = run.colour;
        paths.append(dot);
        if (run === main) labels.add(px, py + 12, `${whole} s`, "time-label", false);
      }
    }
    g.append(paths);
    g.append(labels.layer);
    return { g, boxes: labels.boxes };
  }

  axes(root, f, tf, W, H, k) {
    const g = svg("g", { class: "axes", "data-layer": "axes" });
    const step = roundUp(70 / k);
    const [x0, y0] = tf.world(0, H);
    const [x1, y1] = tf.world(W, 0);
    // Along the bottom edge: world y when turned, else world x; along the left edge the other.
    const horiz = f.turned ? [Math.min(y0, y1), Math.max(y0, y1), "y (m)"] : [Math.min(x0, x1), Math.max(x0, x1), "x (m)"];
    const vert = f.turned ? [Math.min(x0, x1), Math.max(x0, x1), "x (m)"] : [Math.min(y0, y1), Math.max(y0, y1), "y (m)"];
    const at = (v, axis) => {
      // Screen position of world coordinate v along an edge.
      if (axis === "h") return f.turned ? tf.sx(0, v) : tf.sx(v, 0);
      return f.turned ? tf.sy(v, 0) : tf.sy(0, v);
    };
    g.append(svg("rect", { x: 0, y: H - 17, width: W, height: 17, class: "axis-band" }));
    for (let v = Math.ceil(horiz[0] / step) * step; v <= horiz[1]; v += step) {
      const px = at(v, "h");
      if (px < 30 || px > W - 60) continue;
      g.append(svg("line", { x1: px, x2: px, y1: H - 17, y2: H - 12, class: "axis-tick" }));
      g.append(svg("text", { x: px, y: H - 3, class: "axis-tick-label", "text-anchor": "middle" }, fmt(v)));
    }
    g.append(svg("text", { x: W - 4, y: H - 3, class: "axis-name", "text-anchor": "end" }, horiz[2]));
    g.append(svg("rect", { x: 0, y: 0, width: 30, height: H - 17, class: "axis-band" }));
    for (let v = Math.ceil(vert[0] / step) * step; v <= vert[1]; v += step) {
      const py = at(v, "v");
      if (py < 22 || py > H - 24) continue;
      g.append(svg("line", { x1: 25, x2: 30, y1: py, y2: py, class: "axis-tick" }));
      g.append(svg("text", { x: 23, y: py + 4, class: "axis-tick-label", "text-anchor": "end" }, fmt(v)));
    }
    g.append(svg("text", { x: 3, y: 13, class: "axis-name" }, vert[2]));
    // The scale bar, bottom left above the axis.
    const len = roundUp(W / 8 / k);
    const bx = 40;
    const by = H - 24;
    g.append(svg("rect", { x: bx - 4, y: by - 14, width: len * k + 44, height: 18, class: "scale-bg" }));
    g.append(svg("path", { d: `M${bx},${by - 5}V${by}H${(bx + len * k).toFixed(1)}V${by - 5}`, class: "scale-bar", "data-layer": "scale" }));
    g.append(svg("text", { x: bx + len * k + 5, y: by, class: "scale-label" }, `${len} m`));
    root.append(g);
  }
}

/** Polygons and polylines of world points, drawn with `tf`. */
function drawing(tf) {
  const pt = ([x, y]) => `${tf.sx(x, y).toFixed(1)},${tf.sy(x, y).toFixed(1)}`;
  return {
    poly: (points, attrs) => svg("polygon", { points: points.map(pt).join(" "), ...attrs }),
    line: (points, attrs, title) => {
      const p = svg("path", { d: worldPath(points, tf), ...attrs });
      if (title) p.append(svg("title", {}, title));
      return p;
    },
  };
}

/** `d` of a polyline through world points. */
function worldPath(points, tf) {
  let d = "";
  for (let i = 0; i < points.length; i++) {
    const [x, y] = points[i];
    d += `${i ? "L" : "M"}${tf.sx(x, y).toFixed(1)},${tf.sy(x, y).toFixed(1)}`;
  }
  return d;
}

function fmt(v) {
  return String(Math.round(v * 100) / 100);
}

function centroid(corners) {
  return [corners.reduce((a, [x]) => a + x, 0) / corners.length, corners.reduce((a, [, y]) => a + y, 0) / corners.length];
}

/** A heading mark on a body's front and a velocity arrow (the distance covered in 1 s). */
function arrows(parent, tf, x, y, heading, body, speed, cls, layer) {
  const c = Math.cos(heading);
  const s = Math.sin(heading);
  const front = body.centre_ahead_m + body.length_m / 2;
  const fx = x + c * front;
  const fy = y + s * front;
  if (!(speed > 0.05)) return;
  const ex = fx + c * speed;
  const ey = fy + s * speed;
  const [ax, ay, bx, by] = [tf.sx(fx, fy), tf.sy(fx, fy), tf.sx(ex, ey), tf.sy(ex, ey)];
  const len = Math.hypot(bx - ax, by - ay);
  if (len < 3) return;
  const ux = (bx - ax) / len;
  const uy = (by - ay) / len;
  const head = Math.min(6, len / 2);
  const d = `M${ax.toFixed(1)},${ay.toFixed(1)}L${bx.toFixed(1)},${by.toFixed(1)}M${(bx - ux * head - uy * head * 0.6).toFixed(1)},${(by - uy * head + ux * head * 0.6).toFixed(1)}L${bx.toFixed(1)},${by.toFixed(1)}L${(bx - ux * head + uy * head * 0.6).toFixed(1)},${(by - uy * head - ux * head * 0.6).toFixed(1)}`;
  const p = svg("path", { d, class: cls, "data-layer": layer });
  p.append(svg("title", {}, `${speed.toFixed(2)} m/s: the arrow is the distance covered in 1 s`));
  parent.append(p);
}

/**
 * Labels placed without overlapping each other: each on a light backing rectangle (no
 * halo, which exports badly), moved up or down when its place is taken, dropped when
 * there is none (a label that must show is tried further out).
 */
class Labels {
  /** `taken`: boxes already used (another layer's labels); `W`, `H` Infinity: unbounded. */
  constructor(W, H, taken = []) {
    this.W = W;
    this.H = H;
    this.taken = taken;
    this.boxes = [];
    this.layer = svg("g", { class: "labels" });
  }

  add(x, y, text, cls, must, attrs = {}) {
    const w = text.length * 6.6 + 6;
    const h = 15;
    const tries = must ? [0, -16, 16, -32, 32, -48, 48] : [0, 16];
    for (const dy of tries) {
      const box = { x: x - w / 2, y: y + dy - 11, w, h };
      if (Number.isFinite(this.W) && (box.x < 0 || box.x + w > this.W || box.y < 0 || box.y + h > this.H - 18)) continue;
      const hit = (b) => b.x < box.x + box.w && box.x < b.x + b.w && b.y < box.y + box.h && box.y < b.y + b.h;
      if (this.boxes.some(hit) || this.taken.some(hit)) continue;
      this.boxes.push(box);
      this.layer.append(svg("rect", { x: box.x.toFixed(1), y: box.y.toFixed(1), width: w.toFixed(1), height: h, rx: 2, class: "label-bg" }));
      this.layer.append(svg("text", { x: x.toFixed(1), y: (y + dy).toFixed(1), class: `scene-label ${cls}`, "text-anchor": "middle", ...attrs }, text));
      return true;
    }
    return false;
  }
}
