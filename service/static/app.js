// The recon dashboard: jobs, live progress, previews, reports, submit. No build step, no CDN:
// plain DOM calls against the service's own API (/v1/...). Text from the API is only ever set
// as textContent, never parsed as HTML.
"use strict";

const KEY_STORE = "recon.apiKey";
const POLL_MS = 2000;
const STATES = ["QUEUED", "INITIALIZING", "RUNNING", "COMPLETE", "EXECUTOR_ERROR",
  "SYSTEM_ERROR", "CANCELING", "CANCELED"];
const TERMINAL = new Set(["COMPLETE", "EXECUTOR_ERROR", "SYSTEM_ERROR", "CANCELED"]);
const VOLUME_SYSTEMS = new Set(["structured_light"]);

let pollTimer = null;
let objectUrls = [];
let cachedSchema = null;
let cachedSystems = null;

// ---------- small helpers ----------

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [name, value] of Object.entries(attrs)) {
    if (value === null || value === undefined || value === false) continue;
    if (name.startsWith("on")) node.addEventListener(name.slice(2), value);
    else if (name === "text") node.textContent = value;
    else node.setAttribute(name, value === true ? "" : value);
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}

function fmt(value, digits = 4) {
  if (typeof value === "number") {
    if (Number.isInteger(value)) return String(value);
    return Math.abs(value) >= 1e4 || Math.abs(value) < 1e-3 ? value.toExponential(3)
      : value.toPrecision(digits);
  }
  if (value === null || value === undefined) return "—";
  if (typeof value === "object") return JSON.stringify(value);
  return String(value);
}

function trackUrl(url) { objectUrls.push(url); return url; }

function stopPolling() {
  if (pollTimer !== null) clearTimeout(pollTimer);
  pollTimer = null;
}

// ---------- API access with an optional bearer key ----------

class ApiError extends Error {
  constructor(status, detail) { super(detail); this.status = status; this.detail = detail; }
}

function apiKey() { return localStorage.getItem(KEY_STORE); }

async function api(path, options = {}) {
  const headers = new Headers(options.headers || {});
  const key = apiKey();
  if (key) headers.set("Authorization", "Bearer " + key);
  const response = await fetch(path, { ...options, headers });
  if (response.status === 401) {
    const body = await response.json().catch(() => ({}));
    askForKey(body.detail || "this service needs an API key.");
    throw new ApiError(401, body.detail || "an API key is needed");
  }
  if (!response.ok) {
    const body = await response.json().catch(() => ({}));
    throw new ApiError(response.status, body.detail || response.statusText);
  }
  return response;
}

async function apiJson(path, options) { return (await api(path, options)).json(); }

async function apiBlobUrl(path) {
  return trackUrl(URL.createObjectURL(await (await api(path)).blob()));
}

function askForKey(reason) {
  const prompt = document.getElementById("key-prompt");
  prompt.hidden = false;
  document.getElementById("key-error").textContent = apiKey() ? reason : "";
}

function showKeyStatus() {
  const status = document.getElementById("key-status");
  status.replaceChildren();
  if (apiKey()) {
    status.append("using an API key · ",
      el("a", { href: "#", onclick: (e) => { e.preventDefault(); forgetKey(); } },
        "forget it"));
  }
}

function forgetKey() {
  localStorage.removeItem(KEY_STORE);
  showKeyStatus();
  route();
}

document.getElementById("key-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const value = document.getElementById("key-input").value.trim();
  if (!value) return;
  localStorage.setItem(KEY_STORE, value);
  document.getElementById("key-prompt").hidden = true;
  document.getElementById("key-input").value = "";
  showKeyStatus();
  route();
});

async function schema() {
  if (!cachedSchema) cachedSchema = await apiJson("v1/schema");
  return cachedSchema;
}

async function systems() {
  if (!cachedSystems) cachedSystems = await apiJson("v1/systems");
  return cachedSystems;
}

// ---------- plots on a canvas ----------

