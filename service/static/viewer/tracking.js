// proute viewer, tracking.js: tracking: a scripted or wandering intruder, one POST /track
// per step, the LOS counter.

import { $, app, MAX_TRAIL, STEP_FRACTION } from "./state.js";
import { api, clear, clearError, showError, sleep, svgEl } from "./dom.js";
import { bbox, interiorPoint, pointInRing, randomGenerator, segmentInside } from "./geometry.js";
import { px } from "./frame.js";
import { readNumber } from "./plan.js";

// ------------------------------------------------------------------ tracking
export function resetCounter() {
  const el = $("los-counter");
  el.dataset.state = "idle";
  el.dataset.steps = "0";
  el.dataset.visible = "0";
  el.dataset.lost = "0";
  el.className = "los";
  el.textContent = app.plan ? "press Start to track" : "no tracking yet";
}

function updateCounter(tr) {
  const el = $("los-counter");
  el.dataset.state = tr.status;
  el.dataset.steps = String(tr.steps);
  el.dataset.visible = String(tr.visible);
  el.dataset.lost = String(tr.lost);
  const share = tr.steps ? ` (${((100 * tr.visible) / tr.steps).toFixed(1)} %)` : "";
  const status = { running: "tracking", done: "done", stopped: "stopped", error: "stopped by an error" }[tr.status] || tr.status;
  el.textContent = `${status}: step ${tr.steps}/${tr.maxSteps} · LOS kept ${tr.visible} · lost ${tr.lost}${share}`;
  el.className = `los ${tr.lastVisible ? "kept" : "lost"}`;
}

function trackingOptions() {
  const dt = readNumber("dt", { min: 1e-4, max: 3600, label: "dt" });
  const guardSpeed = readNumber("guard-speed", { min: 0, max: 1e9, optional: true, label: "the guard speed" });
  const maxSteps = readNumber("max-steps", { integer: true, min: 1, max: 1e6, label: "the number of steps" });
  return { dt, guardSpeed, maxSteps, mode: $("track-mode").value, pace: Number($("pace").value) };
}

function nextWaypoint(tr) {
  const [lo, hi] = bbox(app.polygon);
  for (let k = 0; k < 500; k++) {
    const p = [lo[0] + tr.random() * (hi[0] - lo[0]), lo[1] + tr.random() * (hi[1] - lo[1])];
    if (pointInRing(p, app.polygon)) return p;
  }
  return interiorPoint(app.polygon);
}

// The intruder's next position: toward its target, at most v_I dt, staying inside P
// (the server refuses a jump longer than v_I dt and a point outside P).
function nextIntruder(tr) {
  const from = tr.intruder;
  let target;
  if (tr.mode === "wander") {
    if (!tr.waypoint || Math.hypot(tr.waypoint[0] - from[0], tr.waypoint[1] - from[1]) < 1e-9 || tr.stuck > 2) {
      tr.waypoint = nextWaypoint(tr);
      tr.stuck = 0;
    }
    target = tr.waypoint;
  } else {
    target = app.mouse || from;
  }
  const maxStep = tr.vI * tr.dt * STEP_FRACTION;
  const dx = target[0] - from[0];
  const dy = target[1] - from[1];
  const d = Math.hypot(dx, dy);
  if (d < 1e-12) return from;
  const step = Math.min(d, maxStep);
  const tries = [[(dx / d) * step, (dy / d) * step]];
  // Blocked by a wall: slide along it (one axis at a time), then shorter steps.
  tries.push([Math.sign(dx) * Math.min(Math.abs(dx), maxStep), 0], [0, Math.sign(dy) * Math.min(Math.abs(dy), maxStep)]);
  for (let h = 2; h <= 16; h *= 2) tries.push([(dx / d) * (step / h), (dy / d) * (step / h)]);
  for (const [mx, my] of tries) {
    if (mx === 0 && my === 0) continue;
    const p = [from[0] + mx, from[1] + my];
    if (segmentInside(from, p, app.polygon)) {
      tr.stuck = 0;
      return p;
    }
  }
  tr.stuck = (tr.stuck || 0) + 1;
  return from;
}

