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
function mapView(map, paths, colourOf) {
  // The map image spans map.extent = [x0, x1, y0, y1] metres; paths are drawn over it in an SVG.
  // Without an image (a recorded house that cannot be regenerated) the paths go on a blank box of its size.
  const holder = el("div", null, "map");
  const colour = (i) => COLOURS[(colourOf ? colourOf(i) : i) % COLOURS.length];
  if (!map.extent) return holder;
  const [x0, x1, y0, y1] = map.extent;
  if (map.url) {
    const img = el("img");
    img.src = map.url;
    img.alt = "top-down map";
    holder.appendChild(img);
  } else {
    holder.classList.add("blank");
    holder.style.aspectRatio = `${x1 - x0} / ${y1 - y0}`;
  }
  const svg = document.createElementNS(SVG, "svg");
  svg.setAttribute("viewBox", `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  svg.setAttribute("preserveAspectRatio", "none");
  paths.forEach((p, i) => {
    if (!p.length) return;
    const line = document.createElementNS(SVG, "polyline");
    line.setAttribute("points", p.map(([x, y]) => `${x},${-y}`).join(" "));
    line.setAttribute("fill", "none");
    line.setAttribute("stroke", colour(i));
    line.setAttribute("stroke-width", "0.08");
    line.setAttribute("class", "path");
    svg.appendChild(line);
    const [ex, ey] = p[p.length - 1];
    const dot = document.createElementNS(SVG, "circle");
    dot.setAttribute("cx", ex); dot.setAttribute("cy", -ey); dot.setAttribute("r", "0.15");
    dot.setAttribute("fill", colour(i));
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
  // One map per house: live rollouts of a query share one episode; a dataset's episodes may not.
  target.replaceChildren();
  if (!trajs.length) return;
  const byMap = new Map();
  trajs.forEach((t, i) => {
    const key = JSON.stringify(t.map);
    if (!byMap.has(key)) byMap.set(key, []);
    byMap.get(key).push(i);
  });
  byMap.forEach((idx) => {
    target.appendChild(mapView(trajs[idx[0]].map, idx.map((i) => trajs[i].path), (j) => idx[j]));
  });
  const strip = el("div", null, "videos");
  trajs.forEach((t, i) => {
    const fig = el("figure");
    if (t.gif) {
      const img = el("img", null, "frame video");
      img.src = t.gif;
      img.alt = "trajectory " + (i + 1);
      img.style.borderColor = COLOURS[i % COLOURS.length];
      fig.appendChild(img);
    } else {
      const none = el("div", "no camera frames in the file: see the path on the map", "frame video none");
      none.style.borderColor = COLOURS[i % COLOURS.length];
      fig.appendChild(none);
    }
    fig.appendChild(el("figcaption", `${t.steps} steps` + (t.goal ? ` · goal ${t.goal}` : "") +
                                     (t.episode ? ` · episode ${t.episode}` : "")));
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
  if (v.source === "dataset") s += ` · labels file ${v.labels_file}` + (v.labels_in_file ? ` (${v.labels_in_file} queries)` : "");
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

// ------------------------------------------------------------------ evaluate
let shownQuestion = null;

async function evalSetup() {
  const r = await api("GET", "/api/evaluate/setup");
  const sel = $("eval-scenario");
  const keep = sel.value;
  sel.replaceChildren();
  r.scenarios.forEach((sc) => {
    const o = el("option", sc.name); o.value = sc.key; o.dataset.description = sc.description; sel.appendChild(o);
  });
  if (keep) sel.value = keep;
  const box = $("eval-methods");
  box.replaceChildren();
  r.methods.forEach((m) => {
    const lab = el("label");
    const cb = el("input"); cb.type = "checkbox"; cb.value = m.name; cb.checked = true; cb.className = "eval-method";
    lab.appendChild(cb); lab.appendChild(document.createTextNode(" " + m.name));
    box.appendChild(lab);
  });
  if (!$("eval-n").value) $("eval-n").value = r.questions;
  showScenarioText();
}

function showScenarioText() {
  const o = $("eval-scenario").selectedOptions[0];
  $("eval-text").textContent = o ? o.dataset.description : "";
}

function winRatesView(rows) {
  const t = $("eval-table");
  t.replaceChildren();
  const head = el("tr");
  ["scenario", "method", "wins", "questions", "win rate"].forEach((h) => head.appendChild(el("th", h)));
  t.appendChild(head);
  rows.forEach((r) => {
    const tr = el("tr");
    tr.dataset.scenario = r.scenario; tr.dataset.method = r.method;
    [r.scenario, r.method, r.wins, r.questions, (100 * r.win_rate).toFixed(1) + " %"].forEach((x) => tr.appendChild(el("td", x)));
    t.appendChild(tr);
  });
}

function showEvaluation(v) {
  const p = v.progress || {done: 0, total: 0, message: ""};
  $("eval-progress").max = Math.max(p.total, 1); $("eval-progress").value = p.done;
  let s = v.status === "idle" ? "not started" : `${v.num_answers} of ${v.num_questions} questions answered`;
  if (v.status === "generating") s += ` · ${p.done} / ${p.total} rollouts`;
  if (v.status === "done") s += " · finished, answers saved to " + v.files.answers;
  if (v.status === "error") s += " · error: " + v.error;
  $("eval-status").textContent = s;
  $("eval-status").dataset.status = v.status;
  $("eval-status").dataset.answers = v.num_answers || 0;
  if (v.scenario) $("eval-question-text").textContent = `${v.scenario.name}: ${v.scenario.description}`;
  const ready = v.status === "waiting" && v.question;
  if (ready && shownQuestion !== v.question.index) {
    shownQuestion = v.question.index;
    const holder = $("eval-options");
    holder.replaceChildren();
    v.question.options.forEach((o, i) => {
      const box = el("div", null, "group option");
      box.appendChild(el("h3", "Behaviour " + o.label));
      const view = el("div");
      trajectoriesView(view, [o]);
      box.appendChild(view);
      const b = el("button", "This one fits best: " + o.label, "pick");
      b.dataset.option = i;
      b.addEventListener("click", () => evalAnswer(i));
      box.appendChild(b);
      holder.appendChild(box);
    });
  }
  if (!ready) { shownQuestion = null; $("eval-options").replaceChildren(); }
  winRatesView(v.win_rates || []);
  $("eval-files").textContent = v.files ? `answers: ${v.files.answers} · win rates: ${v.files.win_rates}` : "";
}

async function pollEvaluation() {
  while (true) {
    const v = await api("GET", "/api/evaluate/state");
    showEvaluation(v);
    if (v.status !== "generating") return v;
    await sleep(400);
  }
}

async function evalStart() {
  try {
    const methods = Array.from(document.querySelectorAll(".eval-method:checked")).map((c) => c.value);
    const body = {scenario: $("eval-scenario").value, methods, questions: Number($("eval-n").value)};
    if ($("eval-evaluator").value.trim()) body.evaluator = $("eval-evaluator").value.trim();
    say("Rolling out the behaviours…");
    showEvaluation(await api("POST", "/api/evaluate/start", body));
    await pollEvaluation();
    say("");
  } catch (e) { say(e.message, true); }
}

async function evalAnswer(option) {
  if (shownQuestion === null) return;
  const q = shownQuestion;
  document.querySelectorAll("#eval-options button.pick").forEach((b) => { b.disabled = true; });
  try {
    showEvaluation(await api("POST", "/api/evaluate/answer", {question: q, option}));
    say("");
    await pollEvaluation();
  } catch (e) { say(e.message, true); await pollEvaluation(); }
}

// ------------------------------------------------------------------ start
async function init() {
  document.querySelectorAll(".tab").forEach((b) => b.addEventListener("click", () => showTab(b.dataset.tab)));
  STATUS = await api("GET", "/api/status");
  $("task-line").textContent = `task ${STATUS.task} · objectives: ${STATUS.objectives.join(", ")}` +
    (STATUS.checkpoint ? ` · checkpoint ${STATUS.checkpoint} (step ${STATUS.step})` : "");
  if (STATUS.warning) { $("warning").textContent = STATUS.warning; $("warning").hidden = false; }
  $("cmp-m").value = (STATUS.dataset && STATUS.dataset.group_size) || STATUS.compare.group_size;
  if (STATUS.dataset) {
    const d = STATUS.dataset;
    $("cmp-title").textContent = `Which group of recorded episodes do you prefer? (${d.name}, ${d.episodes} episodes)`;
    $("cmp-source").textContent = `Labelling the episodes of ${d.name}; every answer is saved at once to ${d.labels_file}` +
      (d.labeller ? ` as labeller ${d.labeller}` : "") + (d.labels_in_file ? ` (it holds ${d.labels_in_file} queries)` : "") +
      ". M = 1 gives pairwise labels.";
    (d.warnings || []).forEach((w) => { $("warning").textContent = ($("warning").textContent + " " + w).trim(); $("warning").hidden = false; });
  }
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
  $("eval-start").addEventListener("click", evalStart);
  $("eval-scenario").addEventListener("change", showScenarioText);
  $("tab-evaluate").addEventListener("click", () => { evalSetup().then(pollEvaluation).catch((e) => say(e.message, true)); });
  document.addEventListener("keydown", (ev) => {
    if ($("demonstrate").hidden || ["INPUT", "TEXTAREA", "SELECT"].includes(document.activeElement.tagName)) return;
    const action = KEYS[ev.key];
    if (action) { ev.preventDefault(); demoAction(action); }
  });
  showTab("demonstrate");
  document.body.dataset.ready = "1";
}

init().catch((e) => say(e.message, true));
