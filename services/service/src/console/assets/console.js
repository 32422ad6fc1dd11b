// gonio's web console: the few things a server-rendered page cannot do by itself. Actions call
// the API with the session cookie and the CSRF header; a refusal shows the problem's detail.
"use strict";

const csrf = () => document.querySelector('meta[name="csrf-token"]')?.content || "";

async function api(method, url, body) {
  const headers = { "X-CSRF-Token": csrf(), Accept: "application/json" };
  const init = { method, headers, credentials: "same-origin" };
  if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = typeof body === "string" ? body : JSON.stringify(body);
  }
  const response = await fetch(url, init);
  let json = null;
  const type = response.headers.get("Content-Type") || "";
  if (type.includes("json")) {
    try { json = await response.json(); } catch (e) { json = null; }
  }
  return { ok: response.ok, status: response.status, json, response };
}

// The problem's detail and each refused field, in the place nearest to what was done.
function showProblem(near, problem, status) {
  const box = near?.closest("form, section")?.querySelector(".problem") ||
    document.querySelector("main > .problem");
  if (!box) return;
  const lines = [];
  if (problem && problem.detail) lines.push(problem.detail);
  else lines.push(`the service answered HTTP ${status}`);
  for (const e of (problem && problem.errors) || []) lines.push(`${e.pointer}: ${e.detail}`);
  box.textContent = lines.join("\n");
  box.hidden = false;
  box.tabIndex = -1;
  box.focus();
}

function clearProblem(near) {
  const box = near?.closest("form, section")?.querySelector(".problem");
  if (box) { box.hidden = true; box.textContent = ""; }
}

// `{id}`, `{model.id}`... of a response in a URL template.
function fill(template, json) {
  return template.replace(/\{([a-z_.]+)\}/g, (_, path) => {
    let v = json;
    for (const k of path.split(".")) v = v == null ? v : v[k];
    return v == null ? "" : encodeURIComponent(v);
  });
}

function value(field) {
  const type = field.dataset.type || "";
  const raw = field.value;
  if (field.type === "checkbox" && type !== "ids") return field.checked;
  if (raw === "") return undefined;
  if (type === "number") return Number(raw);
  if (type === "int") return parseInt(raw, 10);
  if (type === "json") return JSON.parse(raw);
  return raw;
}

// A form's fields as the JSON body its API operation takes.
function formBody(form) {
  const body = {};
  for (const field of form.querySelectorAll("[name]")) {
    if (field.name === "csrf" || field.disabled) continue;
    if (field.dataset.type === "ids") {
      body[field.name] = body[field.name] || [];
      if (field.checked) body[field.name].push(parseInt(field.value, 10));
      continue;
    }
    const v = value(field);
    if (v !== undefined) body[field.name] = v;
  }
  return body;
}

async function submitForm(form, submitter) {
  clearProblem(form);
  let body;
  try {
    body = formBody(form);
  } catch (e) {
    showProblem(form, { detail: `not JSON: ${e.message}` });
    return;
  }
  const url = (submitter && submitter.dataset.url) || form.dataset.url;
  const r = await api(form.dataset.method || "POST", url, body);
  if (!r.ok) { showProblem(form, r.json, r.status); return; }
  const target = (submitter && submitter.dataset.show) || form.dataset.show;
  if (target) {
    const out = document.getElementById(target);
    out.textContent = describe(r.json);
    out.hidden = false;
    return;
  }
  const then = form.dataset.then;
  if (then) location.assign(fill(then, r.json || {}));
  else location.reload();
}

// A dry run for people: the estimate first, then the whole answer.
function describe(json) {
  if (json && typeof json.estimate_s === "number") {
    const h = (json.estimate_s / 3600).toFixed(2);
    const lines = [`${json.point_count} points, about ${h} h on the instrument`];
    for (const v of json.violations || []) lines.push(`cannot be set: ${v.pointer}: ${v.detail}`);
    return lines.join("\n");
  }
  return JSON.stringify(json, null, 2);
}

async function pressButton(button) {
  clearProblem(button);
  button.disabled = true;
  try {
    const r = await api(button.dataset.method, button.dataset.url, button.dataset.body);
    if (!r.ok) { showProblem(button, r.json, r.status); return; }
    if (button.dataset.then) location.assign(fill(button.dataset.then, r.json || {}));
    else location.reload();
  } finally {
    button.disabled = false;
  }
}

// A file request: 202 while the worker generates it, then 200 with the file's id.
async function requestFile(form) {
  clearProblem(form);
  const params = new URLSearchParams();
  for (const field of form.querySelectorAll("[name]")) {
    if (field.value !== "" && !field.disabled) params.set(field.name, field.value);
  }
  const url = `${form.dataset.url}?${params}`;
  const status = form.querySelector("[data-status]");
  for (;;) {
    const r = await fetch(url, { credentials: "same-origin" });
    if (r.status === 200) {
      const id = r.headers.get("Gonio-File-Id");
      location.assign(`/files/${id}`);
      return;
    }
    if (r.status !== 202) {
      let problem = null;
      try { problem = await r.json(); } catch (e) { problem = null; }
      showProblem(form, problem, r.status);
      if (status) status.textContent = "";
      return;
    }
    if (status) status.textContent = "generating the file…";
    await new Promise((ok) => setTimeout(ok, 400));
  }
}

