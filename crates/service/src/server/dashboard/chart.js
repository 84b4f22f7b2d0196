// A small SVG line chart over simulated time. It draws what it is given (series of
// [t_s, value] points, replan markers, shaded spans, labelled levels, a cursor) within a
// time window, and reports what the user does: a time picked (click, keys), a window
// chosen (drag, Ctrl+wheel, keys), the time under the pointer. It knows nothing of runs or
// stakeholders. It is drawn at the pixel width of its box, so its text keeps its size on
// any screen (the view box is never scaled).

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

/**
 * A label on a light backing box (a halo drawn with `paint-order` exports as a white blob):
 * `anchor` start, middle or end; the box's width is estimated from the text's length.
 */
export function backedLabel(parent, x, y, text, cls, anchor = "start", attrs = {}) {
  const w = text.length * 7 + 6;
  const left = anchor === "end" ? x - w + 3 : anchor === "middle" ? x - w / 2 : x - 3;
  parent.append(svg("rect", { x: left.toFixed(1), y: (y - 12).toFixed(1), width: w.toFixed(1), height: 16, rx: 2, class: "label-bg" }));
  parent.append(svg("text", { x, y, class: cls, "text-anchor": anchor, ...attrs }, text));
}

/** About `count` round tick values covering [lo, hi]. */
export function ticks(lo, hi, count) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
  const out = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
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

/** The index of the element of `sorted` whose `key(e)` is nearest to `t` (-1: empty). */
export function nearest(sorted, t, key = (e) => e[0]) {
  if (sorted.length === 0) return -1;
  let lo = 0;
  let hi = sorted.length - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (key(sorted[mid]) < t) lo = mid + 1;
    else hi = mid;
  }
  if (lo > 0 && Math.abs(key(sorted[lo - 1]) - t) <= Math.abs(key(sorted[lo]) - t)) lo -= 1;
  return lo;
}

/** A value for a readout: 3 decimals, "—" when missing. */
export function readoutValue(v) {
  return typeof v === "number" && Number.isFinite(v) ? v.toFixed(3) : "—";
}

const MARGIN = { left: 48, right: 16, top: 18, bottom: 32 };
/** A press that moves less than this is a click, more a drag (zoom to the dragged span). */
const DRAG_PX = 6;
/** The narrowest time window, s. */
const MIN_WINDOW_S = 1;

let chartCount = 0;

export class Chart {
  /**
   * `figure`: the element to draw in. Options: `label` (the chart's accessible name),
   * `yLabel`, `height` (px), `yMin`/`yMax` (fixed; else from the data), `onPick(t_s,
   * explain)`: a time chosen by a click (explain = true) or the keys (explain on Enter);
   * `onWindow([t0, t1] | null)`: a time window chosen (null: the whole run).
   */
  constructor(figure, opts) {
    this.opts = { height: 240, ...opts };
    this.id = `chart${++chartCount}`;
    this.figure = figure;
    this.box = document.createElement("div");
    this.box.className = "plot";
    this.root = svg("svg", {
      class: "chart",
      tabindex: 0,
      role: "slider",
      "aria-label": `${opts.label}: choose a time (arrow keys move by 0.1 s, with Shift by 1 s; Enter explains; + and − zoom, Page Up and Page Down pan, 0 shows the whole run)`,
      "aria-valuemin": 0,
      "aria-valuemax": 0,
      "aria-valuenow": 0,
    });
    this.tooltip = document.createElement("div");
    this.tooltip.className = "readout";
    this.tooltip.hidden = true;
    this.box.append(this.root, this.tooltip);
    figure.append(this.box);
    this.data = null;
    this.width = 0;
    // The box's width, read once per change of its size: reading it at every draw would
    // make the browser lay the page out again each time (a streamed run draws every frame).
    this.measured = null;
    new ResizeObserver(() => {
      this.measured = null;
      this.resize();
    }).observe(figure);
    this.cursorT = null;
    this.hoverT = null;
    this.press = null;
    this.root.addEventListener("pointerdown", (ev) => this.pointerDown(ev));
    this.root.addEventListener("pointermove", (ev) => this.pointerMove(ev));
    this.root.addEventListener("pointerup", (ev) => this.pointerUp(ev));
    this.root.addEventListener("pointerleave", () => this.hover(null));
    this.root.addEventListener("wheel", (ev) => this.wheel(ev), { passive: false });
    this.root.addEventListener("keydown", (ev) => this.key(ev));
    this.root.addEventListener("focus", () => this.showReadout());
    this.root.addEventListener("blur", () => this.showReadout());
  }

