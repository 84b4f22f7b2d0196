// Figures of what is drawn, as standalone SVG files and PNG images, made in the browser.
// A figure is a title, one or more drawings (SVG elements of the page) stacked, and a legend.
// The page styles its drawings with its style sheet; a file has none, so each element's
// computed presentation is written onto it as presentation attributes (never a `style`
// attribute: the page's Content-Security-Policy refuses inline styles, and attributes are
// what every SVG reader understands). The PNG is that SVG drawn on a canvas at twice the
// size, with its title and legend also as PNG text chunks. Nothing leaves the browser.

const SVG_NS = "http://www.w3.org/2000/svg";

/** The presentation properties the drawings use, written as attributes. */
const PROPERTIES = [
  "fill",
  "fill-opacity",
  "stroke",
  "stroke-width",
  "stroke-dasharray",
  "stroke-opacity",
  "stroke-linecap",
  "stroke-linejoin",
  "opacity",
  "font-size",
  "font-weight",
  "text-anchor",
];

/** The fonts a figure names (no font is fetched: a reader uses the first it has). */
export const FONT = "DejaVu Sans, Arial, Helvetica, sans-serif";

const el = (tag, attrs = {}, text) => {
  const e = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) if (v !== null && v !== undefined) e.setAttribute(k, String(v));
  if (text !== undefined) e.textContent = text;
  return e;
};

/** A copy of `root` with every element's computed style as attributes, hidden parts left out. */
function inlined(root) {
  const copy = root.cloneNode(true);
  const originals = [root, ...root.querySelectorAll("*")];
  const copies = [copy, ...copy.querySelectorAll("*")];
  const drop = [];
  originals.forEach((o, i) => {
    const c = copies[i];
    const cs = getComputedStyle(o);
    if (cs.display === "none" || cs.visibility === "hidden") {
      drop.push(c);
      return;
    }
    c.removeAttribute("style");
    c.removeAttribute("class");
    c.removeAttribute("tabindex");
    if (c.tagName === "title" || c.tagName === "clipPath" || c.tagName === "defs") return;
    for (const p of PROPERTIES) {
      const v = cs.getPropertyValue(p);
      if (v !== "") c.setAttribute(p, v);
    }
    if (c.tagName === "text") c.setAttribute("font-family", FONT);
  });
  for (const c of drop) c.remove();
  for (const a of ["role", "aria-label", "aria-valuemin", "aria-valuemax", "aria-valuenow", "aria-valuetext"]) copy.removeAttribute(a);
  return copy;
}

/** The size of a drawing, from its view box. */
function size(root) {
  const [, , w, h] = (root.getAttribute("viewBox") || "0 0 600 300").split(/\s+/).map(Number);
  return [w, h];
}

/** A legend key: a short line (`dash` as a dasharray), a filled box, or a shaded band. */
function key(item, x, y) {
  const g = el("g");
  if (item.kind === "box") {
    g.append(el("rect", { x, y: y - 9, width: 22, height: 10, fill: item.fill || item.color, stroke: item.color, "stroke-width": 1.5, "stroke-dasharray": item.dash || null }));
  } else if (item.kind === "band") {
    g.append(el("rect", { x, y: y - 10, width: 22, height: 12, fill: item.fill || item.color, stroke: "none" }));
  } else {
    g.append(el("line", { x1: x, x2: x + 22, y1: y - 4, y2: y - 4, stroke: item.color, "stroke-width": item.width || 2, "stroke-dasharray": item.dash || null, fill: "none" }));
  }
  return g;
}

/**
 * A standalone SVG document: `title` above, each of `parts` ({root, heading}) below it,
 * `legend` ([{label, color, dash, kind}]) under them, on white. Returns its text and the
 * bands (px, from the top) of the title and the legend, for a reader to find them.
 */
