// A small SVG line chart over simulated time. It draws what it is given (series of
// [t_s, value] points, vertical markers, a cursor) and reports picked times; it knows
// nothing of runs or stakeholders.

export const SVG_NS = "http://www.w3.org/2000/svg";

/** An SVG element with attributes. */
export function svg(tag, attrs = {}, text) {
  const e = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v !== null && v !== undefined) e.setAttribute(k, String(v));
  }
  if (text !== undefined) e.textContent = text;
  return e;
}

/** About `count` round tick values covering [lo, hi]. */
export function ticks(lo, hi, count) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) {
    out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  return out;
}

/** `d` of a polyline through the points, broken where a value is missing (null). */
export function pathData(points, x, y) {
  let d = "";
  let pen = false;
  for (const [t, v] of points) {
    if (v === null || v === undefined || !Number.isFinite(v)) {
      pen = false;
      continue;
    }
    d += `${pen ? "L" : "M"}${x(t).toFixed(1)},${y(v).toFixed(1)}`;
    pen = true;
  }
  return d;
}

const MARGIN = { left: 46, right: 12, top: 10, bottom: 28 };

export class Chart {
  /**
   * `figure`: the element to draw in. Options: `label` (the chart's accessible name),
   * `yLabel`, `width`/`height` (view box, px), `yMin`/`yMax` (fixed; else from the data),
   * `onPick(t_s, explain)`: a time was chosen by click (explain = true) or by the keyboard
   * (explain only on Enter).
   */
  constructor(figure, opts) {
    this.opts = { width: 900, height: 240, ...opts };
    this.figure = figure;
    this.root = svg("svg", {
      viewBox: `0 0 ${this.opts.width} ${this.opts.height}`,
      class: "chart",
      tabindex: 0,
      role: "slider",
      "aria-label": `${opts.label}: choose a time (arrow keys move by 0.1 s, with Shift by 1 s; Enter explains)`,
      "aria-valuemin": 0,
      "aria-valuemax": 0,
      "aria-valuenow": 0,
    });
    figure.append(this.root);
    this.tMax = 1;
    this.cursorT = null;
    this.root.addEventListener("click", (ev) => {
      const t = this.timeAt(ev.clientX);
      if (t !== null) this.opts.onPick?.(t, true);
    });
    this.root.addEventListener("keydown", (ev) => this.key(ev));
  }

  key(ev) {
    const step = ev.shiftKey ? 1 : 0.1;
    const now = this.cursorT ?? 0;
    let t = null;
    if (ev.key === "ArrowRight" || ev.key === "ArrowUp") t = now + step;
    else if (ev.key === "ArrowLeft" || ev.key === "ArrowDown") t = now - step;
    else if (ev.key === "Home") t = 0;
    else if (ev.key === "End") t = this.tMax;
    else if (ev.key === "Enter" || ev.key === " ") {
      ev.preventDefault();
      this.opts.onPick?.(now, true);
      return;
    } else return;
    ev.preventDefault();
    t = Math.round(Math.min(Math.max(t, 0), this.tMax) * 10) / 10;
    this.opts.onPick?.(t, false);
  }

  /** The time under a client x coordinate, or null outside the plot. */
  timeAt(clientX) {
    const box = this.root.getBoundingClientRect();
    if (!(box.width > 0)) return null;
    const xView = ((clientX - box.left) * this.opts.width) / box.width;
    const plotW = this.opts.width - MARGIN.left - MARGIN.right;
    const f = (xView - MARGIN.left) / plotW;
    if (f < -0.02 || f > 1.02) return null;
    return Math.round(Math.min(Math.max(f, 0), 1) * this.tMax * 10) / 10;
  }