  /** The window shown, s. */
  get window() {
    return this.data ? this.data.window : [0, 1];
  }

  key(ev) {
    const [t0, t1] = this.window;
    const span = t1 - t0;
    const step = ev.shiftKey ? 1 : 0.1;
    const now = this.cursorT ?? t0;
    let t = null;
    if (ev.key === "ArrowRight" || ev.key === "ArrowUp") t = now + step;
    else if (ev.key === "ArrowLeft" || ev.key === "ArrowDown") t = now - step;
    else if (ev.key === "Home") t = 0;
    else if (ev.key === "End") t = this.data ? this.data.tMax : 0;
    else if (ev.key === "Enter" || ev.key === " ") {
      ev.preventDefault();
      this.opts.onPick?.(now, true);
      return;
    } else if (ev.key === "+" || ev.key === "=") {
      this.zoomAround(this.cursorT ?? (t0 + t1) / 2, 0.5);
    } else if (ev.key === "-" || ev.key === "_") {
      this.zoomAround(this.cursorT ?? (t0 + t1) / 2, 2);
    } else if (ev.key === "0") {
      this.opts.onWindow?.(null);
    } else if (ev.key === "PageUp" || ev.key === "PageDown") {
      this.pan((ev.key === "PageUp" ? -0.5 : 0.5) * span);
    } else return;
    ev.preventDefault();
    if (t === null) return;
    const tMax = this.data ? this.data.tMax : 0;
    t = Math.round(Math.min(Math.max(t, 0), tMax) * 10) / 10;
    this.opts.onPick?.(t, false);
  }

  /** Zooms by `factor` (< 1: in) keeping `t` where it is on the screen. */
  zoomAround(t, factor) {
    if (!this.data) return;
    const [t0, t1] = this.window;
    const tMax = this.data.tMax;
    const span = Math.min(Math.max((t1 - t0) * factor, MIN_WINDOW_S), tMax);
    if (span >= tMax - 1e-9) {
      this.opts.onWindow?.(null);
      return;
    }
    const f = t1 > t0 ? (t - t0) / (t1 - t0) : 0.5;
    this.opts.onWindow?.(clampWindow(t - f * span, span, tMax));
  }

  pan(by) {
    if (!this.data) return;
    const [t0, t1] = this.window;
    if (t1 - t0 >= this.data.tMax - 1e-9) return;
    this.opts.onWindow?.(clampWindow(t0 + by, t1 - t0, this.data.tMax));
  }

  wheel(ev) {
    if (!this.data || !(ev.ctrlKey || ev.metaKey || ev.shiftKey)) return; // plain wheel: scroll the page
    ev.preventDefault();
    const t = this.timeAt(ev.clientX, true) ?? (this.window[0] + this.window[1]) / 2;
    const delta = ev.deltaY || ev.deltaX;
    if (ev.shiftKey) this.pan(Math.sign(delta) * 0.2 * (this.window[1] - this.window[0]));
    else this.zoomAround(t, delta > 0 ? 1.25 : 0.8);
  }

  pointerDown(ev) {
    if (ev.button !== 0) return;
    this.press = { x: ev.clientX, t: this.timeAt(ev.clientX, true), dragging: false };
    this.root.setPointerCapture?.(ev.pointerId);
  }

  pointerMove(ev) {
    const t = this.timeAt(ev.clientX, false);
    if (this.press) {
      if (Math.abs(ev.clientX - this.press.x) > DRAG_PX) this.press.dragging = true;
      if (this.press.dragging) this.drawSelection(this.press.t, this.timeAt(ev.clientX, true));
    }
    this.hover(t);
  }

