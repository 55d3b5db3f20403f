// proute viewer, plan.js: planning: POST /plan as a job (202, then GET /jobs/{id}), the
// plan's layers, the stage toggles and the side panel; R(v) and R'_ij are read from
// GET /plans/{id}/svg.

import { $, app } from "./state.js";
import { api, ApiError, clear, clearError, describeDetail, fmt, showError, svgEl } from "./dom.js";
import { bbox } from "./geometry.js";
import { drawGrid, makeFrame, pointsAttr, px } from "./frame.js";
import { asRing, drawPolygon } from "./polygon.js";
import { resetCounter, stopTracking } from "./tracking.js";

// ------------------------------------------------------------------ planning
export function readNumber(id, { integer = false, min = -Infinity, max = Infinity, optional = false, label }) {
  const raw = $(id).value.trim();
  if (raw === "") {
    if (optional) return null;
    throw new Error(`${label} is required`);
  }
  const value = Number(raw);
  if (!Number.isFinite(value) || (integer && !Number.isInteger(value)) || value < min || value > max) {
    throw new Error(`${label} must be ${integer ? "an integer" : "a number"} in [${min}, ${max}], got ${raw}`);
  }
  return value;
}

function planRequest() {
  const body = { polygon: app.payload };
  const seed = readNumber("seed", { integer: true, min: 0, max: Number.MAX_SAFE_INTEGER, optional: true, label: "the seed" });
  if (seed !== null) body.seed = seed;
  const goalBias = readNumber("goal-bias", { min: 0, max: 0.999, optional: true, label: "the goal bias" });
  body.rrt = goalBias === null ? {} : { goal_bias: goalBias };
  body.intruder_speed = readNumber("intruder-speed", { min: 1e-6, max: 1e9, label: "the intruder speed" });
  body.refine = { enabled: $("refine").checked };
  body.include = ["trees"]; // the viewer draws every stage's tree
  // issue 18: sent only when > 0, so a point guard's request is unchanged
  const radius = readNumber("robot-radius", { min: 0, max: 1e12, optional: true, label: "the robot radius" });
  if (radius) body.robot_radius = radius;
  return body;
}

export function cancelPlan() {
  if (app.planAbort) app.planAbort.abort();
  // the job runs on the server: cancel it there too (its worker stops within a second)
  if (app.planJob) api("DELETE", `/jobs/${app.planJob}`).catch(() => {});
}

function pause(ms, signal) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(resolve, ms);
    signal.addEventListener("abort", () => {
      clearTimeout(timer);
      reject(new DOMException("aborted", "AbortError"));
    }, { once: true });
  });
}

// How often the job is polled while it runs, and the longest wait for it (the server
// stops any plan at its hard time limit long before).
const JOB_POLL_MS = 250;
const JOB_MAX_WAIT_MS = 3600 * 1000;

function jobError(job) {
  const detail = job.error && job.error.detail;
  const code = detail && typeof detail === "object" ? detail.code : undefined;
  const message = describeDetail(detail) || job.status;
  const status = job.error_status || "failed";
  return new ApiError(`POST /plan (job ${job.job_id}) → ${status}: ${message}${code ? ` [${code}]` : ""}`,
    job.error_status || 0, code);
}

// POST /plan with "Prefer: respond-async" (202 + a job), then GET /jobs/{id} until it
// ends, showing its stage and progress; the plan is then GET /plans/{plan_id}.
async function planAsync(body, signal, onProgress) {
  const accepted = await api("POST", "/plan", body, signal, { Prefer: "respond-async" });
  if (!accepted.job_id) return accepted; // a server without jobs answered the plan itself
  app.planJob = accepted.job_id;
  const deadline = performance.now() + JOB_MAX_WAIT_MS;
  let job = accepted;
  while (performance.now() < deadline) {
    onProgress(job);
    if (job.status === "done") return api("GET", `/plans/${job.plan_id}`, undefined, signal);
    if (job.status === "failed") throw jobError(job);
    if (job.status === "cancelled") throw new DOMException("cancelled", "AbortError");
    await pause(JOB_POLL_MS, signal);
    job = await api("GET", `/jobs/${accepted.job_id}`, undefined, signal);
  }
  throw new ApiError(`job ${accepted.job_id} did not end within ${JOB_MAX_WAIT_MS / 1000} s`, 0, "timeout");
}