function drawTracking(tr, answer) {
  const g = clear("layer-tracking");
  const [gx, gy] = px(answer.guard);
  const [ix, iy] = px(tr.intruder);
  svgEl("line", {
    id: "los-line", class: `los-line ${answer.visible ? "kept" : "lost"}`, "data-visible": answer.visible,
    x1: gx, y1: gy, x2: ix, y2: iy,
  }, g);
  if (answer.target) {
    const [tx, ty] = px(answer.target);
    svgEl("circle", { class: "target", cx: tx, cy: ty, r: 8 }, g);
  }
  const at = (p) => ({ "data-x": p[0], "data-y": p[1] });
  svgEl("circle", { id: "guard", class: "guard", cx: gx, cy: gy, r: 7, ...at(answer.guard) }, g);
  svgEl("rect", { id: "intruder", class: "intruder", x: ix - 6, y: iy - 6, width: 12, height: 12, ...at(tr.intruder) }, g);
  tr.guardTrail.push([gx, gy]);
  tr.intruderTrail.push([ix, iy]);
  if (tr.guardTrail.length > MAX_TRAIL) tr.guardTrail.shift();
  if (tr.intruderTrail.length > MAX_TRAIL) tr.intruderTrail.shift();
  const trails = clear("layer-trails");
  const line = (pts) => pts.map((p) => p.map((v) => v.toFixed(1)).join(",")).join(" ");
  svgEl("polyline", { id: "guard-trail", class: "trail guard-trail", points: line(tr.guardTrail) }, trails);
  svgEl("polyline", { id: "intruder-trail", class: "trail intruder-trail", points: line(tr.intruderTrail) }, trails);
}

export function stopTracking(status = "stopped") {
  const tr = app.tracking;
  if (!tr) return;
  tr.running = false;
  app.tracking = null;
  if (status === "idle") {
    resetCounter();
  } else {
    tr.status = status;
    updateCounter(tr);
  }
  $("track-stop").disabled = true;
  $("track-start").disabled = !app.plan;
}

export async function startTracking() {
  if (!app.plan) return;
  clearError();
  stopTracking("idle");
  let options;
  try {
    options = trackingOptions();
  } catch (err) {
    showError(err.message);
    return;
  }
  const plan = app.plan;
  const seed = Number.isInteger(plan.seed) ? plan.seed : 1;
  const tr = {
    ...options,
    running: true,
    status: "running",
    steps: 0,
    visible: 0,
    lost: 0,
    lastVisible: true,
    state: null,
    intruder: null,
    vI: typeof plan.intruder_speed === "number" ? plan.intruder_speed : 1,
    guardTrail: [],
    intruderTrail: [],
    random: randomGenerator(seed),
    waypoint: null,
    stuck: 0,
  };
  const mouse = app.mouse;
  tr.intruder = options.mode === "mouse" && mouse && pointInRing(mouse, app.polygon) ? mouse : interiorPoint(app.polygon);
  app.tracking = tr;
  $("track-stop").disabled = false;
  $("track-start").disabled = true;
  clear("layer-trails");
  updateCounter(tr);
  const request = (intruder) => ({
    plan_id: plan.plan_id, intruder, dt: tr.dt, state: tr.state, guard_speed: tr.guardSpeed,
  });
  try {
    const first = await api("POST", "/track", request(tr.intruder));
    if (!tr.running) return;
    tr.state = first.state;
    tr.lastVisible = first.visible;
    drawTracking(tr, first);
    while (tr.running && tr.steps < tr.maxSteps) {
      const started = performance.now();
      const next = nextIntruder(tr);
      const answer = await api("POST", "/track", request(next));
      if (!tr.running) return;
      tr.state = answer.state;
      tr.intruder = next;
      tr.steps += 1;
      if (answer.visible) tr.visible += 1;
      else tr.lost += 1;
      tr.lastVisible = answer.visible;
      drawTracking(tr, answer);
      updateCounter(tr);
      const wait = tr.pace * tr.dt * 1000 - (performance.now() - started);
      if (wait > 0) await sleep(wait);
    }
    if (tr.running) stopTracking("done");
  } catch (err) {
    if (app.tracking === tr) stopTracking("error");
    showError(`tracking: ${err.message}`);
  }
}