  pointerUp(ev) {
    const press = this.press;
    this.press = null;
    this.drawSelection(null, null);
    if (!press) return;
    if (press.dragging) {
      const a = press.t;
      const b = this.timeAt(ev.clientX, true);
      if (a !== null && b !== null && Math.abs(b - a) >= 0.2) {
        this.opts.onWindow?.([Math.min(a, b), Math.max(a, b)]);
      }
      return;
    }
    const t = this.timeAt(ev.clientX, false);
    if (t !== null) this.opts.onPick?.(Math.round(t * 10) / 10, true);
  }

  /** The time under a client x coordinate, or null outside the plot (unless `clamp`). */
  timeAt(clientX, clamp) {
    const box = this.root.getBoundingClientRect();
    if (!(box.width > 0) || !this.data) return null;
    const xView = ((clientX - box.left) * this.width) / box.width;
    const plotW = this.width - MARGIN.left - MARGIN.right;
    let f = (xView - MARGIN.left) / plotW;
    if (!clamp && (f < -0.02 || f > 1.02)) return null;
    f = Math.min(Math.max(f, 0), 1);
    const [t0, t1] = this.window;
    return t0 + f * (t1 - t0);
  }

  /** The box's pixel width (what the chart is drawn at). */
  measure() {
    if (this.measured === null) {
      const w = Math.round(this.figure.clientWidth || this.box.clientWidth || 0);
      // Not cached while the box is not laid out (hidden): it is read again once shown.
      if (w <= 0) return 900;
      this.measured = Math.max(w, 280);
    }
    return this.measured;
  }

  /**
   * `series`: [{id, run, label, color, dash, width, points: [[t_s, v]]}];
   * `markers`: [{t_s, label, run}]; `spans`: [{t0, t1, label, kind}] (shaded);
   * `levels`: [{v, text}] (labelled horizontal values, e.g. a threshold); `window`:
   * [t0, t1], s; `tMax`: the end of the run, s; `cursorT`: the chosen time or null.
   */
  render(data) {
    this.data = { markers: [], spans: [], levels: [], ...data };
    if (!(this.data.tMax > 0)) this.data.tMax = 1;
    if (!this.data.window) this.data.window = [0, this.data.tMax];
    this.width = this.measure();
    this.draw();
  }

  /** Draws nothing (the chart is not shown). */
  clear() {
    this.data = null;
    this.root.replaceChildren();
    this.tooltip.hidden = true;
  }

  /** Redraws at the box's current width (after a resize). */
  resize() {
    if (!this.data) return;
    const w = this.measure();
    if (w !== this.width) {
      this.width = w;
      this.draw();
    }
  }

  scales() {
    const { series } = this.data;
    const width = this.width;
    const height = this.opts.height;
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
    const [t0, t1] = this.data.window;
    const x = (t) => MARGIN.left + ((t - t0) / (t1 - t0)) * plotW;
    const y = (v) => MARGIN.top + (1 - (v - lo) / (hi - lo)) * plotH;
    return { width, height, plotW, plotH, lo, hi, x, y, t0, t1 };
  }