export async function runPlan() {
  if (!app.payload) return;
  clearError();
  let body;
  try {
    body = planRequest();
  } catch (err) {
    showError(err.message);
    return;
  }
  stopTracking("idle");
  const controller = new AbortController();
  app.planAbort = controller;
  app.planJob = null;
  const progress = $("progress");
  const bar = $("progress-bar");
  const started = performance.now();
  let stage = "queued";
  progress.hidden = false;
  progress.dataset.state = "running";
  progress.querySelector(".spinner").hidden = false;
  bar.value = 0;
  $("plan-button").disabled = true;
  $("plan-cancel").hidden = false;
  const tick = () => {
    const seconds = ((performance.now() - started) / 1000).toFixed(1);
    $("progress-text").textContent = `${stage} · ${Math.round(bar.value * 100)} % · ${seconds} s`;
  };
  tick();
  const timer = setInterval(tick, 100);
  const onProgress = (job) => {
    bar.value = Math.max(bar.value, Number(job.progress) || 0);
    stage = job.status === "running" && job.stage ? job.stage : job.status;
    progress.dataset.stage = stage;
    tick();
  };
  try {
    const doc = await planAsync(body, controller.signal, onProgress);
    const seconds = (performance.now() - started) / 1000;
    showPlan(doc);
    bar.value = 1;
    progress.dataset.state = "done";
    $("progress-text").textContent = `planned in ${seconds.toFixed(2)} s`;
  } catch (err) {
    progress.dataset.state = "error";
    if (err.name === "AbortError") {
      $("progress-text").textContent = "cancelled";
    } else {
      $("progress-text").textContent = "failed";
      showError(err.message);
    }
  } finally {
    clearInterval(timer);
    if (app.planAbort === controller) {
      app.planAbort = null;
      app.planJob = null;
    }
    progress.querySelector(".spinner").hidden = true;
    $("plan-button").disabled = !app.payload || Boolean(app.drawing);
    $("plan-cancel").hidden = true;
  }
}

export function clearPlanLayers() {
  if (!app.planAbort) $("progress").hidden = true; // a finished plan's "planned in" is stale now
  for (const id of ["layer-stars", "layer-worst-regions", "layer-cuts", "layer-stage-routes", "layer-route",
    "layer-reflex", "layer-reps", "layer-worst", "layer-trails", "layer-tracking"]) {
    clear(id);
  }
  clear("stage-toggles");
  $("layer-note").textContent = "";
  resetCounter();
}

export function setCounts() {
  const view = $("view");
  const count = (sel) => String(view.querySelectorAll(sel).length);
  view.dataset.cuts = count("#layer-cuts .essential-cut");
  view.dataset.routeEdges = count("#layer-route .route-edge");
  view.dataset.representatives = count("#layer-reps .representative");
  view.dataset.starRegions = count("#layer-stars .star-region");
  view.dataset.worstRegions = count("#layer-worst-regions .worst-region");
}

function drawRoute(route, group, edgeClass, withVertices) {
  const vertices = route.vertices || [];
  route.edges.forEach(([a, b], k) => {
    const [p, q] = [px(vertices[a]), px(vertices[b])];
    svgEl("line", { class: edgeClass, "data-edge": k, x1: p[0], y1: p[1], x2: q[0], y2: q[1] }, group);
  });
  if (withVertices) {
    vertices.forEach((v, k) => {
      const [x, y] = px(v);
      svgEl("circle", { class: "route-vertex", "data-vertex": k, cx: x, cy: y, r: 2.5 }, group);
    });
  }
}