function linePlot(values, { width = 520, height = 200, logY = false, label = "" } = {}) {
  const canvas = el("canvas", { width, height, "aria-label": label, role: "img" });
  const ctx = canvas.getContext("2d");
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, width, height);
  const ys = values.map((v) => (logY ? Math.log10(Math.max(v, 1e-12)) : v))
    .filter((v) => Number.isFinite(v));
  const margin = { left: 58, right: 10, top: 10, bottom: 24 };
  ctx.strokeStyle = "#d9dee7";
  ctx.strokeRect(margin.left, margin.top, width - margin.left - margin.right,
    height - margin.top - margin.bottom);
  if (ys.length === 0) return canvas;
  let lo = Math.min(...ys), hi = Math.max(...ys);
  if (hi === lo) { hi += 1; lo -= 1; }
  const px = (i) => margin.left + (ys.length === 1 ? 0 : i / (ys.length - 1))
    * (width - margin.left - margin.right);
  const py = (v) => margin.top + (1 - (v - lo) / (hi - lo)) * (height - margin.top - margin.bottom);
  ctx.strokeStyle = "#2456c7";
  ctx.lineWidth = 1.5;
  ctx.beginPath();
  ys.forEach((v, i) => (i === 0 ? ctx.moveTo(px(i), py(v)) : ctx.lineTo(px(i), py(v))));
  ctx.stroke();
  ctx.fillStyle = "#667085";
  ctx.font = "11px sans-serif";
  const tick = (v) => fmt(logY ? Math.pow(10, v) : v, 3);
  ctx.fillText(tick(hi), 4, margin.top + 10);
  ctx.fillText(tick(lo), 4, height - margin.bottom);
  ctx.fillText("0", margin.left, height - 8);
  ctx.fillText(String(ys.length), width - margin.right - 24, height - 8);
  if (label) ctx.fillText(label, margin.left + 8, margin.top + 14);
  return canvas;
}

// ---------- .npy reading (the float32 result.npy the workers write) ----------

function parseNpy(buffer) {
  const bytes = new Uint8Array(buffer);
  const magic = String.fromCharCode(...bytes.slice(1, 6));
  if (bytes[0] !== 0x93 || magic !== "NUMPY") throw new Error("not a .npy file");
  const major = bytes[6];
  const view = new DataView(buffer);
  const headerLength = major === 1 ? view.getUint16(8, true) : view.getUint32(8, true);
  const start = major === 1 ? 10 : 12;
  const header = new TextDecoder().decode(bytes.slice(start, start + headerLength));
  const descr = /'descr':\s*'([^']+)'/.exec(header)[1];
  const shape = /'shape':\s*\(([^)]*)\)/.exec(header)[1].split(",").map((s) => s.trim())
    .filter((s) => s).map(Number);
  if (descr !== "<f4") throw new Error("expected float32 data, got " + descr);
  if (/'fortran_order':\s*True/.test(header)) throw new Error("Fortran order is not read here");
  return { shape, data: new Float32Array(buffer, start + headerLength) };
}

function robustRange(data) {
  const step = Math.max(1, Math.floor(data.length / 20000));
  const sample = [];
  for (let i = 0; i < data.length; i += step) sample.push(data[i]);
  sample.sort((a, b) => a - b);
  const lo = sample[Math.floor(0.005 * (sample.length - 1))];
  const hi = sample[Math.ceil(0.995 * (sample.length - 1))];
  return hi > lo ? [lo, hi] : [lo, lo + 1];
}

function drawSlice(canvas, rows, cols, valueAt, [lo, hi]) {
  canvas.width = cols;
  canvas.height = rows;
  const scale = Math.max(1, Math.floor(256 / Math.max(rows, cols)));
  canvas.style.width = cols * scale + "px";
  canvas.style.height = rows * scale + "px";
  const ctx = canvas.getContext("2d");
  const image = ctx.createImageData(cols, rows);
  for (let r = 0; r < rows; r++) {
    for (let c = 0; c < cols; c++) {
      const v = Math.round(255 * Math.min(1, Math.max(0, (valueAt(r, c) - lo) / (hi - lo))));
      const i = 4 * (r * cols + c);
      image.data[i] = image.data[i + 1] = image.data[i + 2] = v;
      image.data[i + 3] = 255;
    }
  }
  ctx.putImageData(image, 0, 0);
}

