// The top-down view of the road. World frame: x across the road, y along it (the car
// drives towards +y). Drawn rotated a quarter turn so that the road runs left to right:
// screen x follows world y, screen y follows world x, which keeps the car's own lane (+x)
// on its right, at the bottom, and the oncoming lane at the top. Not mirrored.

import { svg, pathData } from "./chart.js";

const WIDTH = 900;
const PAD = 6;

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

export class RoadView {
  constructor(figure) {
    this.figure = figure;
    this.root = svg("svg", { class: "road", role: "img", "aria-label": "Top-down view of the road" });
    figure.append(this.root);
  }

  /**
   * `scene`: the road and bodies (GET /dashboard/runs/{id}/scene); `runs`: [{key, label,
   * steps, replans}] (the first is the open run, a second the compared one); `cursorT`: the
   * time whose poses are drawn (null: the latest step).
   */
  render(scene, runs, cursorT) {
    const root = this.root;
    root.replaceChildren();
    if (!scene) return;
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
    const k = (WIDTH - 2 * PAD) / (y1 - y0);
    const height = Math.round((x1 - x0) * k + 2 * PAD);
    root.setAttribute("viewBox", `0 0 ${WIDTH} ${height}`);
    // World (x, y) to screen: see the module comment.
    const sx = (y) => PAD + (y - y0) * k;
    const sy = (x) => PAD + (x - x0) * k;
    const poly = (corners) => corners.map(([x, y]) => `${sx(y).toFixed(1)},${sy(x).toFixed(1)}`).join(" ");
    const band = (xa, xb, cls) =>
      svg("rect", { x: sx(y0), y: sy(xa), width: (y1 - y0) * k, height: (xb - xa) * k, class: cls });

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
    road.append(svg("text", { x: sx(y0) + 6, y: sy(r.centre_line_x_m - half) + 14, class: "road-label" }, "oncoming lane"));
    road.append(svg("text", { x: sx(y0) + 6, y: sy(r.centre_line_x_m + half) - 6, class: "road-label" }, "own lane"));
    road.append(svg("text", { x: sx(y0) + 6, y: sy(x0) + 13, class: "road-label dark" }, "pavement"));
    road.append(svg("text", { x: sx(y0) + 6, y: sy(x1) - 5, class: "road-label dark" }, "pavement"));
    const g = scene.goal;
    road.append(svg("polygon", { points: poly(boxCorners(g.x_m, g.y_m, g.heading_rad, { width_m: g.width_m, length_m: g.length_m, centre_ahead_m: 0 })), class: "goal", "data-layer": "goal" }));
    road.append(svg("text", { x: sx(g.y_m), y: sy(g.x_m - g.width_m / 2) - 4, class: "road-label goal-label" }, "goal"));
    root.append(road);

    // Points as [world y, world x], drawn as (screen x, screen y).
    const line = (points, cls, layer, title) => {
      const p = svg("path", { d: pathData(points, sx, sy), class: cls, "data-layer": layer });
      if (title) p.append(svg("title", {}, title));
      return p;
    };
    const paths = svg("g", { class: "paths" });
    // The paths followed first: the plans, dashed, stay visible on top of them.
    for (const run of runs) {
      const trace = run.steps.map((s) => [s.ego.y_m, s.ego.x_m]);
      paths.append(line(trace, `trace ${run.key}`, `trace-${run.key}`, `${run.label}: the path followed`));
    }
    for (const run of runs) {
      const first = run.replans[0];
      if (first && first.old_path.length) {
        paths.append(line(first.old_path.map(([px, py]) => [py, px]), `planned initial ${run.key}`, `initial-path-${run.key}`, `${run.label}: the initial plan`));
      }
      for (const rp of run.replans) {
        if (rp.new_path.length) {
          paths.append(line(rp.new_path.map(([px, py]) => [py, px]), `planned replan ${run.key}`, `replan-path-${run.key}-${rp.index}`, `${run.label}: the path of replan ${rp.index} (${rp.t_s.toFixed(1)} s)`));
        }
      }
    }
    root.append(paths);

    // Bodies at the chosen time.
    const bodies = svg("g", { class: "bodies" });
    runs.forEach((run, i) => {
      const s = stepAt(run.steps, cursorT);
      if (!s) return;
      if (i === 0) {
        // Every agent, in the scenario's order (the steps follow the scene's list).
        (s.agents || []).forEach((a, j) => {
          const meta = scene.agents[j];
          if (!meta) return;
          const vulnerable = meta.kind === "cyclist" || meta.kind === "pedestrian";
          const layer = j === 0 && vulnerable ? "vru" : `agent-${meta.id}`;
          const body = svg("polygon", { points: poly(boxCorners(a.x_m, a.y_m, Number.isFinite(a.heading_rad) ? a.heading_rad : Math.PI / 2, meta.body)), class: `agent ${meta.kind}${vulnerable ? " vru" : ""}`, "data-layer": layer, "data-agent": meta.id });
          body.append(svg("title", {}, `${meta.kind} ${meta.id} at ${s.t_s.toFixed(1)} s, ${a.speed_mps.toFixed(2)} m/s`));
          bodies.append(body);
        });
      }
      const ego = svg("polygon", { points: poly(boxCorners(s.ego.x_m, s.ego.y_m, s.ego.heading_rad, scene.ego)), class: `ego ${run.key}`, "data-layer": `ego-${run.key}` });
      ego.append(svg("title", {}, `${run.label}: the car at ${s.t_s.toFixed(1)} s, ${s.ego.speed_mps.toFixed(2)} m/s`));
      bodies.append(ego);
    });
    root.append(bodies);
  }
}