  draw() {
    const { series, markers, spans, levels, tMax, cursorT } = this.data;
    const sc = this.scales();
    const { width, height, x, y, t0, t1 } = sc;
    const root = this.root;
    root.replaceChildren();
    root.setAttribute("viewBox", `0 0 ${width} ${height}`);
    root.setAttribute("width", width);
    root.setAttribute("height", height);
    root.setAttribute("aria-valuemax", tMax.toFixed(1));
    root.dataset.window = `${t0.toFixed(2)} ${t1.toFixed(2)}`;

    const clipId = `${this.id}-plot`;
    const defs = svg("defs");
    const clip = svg("clipPath", { id: clipId });
    clip.append(svg("rect", { x: MARGIN.left, y: 0, width: width - MARGIN.left - MARGIN.right, height }));
    defs.append(clip);
    root.append(defs);
    root.append(svg("rect", { x: 0, y: 0, width, height, class: "chart-bg" }));

    const grid = svg("g", { class: "grid" });
    for (const v of ticks(sc.lo, sc.hi, Math.max(2, Math.round(sc.plotH / 50)))) {
      grid.append(svg("line", { x1: MARGIN.left, x2: width - MARGIN.right, y1: y(v), y2: y(v) }));
      grid.append(svg("text", { x: MARGIN.left - 6, y: y(v) + 4, class: "tick y" }, fmtTick(v)));
    }
    for (const t of ticks(t0, t1, Math.max(2, Math.round(sc.plotW / 70)))) {
      grid.append(svg("line", { x1: x(t), x2: x(t), y1: MARGIN.top, y2: height - MARGIN.bottom, class: "vgrid" }));
      grid.append(svg("text", { x: x(t), y: height - MARGIN.bottom + 16, class: "tick x" }, fmtTick(t)));
    }
    grid.append(svg("text", { x: width - MARGIN.right, y: height - 3, class: "axis-label x" }, "t (s)"));
    if (this.opts.yLabel) grid.append(svg("text", { x: 4, y: 12, class: "axis-label y" }, this.opts.yLabel));
    root.append(grid);

    const plot = svg("g", { "clip-path": `url(#${clipId})` });
    const shaded = svg("g", { class: "spans" });
    for (const s of spans) {
      if (s.t1 < t0 || s.t0 > t1) continue;
      const r = svg("rect", { x: x(s.t0), y: MARGIN.top, width: Math.max(1, x(s.t1) - x(s.t0)), height: sc.plotH, class: `span ${s.kind || ""}`, "data-span": s.kind || "" });
      r.append(svg("title", {}, s.label));
      shaded.append(r);
    }
    plot.append(shaded);

    const lines = svg("g", { class: "series" });
    for (const s of series) {
      const path = svg("path", {
        d: pathData(s.points, x, y),
        stroke: s.color,
        "stroke-width": s.width || null,
        "data-series": s.id,
        "data-run": s.run,
        class: `line ${s.dash ? "dash-" + s.dash : ""} ${s.run}`,
      });
      path.append(svg("title", {}, s.label));
      lines.append(path);
    }
    plot.append(lines);
    root.append(plot);

    const notes = svg("g", { class: "levels" });
    for (const l of levels) {
      if (!(l.v >= sc.lo && l.v <= sc.hi)) continue;
      backedLabel(notes, MARGIN.left + 6, y(l.v) + (l.below ? 14 : -5), l.text, "level-label");
    }
    root.append(notes);

    const marks = svg("g", { class: "markers" });
    // Markers closer than a label's width share the first one's label ("replan 1 (+2)"), so
    // that labels never overlap.
    const groups = [];
    for (const m of [...markers].sort((a, b) => a.t_s - b.t_s)) {
      if (!(m.t_s >= t0 && m.t_s <= t1)) continue;
      const mx = x(m.t_s);
      marks.append(svg("line", { x1: mx, x2: mx, y1: MARGIN.top, y2: height - MARGIN.bottom, class: `marker ${m.run || ""}` }));
      const last = groups[groups.length - 1];
      if (last && mx - last.x < 80) last.more += 1;
      else groups.push({ x: mx, m, more: 0 });
    }
    for (const { x: mx, m, more } of groups) {
      // Labels near the right edge go to the left of their line, so none is cut off.
      const right = mx > width - MARGIN.right - 80;
      marks.append(svg("text", { x: right ? mx - 3 : mx + 3, y: MARGIN.top - 5, class: `marker-label ${m.run || ""}`, "text-anchor": right ? "end" : "start" }, more ? `${m.label} (+${more})` : m.label));
    }
    root.append(marks);

    this.cursorLayer = svg("g", { class: "cursor-layer" });
    this.hoverLayer = svg("g", { class: "hover-layer" });
    this.selectLayer = svg("g", { class: "select-layer" });
    root.append(this.cursorLayer, this.hoverLayer, this.selectLayer);
    this.setCursor(cursorT);
    this.hover(this.hoverT);
  }