function volumeSlices(volume) {
  const [D, H, W] = volume.shape.slice(-3);
  const data = volume.data;
  const range = robustRange(data);
  const at = (d, h, w) => data[(d * H + h) * W + w];
  const views = [
    { name: "depth", size: D, draw: (c, i) => drawSlice(c, H, W, (r, k) => at(i, r, k), range) },
    { name: "row", size: H, draw: (c, i) => drawSlice(c, D, W, (r, k) => at(r, i, k), range) },
    { name: "column", size: W, draw: (c, i) => drawSlice(c, D, H, (r, k) => at(r, k, i), range) },
  ];
  const figures = views.map((v) => {
    const canvas = el("canvas", { class: "slice", "data-axis": v.name });
    const caption = el("figcaption");
    const slider = el("input", { type: "range", min: 0, max: v.size - 1,
      value: Math.floor(v.size / 2), "aria-label": v.name + " slice" });
    const update = () => {
      v.draw(canvas, Number(slider.value));
      slider.style.width = canvas.style.width;
      caption.textContent = `${v.name} ${slider.value} of ${v.size}`;
    };
    slider.addEventListener("input", update);
    update();
    return el("figure", {}, canvas, slider, caption);
  });
  return el("div", { class: "slices" }, figures);
}

// ---------- views ----------

function setNav(name) {
  document.getElementById("nav-jobs").classList.toggle("active", name === "jobs");
  document.getElementById("nav-submit").classList.toggle("active", name === "submit");
}

function showError(view, error) {
  view.replaceChildren(el("p", { class: "error", id: "page-error" }, error.detail || String(error)));
}

async function jobsView(view, params) {
  setNav("jobs");
  const known = await systems();
  const filters = el("form", { class: "filters", id: "filters" },
    el("label", {}, "State", el("select", { name: "state" }, el("option", { value: "" }, "any"),
      STATES.map((s) => el("option", { value: s, selected: params.get("state") === s }, s)))),
    el("label", {}, "System", el("select", { name: "system" }, el("option", { value: "" }, "any"),
      Object.keys(known).map((s) => el("option", { value: s, selected: params.get("system") === s },
        s)))),
    el("label", {}, "Tag", el("input", { name: "tag", value: params.get("tag") || "",
      placeholder: "any" })),
    el("button", { type: "submit" }, "Filter"));
  filters.addEventListener("submit", (event) => {
    event.preventDefault();
    const query = new URLSearchParams();
    for (const [k, v] of new FormData(filters)) if (v) query.set(k, v);
    location.hash = "#/?" + query.toString();
  });
  const body = el("tbody", { id: "jobs-body" });
  const table = el("table", { id: "jobs" },
    el("thead", {}, el("tr", {}, ["Job", "System", "State", "Progress", "Tags", "Created"]
      .map((h) => el("th", {}, h)))), body);
  const more = el("button", { id: "more", hidden: true }, "More");
  const note = el("p", { class: "muted", id: "jobs-note" });
  view.replaceChildren(el("h1", {}, "Jobs"), filters, table, note, more);

  const query = new URLSearchParams();
  for (const k of ["state", "system", "tag"]) if (params.get(k)) query.set(k, params.get(k));
  let pages = 1;
  more.addEventListener("click", () => { pages += 1; refresh(); });

  async function refresh() {
    const jobs = [];
    let token = null;
    for (let page = 0; page < pages; page++) {
      const q = new URLSearchParams(query);
      q.set("limit", "50");
      if (token) q.set("page_token", token);
      const list = await apiJson("v1/jobs?" + q.toString());
      jobs.push(...list.jobs);
      token = list.next_page_token;
      if (!token) break;
    }
    body.replaceChildren(...jobs.map((job) => el("tr", { "data-job": job.id, class: "job-row" },
      el("td", {}, el("a", { href: "#/jobs/" + job.id }, el("code", {}, job.id))),
      el("td", {}, job.system),
      el("td", {}, el("span", { class: "state state-" + job.state }, job.state)),
      el("td", {}, el("progress", { max: 1, value: job.progress }),
        " " + Math.round(100 * job.progress) + "%"),
      el("td", {}, job.tags.join(", ")),
      el("td", {}, job.created_at.replace("T", " ").slice(0, 19)))));
    note.textContent = jobs.length ? "" : "No jobs match.";
    more.hidden = !token;
    if (jobs.some((j) => !TERMINAL.has(j.state))) pollTimer = setTimeout(guard(refresh), POLL_MS);
    else pollTimer = setTimeout(guard(refresh), 3 * POLL_MS);
  }
  await refresh();
}