// Sections marked data-live are re-rendered from the page itself, so they follow the lab.
function followLive() {
  const live = document.querySelectorAll("[data-live]");
  if (!live.length) return;
  const every = Math.min(...[...live].map((e) => parseInt(e.dataset.live, 10) || 1000));
  setInterval(async () => {
    if (document.hidden) return;
    const r = await fetch(location.href, { credentials: "same-origin", headers: { Accept: "text/html" } });
    if (!r.ok) return;
    const doc = new DOMParser().parseFromString(await r.text(), "text/html");
    for (const e of document.querySelectorAll("[data-live]")) {
      if (e.contains(document.activeElement) && document.activeElement !== document.body) continue;
      const fresh = doc.getElementById(e.id);
      if (fresh && fresh.innerHTML !== e.innerHTML) e.innerHTML = fresh.innerHTML;
    }
  }, every);
}

// A colour for t in 0..1 (viridis, by its ends and middle), as the figures use.
function viridis(t) {
  const stops = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  const x = Math.max(0, Math.min(1, t)) * (stops.length - 1);
  const i = Math.min(stops.length - 2, Math.floor(x));
  const f = x - i;
  const c = stops[i].map((a, k) => Math.round(a + f * (stops[i + 1][k] - a)));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

// The exit hemispheres of a running scan, filling in as its chunks arrive.
function watchScan(canvas) {
  const id = canvas.dataset.scan;
  const ctx = canvas.getContext("2d");
  const points = [];
  let chunks = 0;
  let busy = false;
  const decades = 5;
  const r = canvas.height / 2 - 14;
  const centres = [[canvas.width / 4, canvas.height / 2], [3 * canvas.width / 4, canvas.height / 2]];
  const text = (sel, v) => { const e = document.querySelector(sel); if (e) e.textContent = v; };

  function draw() {
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    for (const [k, [cx, cy]] of centres.entries()) {
      ctx.fillStyle = "#ddd";
      ctx.beginPath(); ctx.arc(cx, cy, r, 0, 2 * Math.PI); ctx.fill();
      ctx.fillStyle = "#222"; ctx.font = "13px sans-serif";
      ctx.fillText(k === 0 ? "room side (theta < 90)" : "exterior side (theta > 90)", cx - r, 12);
    }
    const top = Math.max(...points.map((p) => p[5]).filter((v) => v > 0), 1e-12);
    const lo = Math.log10(top) - decades;
    for (const p of points) {
      const [, , , to, po, v] = p;
      const t = (to * Math.PI) / 180, f = (po * Math.PI) / 180;
      const [cx, cy] = centres[to <= 90 ? 0 : 1];
      const s = Math.abs(Math.sin(t));
      ctx.fillStyle = v > 0 ? viridis((Math.log10(v) - lo) / decades) : "#888";
      ctx.fillRect(cx + r * s * Math.cos(f) - 2, cy - r * s * Math.sin(f) - 2, 4, 4);
    }
    const last = points[points.length - 1];
    if (last) {
      text("[data-incident]", `theta ${last[1].toFixed(1)}°, phi ${last[2].toFixed(1)}°`);
    }
    text("[data-scale]", `1e${lo.toFixed(1)} .. 1e${(lo + decades).toFixed(1)} 1/sr`);
    canvas.dataset.points = String(points.length);
  }

  async function more() {
    if (busy) return;
    busy = true;
    try {
      const r = await fetch(`/console/scans/${id}/points?after=${chunks}`, { credentials: "same-origin" });
      if (!r.ok) return;
      const j = await r.json();
      if (j.chunks_done > chunks) {
        chunks = j.chunks_done;
        points.push(...j.points);
        draw();
      }
      text("[data-done]", `${j.points_done} of ${j.points_total} points`);
      text("[data-state]", j.state);
      const bar = document.querySelector("progress[aria-label='points done']");
      if (bar) { bar.max = Math.max(1, j.points_total); bar.value = j.points_done; }
    } finally {
      busy = false;
    }
  }

  draw();
  more();
  // The event stream wakes the page at once; the timer keeps it at twice a second regardless.
  const events = new EventSource(`/v1/scans/${id}/events`);
  events.addEventListener("progress", more);
  events.addEventListener("state", more);
  setInterval(more, 500);
}

// The incident direction the viewer shows, picked on a disk of the lit hemisphere.
function pickIncidence(picker) {
  const ctx = picker.getContext("2d");
  const form = document.getElementById("incidence");
  const theta = form.querySelector("[name=theta_n]");
  const phi = form.querySelector("[name=phi]");
  const r = picker.width / 2 - 6, c = picker.width / 2;
  const measured = JSON.parse(picker.dataset.measured || "[]");

  function draw() {
    ctx.clearRect(0, 0, picker.width, picker.height);
    ctx.fillStyle = "#eef"; ctx.beginPath(); ctx.arc(c, c, r, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = "#99a";
    for (const ring of [30, 60]) { ctx.beginPath(); ctx.arc(c, c, (r * ring) / 90, 0, 2 * Math.PI); ctx.stroke(); }
    ctx.fillStyle = "#c33";
    for (const [t, p] of measured) {
      const a = (p * Math.PI) / 180, d = (r * t) / 90;
      ctx.fillRect(c + d * Math.cos(a) - 2, c - d * Math.sin(a) - 2, 4, 4);
    }
    const a = (Number(phi.value) * Math.PI) / 180, d = (r * Number(theta.value)) / 90;
    ctx.strokeStyle = "#000"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(c + d * Math.cos(a), c - d * Math.sin(a), 6, 0, 2 * Math.PI); ctx.stroke();
    ctx.lineWidth = 1;
  }

  function show() {
    draw();
    for (const img of document.querySelectorAll("img[data-figure]")) {
      const u = new URL(img.dataset.figure, location.href);
      u.searchParams.set("theta_n", theta.value);
      u.searchParams.set("phi", phi.value);
      img.src = u.pathname + u.search;
    }
  }

  picker.addEventListener("click", (ev) => {
    const b = picker.getBoundingClientRect();
    const x = ev.clientX - b.left - c, y = c - (ev.clientY - b.top);
    const d = Math.min(r, Math.hypot(x, y));
    theta.value = ((90 * d) / r).toFixed(1);
    phi.value = (((Math.atan2(y, x) * 180) / Math.PI + 360) % 360).toFixed(1);
    show();
  });
  picker.addEventListener("keydown", (ev) => {
    const step = { ArrowUp: [1, 0], ArrowDown: [-1, 0], ArrowRight: [0, 5], ArrowLeft: [0, -5] }[ev.key];
    if (!step) return;
    ev.preventDefault();
    theta.value = Math.max(0, Math.min(89, Number(theta.value) + step[0])).toFixed(1);
    phi.value = ((Number(phi.value) + step[1] + 360) % 360).toFixed(1);
    show();
  });
  form.addEventListener("submit", (ev) => { ev.preventDefault(); show(); });
  draw();
}

const asBase64 = (buffer) => {
  let s = "";
  const bytes = new Uint8Array(buffer);
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(s);
};

async function upload(form) {
  clearProblem(form);
  const file = form.querySelector("input[type=file]").files[0];
  if (!file) { showProblem(form, { detail: "choose a BSDF XML file" }); return; }
  const r = await api("POST", "/console/uploads", { name: file.name, xml: await file.text() });
  if (!r.ok) { showProblem(form, r.json, r.status); return; }
  location.assign(`/viewer?upload=${r.json.id}`);
}

async function verifyUpload(form) {
  clearProblem(form);
  const [xml, cert] = [...form.querySelectorAll("input[type=file]")].map((i) => i.files[0]);
  if (!xml || !cert) { showProblem(form, { detail: "choose the BSDF file and its certificate" }); return; }
  // The certificate goes as its text: parsing it here would turn 1.0 into 1 and change what
  // was signed.
  const r = await api("POST", "/console/verify", {
    file: asBase64(await xml.arrayBuffer()),
    certificate: await cert.text(),
  });
  if (!r.ok) { showProblem(form, r.json, r.status); return; }
  const out = document.getElementById("verdict");
  out.replaceChildren();
  const head = document.createElement("p");
  head.className = r.json.ok ? "verdict ok" : "verdict failed";
  head.textContent = r.json.ok
    ? `${xml.name} is the certified file (SHA-256 ${r.json.file_sha256}), signed by key ${r.json.key_id}`
    : `${xml.name} does not match its certificate`;
  out.append(head);
  for (const p of r.json.problems) {
    const li = document.createElement("p");
    li.textContent = p;
    out.append(li);
  }
  out.hidden = false;
}

document.addEventListener("DOMContentLoaded", () => {
  document.addEventListener("click", (ev) => {
    const b = ev.target.closest("button[data-method]");
    if (b && !b.form) { ev.preventDefault(); pressButton(b); }
  });
  document.addEventListener("submit", (ev) => {
    const form = ev.target;
    if (form.dataset.requestFile !== undefined) { ev.preventDefault(); requestFile(form); }
    else if (form.id === "upload") { ev.preventDefault(); upload(form); }
    else if (form.id === "verify") { ev.preventDefault(); verifyUpload(form); }
    else if (form.dataset.method) { ev.preventDefault(); submitForm(form, ev.submitter); }
  });
  for (const c of document.querySelectorAll("canvas[data-scan]")) watchScan(c);
  const picker = document.getElementById("incident-picker");
  if (picker) pickIncidence(picker);
  followLive();
});