  /**
   * `series`: [{id, run, label, color, dash, points: [[t_s, v]]}]; `markers`: [{t_s, label}];
   * `tMax`: the time axis' end, s; `cursorT`: the chosen time or null.
   */
  render({ series, markers = [], tMax, cursorT = null }) {
    const { width, height } = this.opts;
    this.tMax = tMax > 0 ? tMax : 1;
    this.cursorT = cursorT;
    const plotW = width - MARGIN.left - MARGIN.right;
    const plotH = height - MARGIN.top - MARGIN.bottom;
    let lo = this.opts.yMin;
    let hi = this.opts.yMax;
    if (lo === undefined || hi === undefined) {
      // A loop, not Math.min(...values): a long run has more points than a call takes.
      let dataLo = Infinity;
      let dataHi = -Infinity;
      for (const s of series) {
        for (const [, v] of s.points) {
          if (Number.isFinite(v)) {
            dataLo = Math.min(dataLo, v);
            dataHi = Math.max(dataHi, v);
          }
        }
      }
      if (!Number.isFinite(dataLo)) [dataLo, dataHi] = [0, 1];
      lo = lo ?? Math.min(0, dataLo);
      hi = hi ?? (dataHi > lo ? dataHi * 1.05 : lo + 1);
    }
    const x = (t) => MARGIN.left + (t / this.tMax) * plotW;
    const y = (v) => MARGIN.top + (1 - (v - lo) / (hi - lo)) * plotH;

    const root = this.root;
    root.replaceChildren();
    root.setAttribute("aria-valuemax", this.tMax.toFixed(1));
    root.setAttribute("aria-valuenow", (cursorT ?? 0).toFixed(1));
    root.setAttribute("aria-valuetext", cursorT === null ? "no time chosen" : `t = ${cursorT.toFixed(1)} s`);

    const grid = svg("g", { class: "grid" });
    for (const v of ticks(lo, hi, 4)) {
      grid.append(svg("line", { x1: MARGIN.left, x2: width - MARGIN.right, y1: y(v), y2: y(v) }));
      grid.append(svg("text", { x: MARGIN.left - 6, y: y(v) + 4, class: "tick y" }, fmtTick(v)));
    }
    for (const t of ticks(0, this.tMax, 10)) {
      grid.append(svg("line", { x1: x(t), x2: x(t), y1: MARGIN.top, y2: height - MARGIN.bottom, class: "vgrid" }));
      grid.append(svg("text", { x: x(t), y: height - MARGIN.bottom + 16, class: "tick x" }, fmtTick(t)));
    }
    grid.append(svg("text", { x: width - MARGIN.right, y: height - 2, class: "axis-label x" }, "t (s)"));
    if (this.opts.yLabel) {
      grid.append(svg("text", { x: 4, y: MARGIN.top + 2, class: "axis-label y" }, this.opts.yLabel));
    }
    root.append(grid);

    const marks = svg("g", { class: "markers" });
    for (const m of markers) {
      if (!(m.t_s >= 0 && m.t_s <= this.tMax)) continue;
      marks.append(svg("line", { x1: x(m.t_s), x2: x(m.t_s), y1: MARGIN.top, y2: height - MARGIN.bottom, class: `marker ${m.run || ""}` }));
      marks.append(svg("text", { x: x(m.t_s) + 3, y: MARGIN.top + 10, class: "marker-label" }, m.label));
    }
    root.append(marks);

    const lines = svg("g", { class: "series" });
    for (const s of series) {
      const d = pathData(s.points, x, y);
      const path = svg("path", {
        d,
        stroke: s.color,
        "data-series": s.id,
        "data-run": s.run,
        class: `line ${s.dash ? "dash-" + s.dash : ""} ${s.run}`,
      });
      path.append(svg("title", {}, s.label));
      lines.append(path);
    }
    root.append(lines);

    if (cursorT !== null) {
      root.append(svg("line", { x1: x(cursorT), x2: x(cursorT), y1: MARGIN.top - 4, y2: height - MARGIN.bottom, class: "cursor" }));
      root.append(svg("text", { x: x(cursorT) + 4, y: height - MARGIN.bottom - 4, class: "cursor-label" }, `${cursorT.toFixed(1)} s`));
    }
  }
}

function fmtTick(v) {
  return Math.abs(v) >= 10 || Number.isInteger(v) ? String(Math.round(v * 100) / 100) : v.toFixed(1);
}