function guard(fn) {
  const viewAtStart = location.hash;
  return async () => {
    if (location.hash !== viewAtStart) return;
    try { await fn(); } catch (error) { showError(document.getElementById("view"), error); }
  };
}

function modelRows(model) {
  // every choice the engine made, with its reason beside it where the report gives one
  const rows = [];
  for (const [key, value] of Object.entries(model)) {
    if (key.endsWith("_reason") || key === "reason") continue;
    const reason = model[key + "_reason"];
    rows.push(el("tr", {}, el("th", {}, key), el("td", {}, el("code", {}, fmt(value))),
      el("td", { class: "reason" }, reason ? String(reason) : "")));
  }
  if (model.reason) rows.push(el("tr", {}, el("th", {}, "reason"), el("td", {}),
    el("td", { class: "reason" }, String(model.reason))));
  return rows;
}

function reportSection(report) {
  const parts = [el("h2", {}, "Report")];
  parts.push(el("p", { id: "report-summary" },
    `${report.system}: result ${JSON.stringify(report.result_shape)}, ${report.precision}; `
    + `solver ${report.solver.name}, ${report.solver.iterations} iterations, `
    + `${report.solver.stop_reason}; residual ${fmt(report.residual)}.`));
  if (report.finished_early) {
    parts.push(el("p", { class: "error", id: "finished-early" },
      "Finished early on request: the outputs are the iterate reached then."));
  }
  if (report.warnings.length) {
    parts.push(el("ul", { id: "warnings" }, report.warnings.map((w) => el("li", {}, w))));
  }
  parts.push(el("h2", {}, "Model"),
    el("table", { id: "model" }, el("tbody", {}, modelRows(report.model))));
  if (report.metrics) {
    const m = report.metrics;
    parts.push(el("h2", {}, "Against the ground truth"),
      el("table", { id: "metrics" }, el("tbody", {},
        el("tr", {}, el("th", {}, "PSNR"), el("td", { class: "num" },
          m.psnr === null ? "infinite (equal to the ground truth)" : fmt(m.psnr) + " dB")),
        el("tr", {}, el("th", {}, "SSIM"), el("td", { class: "num" }, fmt(m.ssim))),
        el("tr", {}, el("th", {}, "NRMSE"), el("td", { class: "num" }, fmt(m.nrmse))))));
  }
  parts.push(el("h2", {}, "Timings"),
    el("table", { id: "timings" }, el("tbody", {}, Object.entries(report.timings_s).map(([k, v]) =>
      el("tr", {}, el("th", {}, k), el("td", { class: "num" }, fmt(v, 3) + " s"))))));
  if (report.solver.residual_history.length) {
    parts.push(el("h2", {}, "Residual history"),
      el("div", { id: "residual-plot" }, linePlot(report.solver.residual_history,
        { logY: true, label: "||y - Ax|| / ||y|| per iteration (log)" })));
  }
  return parts;
}

async function resultPanel(job, report) {
  const panel = el("div", { class: "panel", id: "result" });
  const shape = report ? report.result_shape : [];
  if (VOLUME_SYSTEMS.has(job.system) && job.outputs.includes("result.npy") && shape.length >= 3) {
    const buffer = await (await api(`v1/jobs/${job.id}/outputs/result.npy`)).arrayBuffer();
    panel.append(el("h2", {}, "Orthogonal slices"), volumeSlices(parseNpy(buffer)));
    return panel;
  }
  if (shape.length === 1 && job.outputs.includes("result.npy")) {
    const buffer = await (await api(`v1/jobs/${job.id}/outputs/result.npy`)).arrayBuffer();
    panel.append(el("h2", {}, "Result"),
      el("div", { id: "series-plot" }, linePlot(Array.from(parseNpy(buffer).data),
        { label: "the recovered series" })));
    return panel;
  }
  const name = job.outputs.includes("preview.gif") ? "preview.gif"
    : job.outputs.includes("preview.png") ? "preview.png" : null;
  if (name) {
    const img = el("img", { id: "preview", alt: "preview of the result (" + name + ")" });
    enlargeWhenLoaded(img);
    img.src = await apiBlobUrl(`v1/jobs/${job.id}/outputs/${name}`);
    panel.append(el("h2", {}, name === "preview.gif" ? "Preview (animated)" : "Preview"), img);
  }
  return panel;
}

