// The top-down view of the road. World frame: x across the road, y along it (the car
// drives towards +y). Drawn rotated a quarter turn so that the road runs left to right:
// screen x follows world y, screen y follows world x, which keeps the car's own lane (+x)
// on its right, at the bottom, and the oncoming lane at the top. Not mirrored.
//
// Drawn at the pixel width of its box (text keeps its size), with a metre scale, a time mark
// every second along the car's path, every replan marked where the car was, each agent's
// trail, and every body labelled with its kind and id.
//
// Candidates (alternative manoeuvres judged by predicted reasons): a replan record made under
// the `reasons` decision policy carries `decision.candidates: [{name, path: [[x_m, y_m], …],
// chosen: bool, …}]`; each is drawn as a thin path (layer `candidate-<replan>-<i>`), the
// chosen one marked and labelled. Records whose `decision` is null draw none.

import { svg, pathData } from "./chart.js";

const PAD = 8;
/** The least height of the road drawn, px (see `render`). */
const MIN_ROAD_PX = 150;
/** Room below the road for the metre scale, px. */
const SCALE_ROOM = 26;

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

/** A round length for the scale bar: about a tenth of the view, m. */
function scaleLength(span_m) {
  const raw = span_m / 8;
  const mag = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
}

export class RoadView {
  constructor(figure) {
    this.figure = figure;
    this.root = svg("svg", { class: "road", role: "img", "aria-label": "Top-down view of the road" });
    figure.append(this.root);
    this.last = null;
  }

  measure() {
    const w = Math.round(this.figure.clientWidth || 0);
    return w > 0 ? Math.max(w, 280) : 900;
  }

  /** Redraws at the box's current width (after a resize). */
  resize() {
    if (this.last && this.measure() !== this.width) this.render(...this.last);
  }