function showPlan(doc) {
  app.plan = doc;
  const ring = asRing(doc.polygon, "the plan's polygon");
  app.polygon = ring;
  const [lo, hi] = bbox(ring);
  app.frame = makeFrame(lo, hi);
  clearPlanLayers();
  drawGrid();
  const holes = (doc.holes || []).map((h, k) => asRing(h, `the plan's hole ${k + 1}`));
  drawPolygon(ring, holes);
  const route = doc.route;
  const vertices = route.vertices;

  // reflex_vertices index the outer ring, then the holes (issue 19)
  const corners = ring.concat(...holes);
  const reflex = $("layer-reflex");
  for (const k of doc.reflex_vertices || []) {
    if (!corners[k]) continue;
    const [x, y] = px(corners[k]);
    svgEl("path", { class: "reflex-vertex", "data-vertex": k, d: `M${x},${y - 5} L${x + 5},${y} L${x},${y + 5} L${x - 5},${y} Z` }, reflex);
  }

  const cuts = $("layer-cuts");
  for (const cut of doc.essential_cuts || []) {
    const [a, b] = cut.segment.map((p) => px(p));
    svgEl("line", {
      class: "essential-cut", "data-id": cut.id, "data-reflex-vertex": cut.reflex_vertex, "data-kind": cut.kind,
      x1: a[0], y1: a[1], x2: b[0], y2: b[1],
    }, cuts);
    const label = svgEl("text", { class: "cut-label", x: a[0] + 0.3 * (b[0] - a[0]) + 6, y: a[1] + 0.3 * (b[1] - a[1]) - 4 }, cuts);
    label.textContent = `c${cut.id}`;
  }

  const routeLayer = $("layer-route");
  drawRoute(route, routeLayer, "route-edge", true);
  for (const cut of doc.essential_cuts || []) {
    if (cut.vertex === null || cut.vertex === undefined || !vertices[cut.vertex]) continue;
    const [x, y] = px(vertices[cut.vertex]);
    svgEl("rect", { class: "coverage-point", "data-cut": cut.id, x: x - 4, y: y - 4, width: 8, height: 8 }, routeLayer);
  }

  const reps = $("layer-reps");
  (route.representatives || []).forEach((rep, k) => {
    const p = vertices[rep.vertex];
    if (!p) return;
    const [x, y] = px(p);
    svgEl("circle", { class: "representative", "data-index": k, "data-reflex-vertex": rep.reflex_vertex, cx: x, cy: y, r: 5 }, reps);
    const t = svgEl("text", { class: "vertex-label", x: x + 7, y: y + 14 }, reps);
    t.textContent = `p${k}`;
  });

  const speeds = doc.speeds || {};
  const worst = speeds.worst_pair;
  const worstLayer = $("layer-worst");
  if (worst && route.representatives[worst[0]] && route.representatives[worst[1]]) {
    const [pi, pj] = worst.map((k) => px(vertices[route.representatives[k].vertex]));
    svgEl("line", { class: "worst-link", x1: pi[0], y1: pi[1], x2: pj[0], y2: pj[1] }, worstLayer);
    svgEl("circle", { class: "worst-mark", "data-index": worst[0], cx: pi[0], cy: pi[1], r: 10 }, worstLayer);
    svgEl("circle", { class: "worst-mark", "data-index": worst[1], cx: pj[0], cy: pj[1], r: 10 }, worstLayer);
  }

  buildStageToggles(doc);
  applyLayerToggles();
  fillPanel(doc);
  setCounts();
  $("track-start").disabled = false;
  loadDerivedLayers(doc);
}