function enlargeWhenLoaded(img) {
  // small previews (a 64 x 64 video) are shown at a whole multiple of their size, up to 384 px
  img.addEventListener("load", () => {
    const side = Math.max(img.naturalWidth, img.naturalHeight);
    const scale = Math.max(1, Math.floor(384 / Math.max(side, 1)));
    img.style.width = img.naturalWidth * scale + "px";
  });
}

function downloads(job) {
  return el("ul", { class: "downloads", id: "downloads" }, job.outputs.map((name) =>
    el("li", {}, el("a", { href: "#", "data-name": name, onclick: async (event) => {
      event.preventDefault();
      const link = el("a", { href: await apiBlobUrl(`v1/jobs/${job.id}/outputs/${name}`),
        download: name });
      document.body.append(link);
      link.click();
      link.remove();
    } }, name))));
}

async function jobView(view, jobId) {
  setNav("jobs");
  const header = el("div", { id: "job-header" });
  const actions = el("div", { class: "actions", id: "actions" });
  const live = el("div", { id: "live" });
  const results = el("div", { id: "job-results" });
  const editor = el("div", { id: "reprocess" });
  const message = el("p", { id: "action-message" });
  view.replaceChildren(el("h1", {}, "Job ", el("code", {}, jobId)), header, actions, message,
    live, results, editor);
  let shownFinal = false;
  let shownActionsFor = null;  // the state the buttons were drawn for

  async function act(path, verb) {
    try {
      const status = await apiJson(`v1/jobs/${jobId}/${path}`, { method: "POST" });
      message.className = "ok";
      message.textContent = `${verb}: the job is ${status.state}.`;
    } catch (error) {
      message.className = "error";
      message.textContent = error.detail;
    }
    await refresh();
  }

  async function refresh() {
    // an action refreshes at once: the poll it overtakes must not run a second chain
    if (pollTimer !== null) clearTimeout(pollTimer);
    pollTimer = null;
    const job = await apiJson(`v1/jobs/${jobId}`);
    header.replaceChildren(el("p", {},
      el("span", { class: "state state-" + job.state, id: "job-state" }, job.state), " · ",
      job.system, " · ", el("progress", { max: 1, value: job.progress }),
      ` ${Math.round(100 * job.progress)}%`, job.stage ? ` · stage ${job.stage}` : "",
      " · created ", job.created_at.replace("T", " ").slice(0, 19),
      job.tags.length ? " · tags " + job.tags.join(", ") : "",
      job.parent ? el("span", {}, " · inputs of ", el("a", { href: "#/jobs/" + job.parent },
        el("code", {}, job.parent))) : ""));
    if (job.error) {
      header.append(el("p", { class: "error", id: "job-error" }, `${job.error.title}: ${job.error.detail}`));
    }
    const running = !TERMINAL.has(job.state);
    // redrawn only when the state changes: a button replaced under a press loses the click
    if (shownActionsFor !== job.state) {
      shownActionsFor = job.state;
      actions.replaceChildren(...[
        running ? el("button", { id: "finish", onclick: () => act("finish", "Finish asked"),
          disabled: job.state !== "RUNNING" }, "Finish now") : null,
        running ? el("button", { id: "cancel", class: "danger",
          onclick: () => act("cancel", "Cancel asked") }, "Cancel") : null,
        el("button", { id: "reprocess-open", onclick: () => openReprocess(editor, jobId) },
          "Reprocess with an edited spec")].filter((node) => node !== null));
    }
    if (running) {
      await showLive(live, job);
      if (pollTimer !== null) clearTimeout(pollTimer);  // two refreshes overlapped
      pollTimer = setTimeout(guard(refresh), POLL_MS);
    } else if (!shownFinal) {
      shownFinal = true;
      live.replaceChildren();
      let report = null;
      if (job.outputs.includes("report.json")) {
        report = await apiJson(`v1/jobs/${jobId}/outputs/report.json`);
      }
      const panels = el("div", { class: "panels" }, await resultPanel(job, report));
      results.replaceChildren(panels, el("h2", {}, "Downloads"), downloads(job),
        ...(report ? reportSection(report) : []));
    }
  }
  await refresh();
}