  /**
   * `scene`: the road and bodies (GET /dashboard/runs/{id}/scene); `runs`: [{key, label,
   * steps, replans}] (the first is the open run, a second the compared one); `cursorT`: the
   * time whose poses are drawn (null: the latest step).
   */
  render(scene, runs, cursorT) {
    this.last = [scene, runs, cursorT];
    const root = this.root;
    root.replaceChildren();
    if (!scene) return;
    const WIDTH = (this.width = this.measure());
    const r = scene.road;
    const half = r.lane_width_m * r.lanes_each_way;
    const x0 = r.centre_line_x_m - half - r.pavement_width_m;
    const x1 = r.centre_line_x_m + half + r.pavement_width_m;
    let y0 = Math.min(r.start_y_m, scene.goal.y_m - scene.goal.length_m);
    let y1 = Math.max(r.start_y_m + r.length_m, scene.goal.y_m + scene.goal.length_m);
    for (const run of runs) {
      for (const s of [run.steps[0], run.steps[run.steps.length - 1]]) {
        if (s) {
          y0 = Math.min(y0, s.ego.y_m - 2);
          y1 = Math.max(y1, s.ego.y_m + 5);
        }
      }
    }
    y0 -= 1;
    y1 += 1;
    let k = (WIDTH - 2 * PAD) / (y1 - y0);
    // A long road at the window's width would be a thin strip: keep the road at least
    // MIN_ROAD_PX tall and show a stretch of it that follows the open run's car.
    this.window = null;
    if ((x1 - x0) * k < MIN_ROAD_PX) {
      k = MIN_ROAD_PX / (x1 - x0);
      const span = (WIDTH - 2 * PAD) / k;
      const main = runs[0];
      const s = main ? stepAt(main.steps, cursorT) : null;
      const centre = s ? s.ego.y_m : y0 + span / 2;
      const from = Math.min(Math.max(centre - span * 0.35, y0), y1 - span);
      [y0, y1] = [from, from + span];
      this.window = [y0, y1];
    }
    this.root.dataset.window = this.window ? `${y0.toFixed(1)} ${y1.toFixed(1)}` : "";
    const roadH = (x1 - x0) * k;
    const height = Math.round(roadH + 2 * PAD + SCALE_ROOM);
    root.setAttribute("viewBox", `0 0 ${WIDTH} ${height}`);
    root.setAttribute("width", WIDTH);
    root.setAttribute("height", height);
    // World (x, y) to screen: see the module comment.
    const sx = (y) => PAD + (y - y0) * k;
    const sy = (x) => PAD + (x - x0) * k;
    const poly = (corners) => corners.map(([x, y]) => `${sx(y).toFixed(1)},${sy(x).toFixed(1)}`).join(" ");
    const band = (xa, xb, cls) =>
      svg("rect", { x: sx(y0), y: sy(xa), width: (y1 - y0) * k, height: (xb - xa) * k, class: cls, "data-ground": cls });

    root.append(svg("rect", { x: 0, y: 0, width: WIDTH, height, class: "road-bg" }));
    const road = svg("g", { class: "ground" });
    road.append(band(x0, x0 + r.pavement_width_m, "pavement"));
    road.append(band(x1 - r.pavement_width_m, x1, "pavement"));
    road.append(band(r.centre_line_x_m - half, r.centre_line_x_m, "lane oncoming"));
    road.append(band(r.centre_line_x_m, r.centre_line_x_m + half, "lane own"));
    for (let i = 1; i < r.lanes_each_way; i++) {
      for (const side of [-1, 1]) {
        const x = r.centre_line_x_m + side * i * r.lane_width_m;
        road.append(svg("line", { x1: sx(y0), x2: sx(y1), y1: sy(x), y2: sy(x), class: "lane-divider" }));
      }
    }
    road.append(svg("line", { x1: sx(y0), x2: sx(y1), y1: sy(r.centre_line_x_m), y2: sy(r.centre_line_x_m), class: "centre-line", "data-layer": "centre-line" }));
    // The stretch of interest, and the labels.
    for (const y of [r.start_y_m, r.start_y_m + r.length_m]) {
      road.append(svg("line", { x1: sx(y), x2: sx(y), y1: sy(x0), y2: sy(x1), class: "road-end" }));
    }
    road.append(svg("text", { x: sx(y0) + 6, y: sy(r.centre_line_x_m - half) + 15, class: "road-label" }, "oncoming lane"));
    road.append(svg("text", { x: sx(y0) + 6, y: sy(r.centre_line_x_m + half) - 6, class: "road-label" }, "own lane"));
    road.append(svg("text", { x: sx(y0) + 6, y: sy(x0) + 14, class: "road-label" }, "pavement"));
    road.append(svg("text", { x: sx(y0) + 6, y: sy(x1) - 5, class: "road-label" }, "pavement"));
    const g = scene.goal;
    road.append(svg("polygon", { points: poly(boxCorners(g.x_m, g.y_m, g.heading_rad, { width_m: g.width_m, length_m: g.length_m, centre_ahead_m: 0 })), class: "goal", "data-layer": "goal" }));
    road.append(svg("text", { x: sx(g.y_m), y: sy(g.x_m - g.width_m / 2) - 5, class: "road-label goal-label" }, "goal"));
    root.append(road);

    // The metre scale, under the road.
    const len = scaleLength(y1 - y0);
    const scale = svg("g", { class: "scale", "data-layer": "scale" });
    const bx = PAD;
    const by = PAD + roadH + 14;
    scale.append(svg("path", { d: `M${bx},${by - 5}V${by}H${(bx + len * k).toFixed(1)}V${by - 5}`, class: "scale-bar" }));
    scale.append(svg("text", { x: bx + len * k + 6, y: by + 4, class: "scale-label" }, `${len} m`));
    root.append(scale);

    // Points as [world y, world x], drawn as (screen x, screen y).
    const line = (points, cls, layer, title) => {
      const p = svg("path", { d: pathData(points, sx, sy), class: cls, "data-layer": layer });
      if (title) p.append(svg("title", {}, title));
      return p;
    };
    const at = (run) => stepAt(run.steps, cursorT);
    const upTo = (run) => {
      const s = at(run);
      return s ? run.steps.filter((x) => x.t_s <= s.t_s + 1e-9) : [];
    };

    // Plans first (wide, light), then what was followed on top (narrow, dark): where they
    // coincide both stay visible.
    const plans = svg("g", { class: "plans" });
    for (const run of runs) {
      const first = run.replans[0];
      if (first && first.old_path.length) {
        plans.append(line(first.old_path.map(([px, py]) => [py, px]), `planned initial ${run.key}`, `initial-path-${run.key}`, `${run.label}: the initial plan`));
      }
      for (const rp of run.replans) {
        ((rp.decision && rp.decision.candidates) || []).forEach((c, i) => {
          if (!c || !Array.isArray(c.path) || c.path.length === 0) return;
          c = { ...c, label: c.label || c.name };
          const cls = `candidate ${c.chosen ? "chosen" : ""} ${run.key}`;
          plans.append(line(c.path.map(([px, py]) => [py, px]), cls, `candidate-${run.key}-${rp.index}-${i}`, `${run.label}: replan ${rp.index}, candidate ${c.label || i + 1}${c.chosen ? " (chosen)" : ""}`));
          if (c.chosen && c.label) {
            const [ex, ey] = c.path[c.path.length - 1];
            plans.append(svg("text", { x: sx(ey), y: sy(ex) - 6, class: "road-label candidate-label", "text-anchor": "end" }, `chosen: ${c.label}`));
          }
        });
        if (rp.new_path.length) {
          plans.append(line(rp.new_path.map(([px, py]) => [py, px]), `planned replan ${run.key}`, `replan-path-${run.key}-${rp.index}`, `${run.label}: the path of replan ${rp.index} (${rp.t_s.toFixed(1)} s)`));
        }
      }
    }
    root.append(plans);

    const paths = svg("g", { class: "paths" });
    runs.forEach((run, ri) => {
      const trace = run.steps.map((s) => [s.ego.y_m, s.ego.x_m]);
      paths.append(line(trace, `trace ${run.key}`, `trace-${run.key}`, `${run.label}: the path followed`));
      const done = upTo(run).map((s) => [s.ego.y_m, s.ego.x_m]);
      paths.append(line(done, `trace-done ${run.key}`, `trace-done-${run.key}`, `${run.label}: the path followed up to the time shown`));
      // A mark every second along the car's path, labelled where there is room.
      const marks = svg("g", { class: `time-marks ${run.key}`, "data-layer": `time-marks-${run.key}` });
      let lastLabelX = -Infinity;
      for (const s of run.steps) {
        const whole = Math.round(s.t_s);
        if (Math.abs(s.t_s - whole) > 1e-6) continue;
        const mx = sx(s.ego.y_m);
        const my = sy(s.ego.x_m);
        marks.append(svg("circle", { cx: mx.toFixed(1), cy: my.toFixed(1), r: 2.5, class: `time-mark ${run.key}` }));
        if (mx - lastLabelX >= 28) {
          // The open run's labels below its path, a compared run's above.
          marks.append(svg("text", { x: mx, y: ri === 0 ? my + 15 : my - 8, class: `time-label ${run.key}` }, `${whole} s`));
          lastLabelX = mx;
        }
      }
      paths.append(marks);
      // Where each replan was made; replans made close together share one label.
      let lastLabel = null;
      for (const rp of run.replans) {
        const s = stepAt(run.steps, rp.t_s);
        if (!s) continue;
        const mx = sx(s.ego.y_m);
        const my = sy(s.ego.x_m);
        const d = 6;
        const m = svg("path", { d: `M${mx},${my - d}L${mx + d},${my}L${mx},${my + d}L${mx - d},${my}Z`, class: `replan-mark ${run.key}`, "data-layer": `replan-mark-${run.key}-${rp.index}` });
        m.append(svg("title", {}, `${run.label}: replan ${rp.index} at ${rp.t_s.toFixed(1)} s (${rp.stakeholder})`));
        paths.append(m);
        if (lastLabel && Math.hypot(mx - lastLabel.x, my - lastLabel.y) < 70) {
          lastLabel.indices.push(rp.index);
          lastLabel.node.textContent = `replans ${lastLabel.indices.join(", ")}`;
        } else {
          const node = svg("text", { x: mx + 8, y: my - 8, class: `replan-label ${run.key}` }, `replan ${rp.index}`);
          lastLabel = { x: mx, y: my, indices: [rp.index], node };
          paths.append(node);
        }
      }
    });
    root.append(paths);

    // Agents' trails up to the time shown (the open run's agents).
    const main = runs[0];
    const trails = svg("g", { class: "trails" });
    const shown = main ? upTo(main) : [];
    (scene.agents || []).forEach((meta, j) => {
      const pts = shown.map((s) => (s.agents && s.agents[j] ? [s.agents[j].y_m, s.agents[j].x_m] : [null, null])).filter(([a]) => a !== null);
      // A body that has not moved (a parked car, an obstacle) leaves no trail.
      const moved = pts.some(([py, px]) => Math.hypot(py - pts[0][0], px - pts[0][1]) > 0.05);
      if (pts.length < 2 || !moved) return;
      trails.append(line(pts, `trail ${meta.kind}`, `trail-${meta.id}`, `${meta.kind} ${meta.id}: where it went`));
    });
    root.append(trails);

    // Bodies at the time shown.
    const bodies = svg("g", { class: "bodies" });
    runs.forEach((run, i) => {
      const s = at(run);
      if (!s) return;
      if (i === 0) {
        // Every agent, in the scenario's order (the steps follow the scene's list).
        (s.agents || []).forEach((a, j) => {
          const meta = scene.agents[j];
          if (!meta) return;
          const vulnerable = meta.kind === "cyclist" || meta.kind === "pedestrian";
          const layer = j === 0 && vulnerable ? "vru" : `agent-${meta.id}`;
          const heading = Number.isFinite(a.heading_rad) ? a.heading_rad : Math.PI / 2;
          const corners = boxCorners(a.x_m, a.y_m, heading, meta.body);
          const body = svg("polygon", { points: poly(corners), class: `agent ${meta.kind}${vulnerable ? " vru" : ""}`, "data-layer": layer, "data-agent": meta.id });
          body.append(svg("title", {}, `${meta.kind} ${meta.id} at ${s.t_s.toFixed(1)} s, ${a.speed_mps.toFixed(2)} m/s`));
          bodies.append(body);
          // Its kind and id beside it (above it when it is in the lower half of the road).
          const top = Math.min(...corners.map(([x]) => sy(x)));
          const bottom = Math.max(...corners.map(([x]) => sy(x)));
          const cx = corners.reduce((acc, [, y]) => acc + sx(y), 0) / 4;
          const above = bottom > PAD + roadH / 2;
          bodies.append(svg("text", { x: cx, y: above ? top - 5 : bottom + 14, class: `agent-label ${meta.kind}`, "data-agent-label": meta.id }, `${meta.kind} ${meta.id}`));
        });
      }
      const ego = svg("polygon", { points: poly(boxCorners(s.ego.x_m, s.ego.y_m, s.ego.heading_rad, scene.ego)), class: `ego ${run.key}`, "data-layer": `ego-${run.key}`, "data-t": s.t_s.toFixed(1) });
      ego.append(svg("title", {}, `${run.label}: the car at ${s.t_s.toFixed(1)} s, ${s.ego.speed_mps.toFixed(2)} m/s`));
      bodies.append(ego);
    });
    root.append(bodies);
  }
}