function buildStageToggles(doc) {
  const box = clear("stage-toggles");
  const stages = doc.stages || [];
  const last = stages.length ? stages[stages.length - 1].name : null;
  const title = document.createElement("div");
  title.className = "note";
  title.textContent = "trees by stage";
  box.appendChild(title);
  const missing = [];
  for (const stage of stages) {
    const label = document.createElement("label");
    const input = document.createElement("input");
    input.type = "checkbox";
    input.dataset.stage = stage.name;
    input.dataset.testid = `stage-${stage.name}`;
    label.appendChild(input);
    label.append(` ${stage.name} (${stage.vertices} vertices)`);
    if (stage.name === last) {
      input.checked = true;
      input.dataset.layer = "layer-route";
    } else if (stage.route && Array.isArray(stage.route.edges)) {
      const g = svgEl("g", { "data-stage": stage.name, class: "hidden" }, $("layer-stage-routes"));
      drawRoute(stage.route, g, "stage-edge", false);
      input.dataset.stageGroup = stage.name;
    } else {
      input.disabled = true;
      label.classList.add("unavailable");
      label.title = "the plan document stores only the final route";
      missing.push(stage.name);
    }
    input.addEventListener("change", applyLayerToggles);
    box.appendChild(label);
  }
  if (missing.length) {
    const note = document.createElement("div");
    note.className = "note";
    note.textContent = `The plan document stores only the final (${last}) tree; ${missing.join(", ")} are in the stage table.`;
    box.appendChild(note);
  }
}

export function applyLayerToggles() {
  for (const input of document.querySelectorAll("#layer-toggles input[data-layer], #stage-toggles input[data-layer]")) {
    for (const id of input.dataset.layer.split(" ")) $(id).classList.toggle("hidden", !input.checked);
  }
  for (const input of document.querySelectorAll("#stage-toggles input[data-stage-group]")) {
    const g = document.querySelector(`#layer-stage-routes g[data-stage="${CSS.escape(input.dataset.stageGroup)}"]`);
    if (g) g.classList.toggle("hidden", !input.checked);
  }
}

function fillPanel(doc) {
  $("result").hidden = false;
  const speeds = doc.speeds || {};
  $("plan-id").textContent = doc.plan_id;
  $("v-prime").textContent = speeds.bounded === false || speeds.v_prime === null ? "∞ (unbounded)" : fmt(speeds.v_prime);
  $("rho").textContent = speeds.bounded === false || speeds.rho === null ? "∞" : fmt(speeds.rho);
  const reps = doc.route.representatives || [];
  const worst = speeds.worst_pair;
  if (worst) {
    const pair = (speeds.pairs || []).find((p) => p.i === worst[0] && p.j === worst[1]);
    const who = (k) => `p${k}${reps[k] ? ` (reflex vertex ${reps[k].reflex_vertex})` : ""}`;
    let text = `${who(worst[0])} and ${who(worst[1])}`;
    if (pair) text += `: path ${fmt(pair.length)}, D = ${fmt(pair.distance)}`;
    $("worst-pair").textContent = text;
  } else {
    $("worst-pair").textContent = "none";
  }
  const route = doc.route;
  $("route-size").textContent =
    `${route.vertices.length} vertices, ${route.edges.length} edges, ${reps.length} representatives, ` +
    `${(doc.essential_cuts || []).length} essential cuts`;

  const notes = [];
  if (doc.unserved_reflex_vertices && doc.unserved_reflex_vertices.length) {
    notes.push(`reflex vertices the route does not serve: ${doc.unserved_reflex_vertices.join(", ")}`);
  }
  if (doc.guard_start === null && doc.guard_start_reason) notes.push(`no guard start: ${doc.guard_start_reason}`);
  if (doc.refinement && doc.refinement.stop_reason) notes.push(`refinement stopped: ${doc.refinement.stop_reason}`);
  const unguarded = (doc.summary && doc.summary.unguarded) || [];
  if (unguarded.length) {
    notes.push(`unguarded (too narrow for r = ${doc.robot_radius}): ` +
      unguarded.map((u) => `reflex vertex ${u.reflex_vertex}`).join(", "));
  }
  $("result-notes").textContent = notes.join("; ");

  const body = $("stage-table").querySelector("tbody");
  while (body.firstChild) body.removeChild(body.firstChild);
  const stages = doc.stages || [];
  stages.forEach((s, k) => {
    const tr = document.createElement("tr");
    tr.dataset.stage = s.name;
    if (k === stages.length - 1) tr.className = "final";
    for (const v of [s.name, s.vertices, fmt(s.length), s.v_prime === null ? "∞" : fmt(s.v_prime), fmt(s.seconds, 3)]) {
      const td = document.createElement("td");
      td.textContent = String(v);
      tr.appendChild(td);
    }
    body.appendChild(tr);
  });

  const json = $("download-json");
  json.href = `/plans/${encodeURIComponent(doc.plan_id)}`;
  json.download = `${doc.plan_id}.json`;
  const svg = $("download-svg");
  svg.href = `/plans/${encodeURIComponent(doc.plan_id)}/svg`;
  svg.download = `${doc.plan_id}.svg`;
}

