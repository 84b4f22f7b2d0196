"use strict";
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else e.setAttribute(k, v);
  }
  for (const c of children) {
    if (c === null || c === undefined) continue;
    e.append(typeof c === "string" ? document.createTextNode(c) : c);
  }
  return e;
}
// Paragraphs and `code` spans: all the markdown the descriptions use.
function prose(text) {
  const box = el("div");
  for (const para of String(text || "").split(/\n\s*\n/)) {
    const p = el("p");
    String(para).split("`").forEach((piece, i) => p.append(i % 2 ? el("code", {}, piece) : piece));
    box.append(p);
  }
  return box;
}
function refName(ref) { return ref.split("/").pop(); }
function typeOf(s) {
  if (!s) return "any";
  if (s.$ref) return el("a", { href: "#schema-" + refName(s.$ref) }, refName(s.$ref));
  if (s.oneOf || s.anyOf) {
    const span = el("span");
    (s.oneOf || s.anyOf).forEach((x, i) => { if (i) span.append(" | "); span.append(typeOf(x)); });
    return span;
  }
  let t = Array.isArray(s.type) ? s.type.join(" | ") : (s.type || "object");
  if (s.type === "array" || (Array.isArray(s.type) && s.type.includes("array"))) {
    return el("span", {}, "[", typeOf(s.items), "]");
  }
  if (s.additionalProperties && typeof s.additionalProperties === "object") {
    return el("span", {}, "{ name: ", typeOf(s.additionalProperties), " }");
  }
  if (s.enum) t += " (" + s.enum.map(JSON.stringify).join(", ") + ")";
  if (s.format) t += " · " + s.format;
  return t;
}
function properties(s) {
  const table = el("table", {}, el("tr", {}, el("th", {}, "field"), el("th", {}, "type"), el("th", {}, "")));
  const required = new Set(s.required || []);
  for (const [name, p] of Object.entries(s.properties || {})) {
    table.append(el("tr", {},
      el("td", {}, el("code", {}, name), required.has(name) ? "" : el("span", { class: "muted" }, " optional")),
      el("td", { class: "type" }, typeOf(p)),
      el("td", {}, prose(p.description || ""))));
  }
  return table;
}
function schemaBlock(name, s) {
  const box = el("div", { class: "schema", id: "schema-" + name }, el("h3", {}, name));
  if (s.description) box.append(prose(s.description));
  if (s.allOf) {
    for (const part of s.allOf) {
      if (part.$ref) box.append(el("p", {}, "All fields of ", typeOf(part), ", and:"));
      else if (part.properties) box.append(properties(part));
    }
  } else if (s.properties) {
    box.append(properties(s));
  } else {
    box.append(el("p", { class: "type" }, typeOf(s)));
  }
  return box;
}
function content(c) {
  const list = el("div");
  for (const [media, m] of Object.entries(c || {})) {
    list.append(el("div", {}, el("code", {}, media), " ", el("span", { class: "type" }, typeOf(m.schema))));
  }
  return list;
}
function operation(method, path, op) {
  const body = el("div", { class: "body" });
  if (op.description) body.append(prose(op.description));
  if (op.parameters && op.parameters.length) {
    const t = el("table", {}, el("tr", {}, el("th", {}, "parameter"), el("th", {}, "in"), el("th", {}, "type"), el("th", {}, "")));
    for (const p of op.parameters) {
      t.append(el("tr", {}, el("td", {}, el("code", {}, p.name), p.required ? "" : el("span", { class: "muted" }, " optional")),
        el("td", {}, p.in), el("td", { class: "type" }, typeOf(p.schema)), el("td", {}, prose(p.description || ""))));
    }
    body.append(el("h3", {}, "Parameters"), t);
  }
  if (op.requestBody) body.append(el("h3", {}, "Request body"), content(op.requestBody.content));
  const t = el("table", {}, el("tr", {}, el("th", {}, "status"), el("th", {}, "meaning"), el("th", {}, "body")));
  for (const [status, r] of Object.entries(op.responses || {})) {
    t.append(el("tr", {}, el("td", {}, status), el("td", {}, r.description || ""), el("td", {}, content(r.content))));
  }
  body.append(el("h3", {}, "Responses"), t);
  return el("details", { class: "op", id: (op.operationId || path) },
    el("summary", {}, el("span", { class: "method " + method }, method.toUpperCase()),
      el("span", { class: "path" }, path), el("span", { class: "summary" }, op.summary || "")),
    body);
}
fetch("/openapi.json").then(r => r.json()).then(spec => {
  document.getElementById("title").textContent = spec.info.title + " " + spec.info.version + " — API reference";
  document.getElementById("description").replaceChildren(prose(spec.info.description));
  const ops = document.getElementById("ops");
  const byTag = new Map((spec.tags || []).map(t => [t.name, []]));
  for (const [path, item] of Object.entries(spec.paths || {})) {
    for (const method of ["get", "post", "put", "patch", "delete"]) {
      const op = item[method];
      if (!op) continue;
      const tag = (op.tags || ["other"])[0];
      if (!byTag.has(tag)) byTag.set(tag, []);
      byTag.get(tag).push(operation(method, path, op));
    }
  }
  for (const t of spec.tags || []) {
    ops.append(el("h3", { class: "tag" }, t.name), prose(t.description || ""));
    for (const o of byTag.get(t.name) || []) ops.append(o);
  }
  const schemas = document.getElementById("schema-list");
  for (const [name, s] of Object.entries((spec.components || {}).schemas || {})) schemas.append(schemaBlock(name, s));
  if (location.hash) { const target = document.getElementById(location.hash.slice(1)); if (target) target.scrollIntoView(); }
}).catch(err => {
  document.getElementById("description").textContent = "Could not load /openapi.json: " + err;
});
