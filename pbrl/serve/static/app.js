// pbrl serve – page logic. Server data reaches the page only through textContent and DOM
// attributes (never innerHTML), so nothing typed by a person is ever interpreted as HTML.
"use strict";

const $ = (id) => document.getElementById(id);
const SVG = "http://www.w3.org/2000/svg";
const COLOURS = ["#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00", "#a65628", "#f781bf", "#999999"];
const KEYS = {ArrowUp: "MoveAhead", ArrowLeft: "RotateLeft", ArrowRight: "RotateRight", Enter: "Done",
              PageUp: "LookUp", w: "LookUp", PageDown: "LookDown", s: "LookDown"};
let STATUS = null;
let demoBusy = false;
let shownQuery = null;

function el(tag, text, cls) {
  const e = document.createElement(tag);
  if (text !== undefined && text !== null) e.textContent = String(text);
  if (cls) e.className = cls;
  return e;
}

function say(text, isError) {
  const m = $("message");
  m.textContent = text || "";
  m.className = isError ? "error" : "info";
}

async function api(method, url, body) {
  const opts = {method, headers: {}};
  if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
  const r = await fetch(url, opts);
  let data = null;
  try { data = await r.json(); } catch (e) { data = {detail: r.statusText}; }
  if (!r.ok) {
    const detail = typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail);
    throw new Error(detail || ("HTTP " + r.status));
  }
  return data;
}

const sleep = (ms) => new Promise((res) => setTimeout(res, ms));