// Star regions and R'_ij are not in the plan document: take them from GET /plans/{id}/svg.
// The server maps world to pixels by x' = a + s x, y' = b - s y; the polygon element of its
// picture gives a, b and s, so the regions come back to world coordinates exactly.
async function loadDerivedLayers(doc) {
  if ((doc.holes || []).length) {
    // star regions and R' are the paper's, for simple polygons (issue 19)
    $("layer-note").textContent = "a plan with holes: no star regions (its speed is the pursuit game's)";
    return;
  }
  const note = $("layer-note");
  note.textContent = "loading star regions and R′ regions from the server's SVG…";
  let text;
  try {
    const response = await fetch(`/plans/${encodeURIComponent(doc.plan_id)}/svg`);
    text = await response.text();
    if (!response.ok) {
      let message = text.slice(0, 200);
      try {
        message = describeDetail(JSON.parse(text).detail);
      } catch {
        // not JSON: keep the text
      }
      throw new Error(`GET /plans/${doc.plan_id}/svg → ${response.status}: ${message}`);
    }
  } catch (err) {
    if (app.plan === doc) note.textContent = `star regions and R′ regions unavailable: ${err.message}`;
    return;
  }
  if (app.plan !== doc) return; // another plan was loaded meanwhile
  const picture = new DOMParser().parseFromString(text, "image/svg+xml");
  const outline = picture.querySelector("#polygon");
  if (!outline || picture.querySelector("parsererror")) {
    note.textContent = "star regions and R′ regions unavailable: the server's SVG could not be read";
    return;
  }
  const parse = (el) => el.getAttribute("points").trim().split(/\s+/).map((pair) => pair.split(",").map(Number));
  const pixels = parse(outline);
  const ring = app.polygon;
  const [lo, hi] = bbox(ring);
  const [plo, phi] = bbox(pixels);
  const s = hi[0] > lo[0] ? (phi[0] - plo[0]) / (hi[0] - lo[0]) : (phi[1] - plo[1]) / (hi[1] - lo[1]);
  const a = plo[0] - s * lo[0];
  const b = phi[1] + s * lo[1];
  const toWorld = (q) => [(q[0] - a) / s, (b - q[1]) / s];
  const stars = clear("layer-stars");
  for (const el of picture.querySelectorAll(".star-region")) {
    svgEl("polygon", {
      class: "star-region", "data-reflex-vertex": el.getAttribute("data-reflex-vertex"),
      points: pointsAttr(parse(el).map(toWorld)),
    }, stars);
  }
  const regions = clear("layer-worst-regions");
  for (const el of picture.querySelectorAll(".worst-region")) {
    svgEl("polygon", {
      class: "worst-region", "data-side": el.getAttribute("data-side"),
      points: pointsAttr(parse(el).map(toWorld)),
    }, regions);
  }
  setCounts();
  const view = $("view");
  note.textContent =
    `${view.dataset.starRegions} star regions and ${view.dataset.worstRegions} R′ regions of the worst pair, ` +
    "taken from the server's picture (GET /plans/{id}/svg).";
}