  /** Moves the time cursor (null: none). Cheap: nothing else is redrawn. */
  setCursor(t) {
    this.cursorT = t;
    if (!this.data) return;
    this.data.cursorT = t;
    const root = this.root;
    root.setAttribute("aria-valuenow", (t ?? 0).toFixed(1));
    root.setAttribute("aria-valuetext", t === null ? "no time chosen" : `t = ${t.toFixed(1)} s`);
    const layer = this.cursorLayer;
    layer.replaceChildren();
    const { x, height, t0, t1, width } = this.scales();
    if (t !== null && t >= t0 && t <= t1) {
      const cx = x(t);
      layer.append(svg("line", { x1: cx, x2: cx, y1: MARGIN.top - 2, y2: height - MARGIN.bottom, class: "cursor" }));
      const right = cx > width - MARGIN.right - 60;
      backedLabel(layer, right ? cx - 4 : cx + 4, height - MARGIN.bottom - 5, `${t.toFixed(1)} s`, "cursor-label", right ? "end" : "start");
    }
    this.showReadout();
  }

  /** The pointer is over time `t` (null: it left). */
  hover(t) {
    this.hoverT = t;
    if (!this.data) return;
    const layer = this.hoverLayer;
    layer.replaceChildren();
    if (t !== null) {
      const { x, height } = this.scales();
      layer.append(svg("line", { x1: x(t), x2: x(t), y1: MARGIN.top, y2: height - MARGIN.bottom, class: "hover-line" }));
    }
    this.showReadout();
  }

  /**
   * The readout: every series' value at the pointer, else (while the chart has the focus)
   * at the cursor. Each row is the nearest recorded point.
   */
  showReadout() {
    const tip = this.tooltip;
    const focused = document.activeElement === this.root;
    const t = this.hoverT ?? (focused ? this.cursorT : null);
    if (t === null || !this.data || this.data.series.length === 0) {
      tip.hidden = true;
      return;
    }
    const rows = [];
    let at = null;
    for (const s of this.data.series) {
      if (s.readout === false) continue;
      const i = nearest(s.points, t);
      if (i < 0) continue;
      const [pt, v] = s.points[i];
      if (at === null) at = pt;
      const row = document.createElement("div");
      row.className = "readout-row";
      row.dataset.series = s.id;
      row.dataset.run = s.run;
      const key = document.createElement("span");
      key.className = `readout-key ${s.dash ? "dash-" + s.dash : ""}`;
      key.style.borderColor = s.color;
      const name = document.createElement("span");
      name.textContent = s.short || s.label;
      const value = document.createElement("span");
      value.className = "readout-value";
      value.textContent = readoutValue(v);
      row.append(key, name, value);
      rows.push(row);
    }
    if (at === null) {
      tip.hidden = true;
      return;
    }
    const head = document.createElement("div");
    head.className = "readout-t";
    head.textContent = `t = ${at.toFixed(1)} s`;
    tip.replaceChildren(head, ...rows);
    tip.dataset.t = at.toFixed(1);
    tip.hidden = false;
    // Beside the pointer, on the side with room.
    const { x } = this.scales();
    const px = x(t);
    const left = px < this.width / 2;
    tip.style.left = left ? `${Math.round(px + 12)}px` : "";
    tip.style.right = left ? "" : `${Math.round(this.width - px + 12)}px`;
  }

  drawSelection(a, b) {
    const layer = this.selectLayer;
    if (!layer) return;
    layer.replaceChildren();
    if (a === null || b === null) return;
    const { x, height } = this.scales();
    layer.append(svg("rect", { x: Math.min(x(a), x(b)), y: MARGIN.top, width: Math.abs(x(b) - x(a)), height: height - MARGIN.top - MARGIN.bottom, class: "selection" }));
  }
}

function clampWindow(start, span, tMax) {
  const t0 = Math.min(Math.max(start, 0), Math.max(0, tMax - span));
  return [t0, t0 + span];
}

function fmtTick(v) {
  return Math.abs(v) >= 10 || Number.isInteger(v) ? String(Math.round(v * 100) / 100) : v.toFixed(1);
}
