// Export of a drawing (an SVG element of the page) as a standalone SVG file or a PNG image.
// The page styles its drawings with the style sheet; a file has no style sheet, so each
// element's computed presentation is written onto it. The PNG is that SVG drawn on a canvas
// at twice the size. Nothing leaves the browser: the file is handed to the download.

/** The presentation properties a drawing uses. */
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
  "font-family",
  "font-size",
  "font-weight",
  "text-anchor",
];

/**
 * A standalone SVG document of `root` (an <svg> in the page): every element's computed
 * style inlined, hidden elements left out, a white background, `title` as its <title>.
 */
export function svgDocument(root, title) {
  const copy = root.cloneNode(true);
  const originals = [root, ...root.querySelectorAll("*")];
  const copies = [copy, ...copy.querySelectorAll("*")];
  const drop = [];
  originals.forEach((el, i) => {
    const c = copies[i];
    const cs = getComputedStyle(el);
    if (cs.display === "none" || cs.visibility === "hidden") {
      drop.push(c);
      return;
    }
    const style = PROPERTIES.map((p) => `${p}:${cs.getPropertyValue(p)}`).join(";");
    c.setAttribute("style", style);
    c.removeAttribute("class");
    c.removeAttribute("tabindex");
  });
  for (const c of drop) c.remove();
  const [, , w, h] = (root.getAttribute("viewBox") || "0 0 900 300").split(/\s+/).map(Number);
  copy.setAttribute("xmlns", "http://www.w3.org/2000/svg");
  copy.setAttribute("width", String(w));
  copy.setAttribute("height", String(h));
  for (const a of ["role", "aria-label", "aria-valuemin", "aria-valuemax", "aria-valuenow", "aria-valuetext"]) copy.removeAttribute(a);
  const bg = document.createElementNS("http://www.w3.org/2000/svg", "rect");
  bg.setAttribute("width", String(w));
  bg.setAttribute("height", String(h));
  bg.setAttribute("fill", "#ffffff");
  const t = document.createElementNS("http://www.w3.org/2000/svg", "title");
  t.textContent = title;
  copy.insertBefore(bg, copy.firstChild);
  copy.insertBefore(t, copy.firstChild);
  return `<?xml version="1.0" encoding="UTF-8"?>\n${new XMLSerializer().serializeToString(copy)}\n`;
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

/** Downloads the drawing as an SVG file. */
export function downloadSvg(root, title, name) {
  download(new Blob([svgDocument(root, title)], { type: "image/svg+xml" }), name);
}

/** Downloads the drawing as a PNG image at `scale` times its size. */
export async function downloadPng(root, title, name, scale = 2) {
  const text = svgDocument(root, title);
  const [, , w, h] = (root.getAttribute("viewBox") || "0 0 900 300").split(/\s+/).map(Number);
  const image = new Image();
  // A data: URL (the page's policy allows images from this server and data: only).
  image.src = `data:image/svg+xml;charset=utf-8,${encodeURIComponent(text)}`;
  await image.decode();
  const canvas = document.createElement("canvas");
  canvas.width = Math.round(w * scale);
  canvas.height = Math.round(h * scale);
  const ctx = canvas.getContext("2d");
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
  const blob = await new Promise((resolve, reject) => canvas.toBlob((b) => (b ? resolve(b) : reject(new Error("the PNG could not be made"))), "image/png"));
  download(blob, name);
}