export function figureSvg({ title, parts, legend }) {
  const M = 12;
  const width = Math.max(...parts.map((p) => size(p.root)[0]), 360) + 2 * M;
  const doc = el("svg", { xmlns: SVG_NS, version: "1.1", "font-family": FONT });
  doc.append(el("title", {}, title));
  if (legend.length) doc.append(el("desc", {}, `Legend: ${legend.map((l) => l.label).join("; ")}`));
  const bg = el("rect", { x: 0, y: 0, fill: "#ffffff" });
  doc.append(bg);
  let y = M + 15;
  doc.append(el("text", { x: M, y, "font-size": 16, "font-weight": 700, fill: "#1d232a", "data-role": "title" }, title));
  const titleBand = [M, y + 5];
  y += 10;
  for (const p of parts) {
    if (p.heading) {
      y += 16;
      doc.append(el("text", { x: M, y, "font-size": 13, "font-weight": 700, fill: "#1d232a", "data-role": "heading" }, p.heading));
      y += 4;
    }
    const [w, h] = size(p.root);
    const copy = inlined(p.root);
    copy.setAttribute("x", M);
    copy.setAttribute("y", y);
    copy.setAttribute("width", w);
    copy.setAttribute("height", h);
    doc.append(copy);
    y += h;
  }
  const legendTop = y + 6;
  if (legend.length) {
    const g = el("g", { "data-role": "legend" });
    let x = M;
    y += 22;
    for (const item of legend) {
      const w = 30 + item.label.length * 7 + 16;
      if (x > M && x + w > width - M) {
        x = M;
        y += 18;
      }
      g.append(key(item, x, y));
      g.append(el("text", { x: x + 28, y, "font-size": 12, fill: "#1d232a" }, item.label));
      x += w;
    }
    doc.append(g);
  }
  const height = y + M;
  for (const [k, v] of [["width", width], ["height", height], ["viewBox", `0 0 ${width} ${height}`]]) doc.setAttribute(k, v);
  bg.setAttribute("width", width);
  bg.setAttribute("height", height);
  doc.setAttribute("data-title-band", titleBand.join(" "));
  doc.setAttribute("data-legend-band", legend.length ? `${legendTop} ${height}` : "");
  const text = `<?xml version="1.0" encoding="UTF-8"?>\n${new XMLSerializer().serializeToString(doc)}\n`;
  return { text, width, height };
}

/** Hands `blob` to the browser's download as `name`. */
export function download(blob, name) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  a.hidden = true;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

/** Downloads the figure as an SVG file. */
export function downloadSvg(figure, name) {
  download(new Blob([figureSvg(figure).text], { type: "image/svg+xml" }), name);
}

/** Downloads the figure as a PNG image at `scale` times its size. */
export async function downloadPng(figure, name, scale = 2) {
  const { text, width, height } = figureSvg(figure);
  const image = new Image();
  // A data: URL: the page's policy allows images from this server and data: only.
  image.src = `data:image/svg+xml;charset=utf-8,${encodeURIComponent(text)}`;
  await image.decode();
  const canvas = document.createElement("canvas");
  canvas.width = Math.round(width * scale);
  canvas.height = Math.round(height * scale);
  const ctx = canvas.getContext("2d");
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
  const blob = await new Promise((resolve, reject) => canvas.toBlob((b) => (b ? resolve(b) : reject(new Error("the PNG could not be made"))), "image/png"));
  const legend = figure.legend.map((l) => l.label).join("; ");
  const png = withText(new Uint8Array(await blob.arrayBuffer()), [["Title", figure.title], ["Description", `Legend: ${legend}`], ["Software", "reasonable dashboard"]]);
  download(new Blob([png], { type: "image/png" }), name);
}

// ---------------------------------------------------------------- PNG text chunks

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();

function crc32(bytes) {
  let c = 0xffffffff;
  for (const b of bytes) c = CRC_TABLE[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

/** `png` with `tEXt` chunks (Latin-1 keyword and text; other characters become "?"). */
function withText(png, entries) {
  const chunks = entries.map(([keyword, value]) => {
    const data = [...`${keyword}\0${value}`].map((ch) => (ch.charCodeAt(0) < 256 ? ch.charCodeAt(0) : 63));
    const body = new Uint8Array(4 + data.length);
    body.set([0x74, 0x45, 0x58, 0x74]); // "tEXt"
    body.set(data, 4);
    const out = new Uint8Array(12 + data.length);
    const view = new DataView(out.buffer);
    view.setUint32(0, data.length);
    out.set(body, 4);
    view.setUint32(8 + data.length, crc32(body));
    return out;
  });
  // After the signature (8 bytes) and IHDR (4 + 4 + 13 + 4 bytes).
  const at = 33;
  const total = png.length + chunks.reduce((a, c) => a + c.length, 0);
  const out = new Uint8Array(total);
  out.set(png.subarray(0, at));
  let o = at;
  for (const c of chunks) {
    out.set(c, o);
    o += c.length;
  }
  out.set(png.subarray(at), o);
  return out;
}