// ------------------------------------------------------------------ drawing
function mapView(map, paths) {
  // The map image spans map.extent = [x0, x1, y0, y1] metres; paths are drawn over it in an SVG.
  const holder = el("div", null, "map");
  const img = el("img");
  img.src = map.url;
  img.alt = "top-down map";
  holder.appendChild(img);
  const [x0, x1, y0, y1] = map.extent;
  const svg = document.createElementNS(SVG, "svg");
  svg.setAttribute("viewBox", `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  svg.setAttribute("preserveAspectRatio", "none");
  paths.forEach((p, i) => {
    if (!p.length) return;
    const line = document.createElementNS(SVG, "polyline");
    line.setAttribute("points", p.map(([x, y]) => `${x},${-y}`).join(" "));
    line.setAttribute("fill", "none");
    line.setAttribute("stroke", COLOURS[i % COLOURS.length]);
    line.setAttribute("stroke-width", "0.08");
    line.setAttribute("class", "path");
    svg.appendChild(line);
    const [ex, ey] = p[p.length - 1];
    const dot = document.createElementNS(SVG, "circle");
    dot.setAttribute("cx", ex); dot.setAttribute("cy", -ey); dot.setAttribute("r", "0.15");
    dot.setAttribute("fill", COLOURS[i % COLOURS.length]);
    svg.appendChild(dot);
  });
  holder.appendChild(svg);
  return holder;
}

function weightsView(target, est, objectives) {
  target.replaceChildren();
  if (!est) { target.appendChild(el("p", "no estimate yet")); return; }
  const table = el("table", null, "weights");
  const names = est.objectives || objectives;
  names.forEach((name, k) => {
    const tr = el("tr");
    tr.appendChild(el("td", name.replace(/_/g, " ")));
    const bar = el("div", null, "bar");
    bar.style.width = Math.round(100 * est.weights[k]) + "%";
    const cell = el("td"); cell.appendChild(bar); tr.appendChild(cell);
    const std = est.std ? " ± " + est.std[k].toFixed(3) : "";
    tr.appendChild(el("td", est.weights[k].toFixed(3) + std, "value"));
    tr.dataset.objective = name;
    table.appendChild(tr);
  });
  target.appendChild(table);
  if (est.method) target.appendChild(el("p", "method: " + est.method + (est.num_queries ? ` · ${est.num_queries} answers` : ""), "small"));
}

function trajectoriesView(target, trajs) {
  target.replaceChildren();
  if (!trajs.length) return;
  target.appendChild(mapView(trajs[0].map, trajs.map((t) => t.path)));
  const strip = el("div", null, "videos");
  trajs.forEach((t, i) => {
    const fig = el("figure");
    const img = el("img", null, "frame video");
    img.src = t.gif;
    img.alt = "trajectory " + (i + 1);
    img.style.borderColor = COLOURS[i % COLOURS.length];
    fig.appendChild(img);
    fig.appendChild(el("figcaption", `${t.steps} steps` + (t.goal ? ` · goal ${t.goal}` : "")));
    strip.appendChild(fig);
  });
  target.appendChild(strip);
}

// ------------------------------------------------------------------ tabs
function showTab(name) {
  document.querySelectorAll(".panel").forEach((p) => { p.hidden = p.id !== name; });
  document.querySelectorAll(".tab").forEach((b) => b.classList.toggle("active", b.dataset.tab === name));
}

// ------------------------------------------------------------------ demonstrate
function showDemo(v) {
  $("demo-frame").src = v.frame;
  const holder = $("demo-map");
  holder.replaceChildren(mapView(v.map, [v.path]));
  $("demo-info").textContent = `step ${v.steps} / ${v.max_steps}` + (v.goal ? ` · find: ${v.goal}` : "") +
    (v.done ? " · episode ended" : "");
  $("demo-info").dataset.steps = v.steps;
  $("demo-finish").disabled = v.steps === 0;
}

async function demoAction(action) {
  if (demoBusy) return;
  demoBusy = true;
  try { showDemo(await api("POST", "/api/demo/step", {action})); say(""); }
  catch (e) { say(e.message, true); }
  finally { demoBusy = false; }
}

async function demoStart() {
  try { showDemo(await api("POST", "/api/demo/reset", {})); say("Episode started: drive with the keys."); }
  catch (e) { say(e.message, true); }
}

async function pollJob(job, bar, text) {
  bar.hidden = false;
  while (true) {
    bar.max = Math.max(job.total, 1); bar.value = job.done;
    if (text) text.textContent = job.status === "queued" ? "queued behind other work…"
                                                         : `${job.done} / ${job.total} ${job.message || ""}`;
    if (job.status !== "running" && job.status !== "queued") break;
    await sleep(400);
    job = await api("GET", "/api/jobs/" + job.id);
  }
  bar.hidden = true;
  if (job.status === "error") throw new Error(job.error);
  return job.result;
}

async function demoFinish() {
  try {
    const r = await api("POST", "/api/demo/finish", {});
    say("Demonstration saved to " + r.file + "; inferring weights…");
    const result = await pollJob(r.job, $("demo-progress"));
    weightsView($("demo-estimate"), result.estimate, STATUS.objectives);
    say("Demonstration saved to " + r.file + "; weights inferred.");
  } catch (e) { say(e.message, true); }
}

// ------------------------------------------------------------------ compare
function showCompare(v) {
  const p = v.progress || {done: 0, total: 0, message: ""};
  $("cmp-progress").max = Math.max(p.total, 1); $("cmp-progress").value = p.done;
  $("cmp-progress-text").textContent = v.status === "generating" ? `${p.done} / ${p.total} rollouts · ${p.message}` : "";
  let s = `${v.num_answers || 0} of at most ${v.num_queries || "?"} answers`;
  if (v.status === "done") s += " · finished: " + v.stop_reason;
  if (v.status === "error") s += " · error: " + v.error;
  if (v.status === "waiting") s += ` · query ${v.query.index + 1}: which group do you prefer?`;
  $("cmp-status").textContent = s;
  $("cmp-status").dataset.status = v.status;
  $("cmp-status").dataset.answers = v.num_answers || 0;
  const ready = v.status === "waiting" && v.query;
  ["ans-left", "ans-right", "ans-skip"].forEach((id) => { $(id).disabled = !ready; });
  if (ready && (!shownQuery || shownQuery !== v.query.index)) {
    shownQuery = v.query.index;
    trajectoriesView($("cmp-left"), v.query.left);
    trajectoriesView($("cmp-right"), v.query.right);
  }
  if (!ready) { shownQuery = null; $("cmp-left").replaceChildren(); $("cmp-right").replaceChildren(); }
  weightsView($("cmp-estimate"), v.estimate, STATUS.objectives);
}

async function pollCompare() {
  while (true) {
    const v = await api("GET", "/api/compare/state");
    showCompare(v);
    if (v.status !== "generating") return v;
    await sleep(400);
  }
}

async function compareStart() {
  try {
    const body = {group_size: Number($("cmp-m").value), num_queries: Number($("cmp-n").value),
                  active: $("cmp-active").checked};
    showCompare(await api("POST", "/api/compare/start", body));
    await pollCompare();
  } catch (e) { say(e.message, true); }
}

async function answer(choice) {
  if (shownQuery === null) return;
  const q = shownQuery;
  ["ans-left", "ans-right", "ans-skip"].forEach((id) => { $(id).disabled = true; });
  try {
    showCompare(await api("POST", "/api/compare/answer", {query: q, choice}));
    say("");
    await pollCompare();
  } catch (e) { say(e.message, true); await pollCompare(); }
}

// ------------------------------------------------------------------ instruct
async function instruct() {
  try {
    const r = await api("POST", "/api/instruct", {instruction: $("instr-text").value});
    weightsView($("instr-estimate"), r.estimate, STATUS.objectives);
    $("instr-rationale").textContent = r.rationale;
    say("");
  } catch (e) { say(e.message, true); }
}

// ------------------------------------------------------------------ behaviour, save, load
async function behaviour() {
  try {
    const job = await api("POST", "/api/behaviour", {source: $("beh-source").value});
    const r = await pollJob(job, $("beh-progress"), $("beh-progress-text"));
    $("beh-progress-text").textContent = "";
    weightsView($("beh-inferred-weights"), {weights: r.weights.inferred, objectives: r.objectives}, r.objectives);
    trajectoriesView($("beh-inferred"), r.inferred);
    trajectoriesView($("beh-uniform"), r.uniform);
    say("");
  } catch (e) { say(e.message, true); }
}

function addFile(text) { $("files").appendChild(el("li", text)); }

async function saveWeights() {
  try {
    const r = await api("POST", "/api/save/weights", {source: $("beh-source").value, name: $("save-name").value});
    addFile("weights saved: " + r.file); say("Weights saved to " + r.file);
  } catch (e) { say(e.message, true); }
}

async function saveSession() {
  try {
    const r = await api("POST", "/api/save/session", {name: $("session-name").value});
    Object.values(r.files).forEach((f) => addFile("session file: " + f));
    say("Session saved: " + Object.values(r.files).join(", "));
  } catch (e) { say(e.message, true); }
}

async function loadSession() {
  try {
    const r = await api("POST", "/api/load/session", {path: $("load-path").value});
    showCompare(r.compare);
    say(`Session ${r.loaded} reloaded: ${r.compare.num_answers} answers, ${r.instructions.length} instructions.`);
    pollCompare();
  } catch (e) { say(e.message, true); }
}

// ------------------------------------------------------------------ start
async function init() {
  document.querySelectorAll(".tab").forEach((b) => b.addEventListener("click", () => showTab(b.dataset.tab)));
  STATUS = await api("GET", "/api/status");
  $("task-line").textContent = `task ${STATUS.task} · objectives: ${STATUS.objectives.join(", ")}` +
    (STATUS.checkpoint ? ` · checkpoint ${STATUS.checkpoint} (step ${STATUS.step})` : "");
  if (STATUS.warning) { $("warning").textContent = STATUS.warning; $("warning").hidden = false; }
  $("cmp-m").value = STATUS.compare.group_size;
  $("cmp-n").value = STATUS.compare.num_queries;
  $("cmp-active").checked = STATUS.compare.active;
  STATUS.actions.forEach((a) => {
    const b = el("button", a);
    b.dataset.action = a;
    b.addEventListener("click", () => demoAction(a));
    $("demo-actions").appendChild(b);
  });
  $("demo-start").addEventListener("click", demoStart);
  $("demo-finish").addEventListener("click", demoFinish);
  $("cmp-start").addEventListener("click", compareStart);
  $("ans-left").addEventListener("click", () => answer("left"));
  $("ans-right").addEventListener("click", () => answer("right"));
  $("ans-skip").addEventListener("click", () => answer("cant_tell"));
  $("instr-go").addEventListener("click", instruct);
  $("beh-go").addEventListener("click", behaviour);
  $("save-weights").addEventListener("click", saveWeights);
  $("save-session").addEventListener("click", saveSession);
  $("load-session").addEventListener("click", loadSession);
  document.addEventListener("keydown", (ev) => {
    if ($("demonstrate").hidden || ["INPUT", "TEXTAREA", "SELECT"].includes(document.activeElement.tagName)) return;
    const action = KEYS[ev.key];
    if (action) { ev.preventDefault(); demoAction(action); }
  });
  showTab("demonstrate");
  document.body.dataset.ready = "1";
}

init().catch((e) => say(e.message, true));