async function showLive(live, job) {
  const info = job.live;
  const parts = [el("h2", {}, "Live")];
  if (!info) {
    parts.push(el("p", { class: "muted" }, "Waiting for the solver's first iterate…"));
  } else {
    parts.push(el("p", { class: "muted", id: "live-note" },
      `iteration ${info.iteration} of the current solve`
      + (info.finish_requested ? " · finishing" : "") + ` · shown ${info.updated_at}`));
    const row = el("div", { class: "panels" });
    if (info.preview) {
      const img = el("img", { id: "live-preview", alt: "the current iterate" });
      enlargeWhenLoaded(img);
      try { img.src = await apiBlobUrl(`v1/jobs/${job.id}/live.png?t=${Date.now()}`); }
      catch (error) { /* the job ended between the status and the picture */ }
      row.append(el("div", { class: "panel" }, img));
    }
    if (info.residual_history.length) {
      row.append(el("div", { class: "panel", id: "live-residual" },
        linePlot(info.residual_history, { logY: true, label: "residual so far (log)" })));
    }
    parts.push(row);
  }
  for (const url of objectUrls.splice(0, Math.max(0, objectUrls.length - 8))) {
    URL.revokeObjectURL(url);
  }
  live.replaceChildren(...parts);
}

async function openReprocess(editor, jobId) {
  const spec = await apiJson(`v1/jobs/${jobId}/spec`);
  const area = el("textarea", { class: "spec", id: "reprocess-spec", spellcheck: "false" });
  area.value = JSON.stringify(spec, null, 2);
  const tags = el("input", { id: "reprocess-tags", placeholder: "tags, comma-separated (optional)" });
  const errors = el("ul", { class: "error", id: "reprocess-errors" });
  const send = el("button", { class: "primary", id: "reprocess-send", onclick: async () => {
    errors.replaceChildren();
    const parsed = await checkedSpec(area.value, errors);
    if (!parsed) return;
    const body = { spec: parsed };
    const tagList = tags.value.split(",").map((t) => t.trim()).filter((t) => t);
    if (tagList.length) body.tags = tagList;
    try {
      const job = await apiJson(`v1/jobs/${jobId}/reprocess`, { method: "POST",
        headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
      location.hash = "#/jobs/" + job.id;
    } catch (error) {
      errors.append(el("li", {}, error.detail));
    }
  } }, "Reprocess");
  editor.replaceChildren(el("h2", {}, "Reprocess on the same inputs"),
    el("p", { class: "muted" }, "The spec as this job ran, defaults filled in; edit and send."),
    area, tags, el("div", { class: "actions" }, send), errors);
}

// ---------- the spec against the service's JSON Schema ----------

function resolve(root, node) {
  while (node && node.$ref) node = root.$defs[node.$ref.split("/").pop()];
  return node;
}

function typeOk(type, value) {
  switch (type) {
    case "object": return value !== null && typeof value === "object" && !Array.isArray(value);
    case "array": return Array.isArray(value);
    case "string": return typeof value === "string";
    case "integer": return Number.isInteger(value);
    case "number": return typeof value === "number" && Number.isFinite(value);
    case "boolean": return typeof value === "boolean";
    case "null": return value === null;
    default: return true;
  }
}

// Errors of `value` against a JSON Schema node: the subset pydantic emits (types, enums,
// const, bounds, lengths, patterns, required and extra properties, items, unions, $ref).
function validate(root, node, value, path, errors) {
  node = resolve(root, node);
  if (!node) return;
  const where = path || "spec";
  if (node.anyOf || node.oneOf) {
    const options = node.anyOf || node.oneOf;
    if (node.discriminator && typeOk("object", value)) {
      const tag = value[node.discriminator.propertyName];
      const ref = node.discriminator.mapping && node.discriminator.mapping[tag];
      if (!ref) {
        errors.push(`${where}.${node.discriminator.propertyName}: must be one of `
          + Object.keys(node.discriminator.mapping || {}).join(", "));
        return;
      }
      validate(root, { $ref: ref }, value, path, errors);
      return;
    }
    const attempts = options.map((option) => {
      const found = [];
      validate(root, option, value, path, found);
      return found;
    });
    if (!attempts.some((found) => found.length === 0)) {
      errors.push(attempts.reduce((a, b) => (a.length <= b.length ? a : b))[0]);
    }
    return;
  }
  if (node.const !== undefined && value !== node.const) {
    errors.push(`${where}: must be ${JSON.stringify(node.const)}`);
    return;
  }
  if (node.enum && !node.enum.some((option) => option === value)) {
    errors.push(`${where}: must be one of ${node.enum.map((v) => JSON.stringify(v)).join(", ")}`);
    return;
  }
  if (node.type) {
    const types = Array.isArray(node.type) ? node.type : [node.type];
    if (!types.some((t) => typeOk(t, value))) {
      errors.push(`${where}: must be ${types.join(" or ")}`);
      return;
    }
  }
  if (typeof value === "number") {
    if (node.minimum !== undefined && value < node.minimum) errors.push(`${where}: must be ≥ ${node.minimum}`);
    if (node.maximum !== undefined && value > node.maximum) errors.push(`${where}: must be ≤ ${node.maximum}`);
    if (node.exclusiveMinimum !== undefined && value <= node.exclusiveMinimum) errors.push(`${where}: must be > ${node.exclusiveMinimum}`);
    if (node.exclusiveMaximum !== undefined && value >= node.exclusiveMaximum) errors.push(`${where}: must be < ${node.exclusiveMaximum}`);
  }
  if (typeof value === "string") {
    if (node.minLength !== undefined && value.length < node.minLength) errors.push(`${where}: at least ${node.minLength} characters`);
    if (node.maxLength !== undefined && value.length > node.maxLength) errors.push(`${where}: at most ${node.maxLength} characters`);
    if (node.pattern && !new RegExp(node.pattern, "u").test(value)) errors.push(`${where}: must match ${node.pattern}`);
  }
  if (Array.isArray(value)) {
    if (node.minItems !== undefined && value.length < node.minItems) errors.push(`${where}: at least ${node.minItems} items`);
    if (node.maxItems !== undefined && value.length > node.maxItems) errors.push(`${where}: at most ${node.maxItems} items`);
    if (node.items) value.forEach((item, i) => validate(root, node.items, item, `${where}[${i}]`, errors));
    if (node.prefixItems) node.prefixItems.forEach((item, i) => validate(root, item, value[i], `${where}[${i}]`, errors));
  }
  if (typeOk("object", value)) {
    const properties = node.properties || {};
    for (const name of node.required || []) {
      if (!(name in value)) errors.push(`${where}.${name}: is required`);
    }
    for (const [name, item] of Object.entries(value)) {
      if (name in properties) validate(root, properties[name], item, `${where}.${name}`, errors);
      else if (node.additionalProperties === false) {
        errors.push(`${where}.${name}: is not an option here; the options are `
          + Object.keys(properties).join(", "));
      } else if (typeof node.additionalProperties === "object") {
        validate(root, node.additionalProperties, item, `${where}.${name}`, errors);
      }
    }
  }
}

async function checkedSpec(text, errorList) {
  let parsed;
  try { parsed = JSON.parse(text); } catch (error) {
    errorList.append(el("li", {}, "the spec is not JSON: " + error.message));
    return null;
  }
  const root = await schema();
  const errors = [];
  validate(root, root, parsed, "", errors);
  const cleaned = errors.map((e) => e.replace(/^\./, ""));
  errorList.replaceChildren(...cleaned.map((e) => el("li", {}, e)));
  return cleaned.length ? null : parsed;
}

function defaultsOf(root, node) {
  node = resolve(root, node);
  const out = {};
  for (const [name, prop] of Object.entries(node.properties || {})) {
    if (prop.default !== undefined) out[name] = prop.default;
    else if (prop.const !== undefined) out[name] = prop.const;
  }
  return out;
}

async function defaultSpec(system) {
  const root = await schema();
  const modelNode = resolve(root, root.properties.model);
  const mapping = modelNode.discriminator ? modelNode.discriminator.mapping : {};
  const model = { system, ...defaultsOf(root, { $ref: mapping[system] }) };
  const spec = { model, recon: defaultsOf(root, root.properties.recon) };
  const top = defaultsOf(root, root);
  if (top.outputs) spec.outputs = top.outputs;
  return spec;
}

async function submitView(view) {
  setNav("submit");
  const known = await systems();
  const names = Object.keys(known);
  const picker = el("select", { id: "submit-system" }, names.map((s) => el("option", { value: s }, s)));
  const roles = el("div", { class: "roles", id: "submit-roles" });
  const area = el("textarea", { class: "spec", id: "submit-spec", spellcheck: "false" });
  const tags = el("input", { id: "submit-tags", placeholder: "tags, comma-separated (optional)" });
  const errors = el("ul", { class: "error", id: "submit-errors" });
  const send = el("button", { class: "primary", id: "submit-send" }, "Submit");

  async function fill() {
    const system = picker.value;
    const info = known[system];
    roles.replaceChildren(...[...info.required_roles, ...info.optional_roles].map((role) => {
      const required = info.required_roles.includes(role);
      const axes = (info.role_axes[role] || []).join(" or ");
      return el("label", {}, el("code", {}, role), required ? " (required)" : " (optional)",
        axes ? el("span", { class: "muted" }, ` axes ${axes} `) : " ",
        el("input", { type: "file", name: role, "data-role": role,
          accept: ".npy,.npz,.mat,.h5,.hdf5,.tif,.tiff,.png,.exr" }));
    }));
    area.value = JSON.stringify(await defaultSpec(system), null, 2);
  }
  picker.addEventListener("change", guard(fill));
  send.addEventListener("click", async () => {
    errors.replaceChildren();
    const parsed = await checkedSpec(area.value, errors);
    if (!parsed) return;
    const info = known[parsed.model.system];
    const form = new FormData();
    form.append("spec", JSON.stringify(parsed));
    const tagList = tags.value.split(",").map((t) => t.trim()).filter((t) => t);
    if (tagList.length) form.append("tags", tagList.join(","));
    const missing = [];
    for (const input of roles.querySelectorAll("input[type=file]")) {
      if (input.files.length) form.append(input.dataset.role, input.files[0], input.files[0].name);
      else if (info && info.required_roles.includes(input.dataset.role)) missing.push(input.dataset.role);
    }
    if (missing.length) {
      errors.append(el("li", {}, "choose a file for " + missing.join(" and ")));
      return;
    }
    try {
      const job = await apiJson("v1/jobs", { method: "POST", body: form });
      location.hash = "#/jobs/" + job.id;
    } catch (error) {
      errors.append(el("li", {}, error.detail));
    }
  });
  view.replaceChildren(el("h1", {}, "Submit a capture"),
    el("label", {}, "System ", picker), roles,
    el("h2", {}, "Spec"),
    el("p", { class: "muted" }, "Filled with the schema's defaults; checked against /v1/schema before it is sent."),
    area, tags, el("div", { class: "actions" }, send), errors);
  await fill();
}

// ---------- routing ----------

async function route() {
  stopPolling();
  for (const url of objectUrls.splice(0)) URL.revokeObjectURL(url);
  const view = document.getElementById("view");
  const hash = location.hash.replace(/^#/, "") || "/";
  const [path, query] = hash.split("?");
  try {
    const job = /^\/jobs\/([A-Za-z0-9_-]+)$/.exec(path);
    if (job) await jobView(view, job[1]);
    else if (path === "/submit") await submitView(view);
    else await jobsView(view, new URLSearchParams(query || ""));
  } catch (error) {
    showError(view, error);
  }
}

window.addEventListener("hashchange", route);
showKeyStatus();
route();
