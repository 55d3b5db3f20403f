// proute viewer, polygon.js: polygon input: bundled examples, pasted JSON or GeoJSON,
// drawing by clicks.

import { $, app, DEFAULT_FRAME } from "./state.js";
import { api, clear, clearError, showError, svgEl } from "./dom.js";
import { bbox, checkRing, crossingEdges } from "./geometry.js";
import { drawGrid, eventToView, makeFrame, pointsAttr, px, world } from "./frame.js";
import { cancelPlan, clearPlanLayers, setCounts } from "./plan.js";
import { stopTracking } from "./tracking.js";

// ------------------------------------------------------------------ polygon input
export function asRing(raw, what) {
  if (!Array.isArray(raw)) throw new Error(`${what} must be a list of [x, y] points`);
  const ring = raw.map((p, i) => {
    if (!Array.isArray(p) || p.length !== 2 || !p.every((v) => typeof v === "number" && Number.isFinite(v))) {
      throw new Error(`${what}: point ${i} is not [x, y] with two finite numbers: ${JSON.stringify(p)}`);
    }
    return [p[0], p[1]];
  });
  if (ring.length > 1) {
    const [f, l] = [ring[0], ring[ring.length - 1]];
    if (f[0] === l[0] && f[1] === l[1]) ring.pop(); // closing vertex is optional
  }
  return ring;
}

// {ring, payload}: the outer ring to draw and the polygon to send (holes go to the server,
// which refuses them in words).
function parsePolygon(data) {
  if (data && data.type === "FeatureCollection") {
    const features = data.features || [];
    if (features.length !== 1) throw new Error(`a FeatureCollection must hold exactly one Feature, this one holds ${features.length}`);
    data = features[0];
  }
  if (data && data.type === "Feature") data = data.geometry;
  if (Array.isArray(data)) return { ring: asRing(data, "the polygon"), payload: data };
  if (data && typeof data === "object") {
    if (data.type === "Polygon") {
      if (!Array.isArray(data.coordinates) || !data.coordinates.length) throw new Error("the GeoJSON Polygon has no coordinates");
      return { ring: asRing(data.coordinates[0], "the outer ring"), payload: data };
    }
    if (data.type) throw new Error(`a GeoJSON ${data.type} is not a Polygon`);
    if (Array.isArray(data.vertices)) {
      const holes = Array.isArray(data.holes) ? data.holes : [];
      const payload = holes.length ? { type: "Polygon", coordinates: [data.vertices, ...holes] } : data.vertices;
      return { ring: asRing(data.vertices, "vertices"), payload };
    }
    if (data.polygon !== undefined) return parsePolygon(data.polygon);
  }
  throw new Error('expected a list of [x, y] points, a GeoJSON Polygon or Feature, or {"vertices": [...]}');
}

function setMessage(text, kind) {
  const el = $("polygon-message");
  el.textContent = text;
  el.className = `message ${kind || ""}`;
  el.dataset.kind = kind || "";
}

function setPolygon(ring, payload, source) {
  stopTracking("idle");
  cancelPlan();
  app.polygon = ring;
  app.payload = payload;
  app.source = source;
  app.plan = null;
  const [lo, hi] = bbox(ring);
  app.frame = makeFrame(lo, hi);
  clearPlanLayers();
  drawGrid();
  drawPolygon(ring);
  const check = checkRing(ring);
  if (check.ok) {
    setMessage(`${source}: ${ring.length} vertices, a simple polygon.`, "ok");
  } else {
    setMessage(`${source}: ${check.message}. The server will refuse it (POST /plan answers 422).`, "bad");
  }
  $("polygon-outline").classList.toggle("invalid", !check.ok);
  $("plan-button").disabled = false;
  $("track-start").disabled = true;
  $("result").hidden = true;
  setCounts();
}

export function drawPolygon(ring, holes = []) {
  const g = clear("layer-polygon");
  svgEl("polygon", { id: "polygon-outline", class: "polygon", points: pointsAttr(ring) }, g);
  // issue 19: holes (pillars, furniture) drawn over P in the page's background colour
  holes.forEach((hole, k) => svgEl("polygon", { class: "hole", "data-hole": k, points: pointsAttr(hole) }, g));
}

export async function loadExamples() {
  const select = $("example");
  try {
    app.examples = await api("GET", "/static/examples/index.json");
  } catch (err) {
    showError(`the examples could not be loaded: ${err.message}`);
    return;
  }
  for (const ex of app.examples) {
    const opt = document.createElement("option");
    opt.value = ex.id;
    opt.textContent = ex.name;
    select.appendChild(opt);
  }
  if (app.examples.length && !app.polygon) await loadExample(app.examples[0].id);
}

export async function loadExample(id) {
  clearError();
  const ex = app.examples.find((e) => e.id === id);
  if (!ex) return;
  try {
    const data = await api("GET", `/static/examples/${ex.file}`);
    const { ring, payload } = parsePolygon(data.polygon);
    setPolygon(ring, payload, `example “${ex.name}”`);
    $("polygon-message").dataset.example = ex.id;
  } catch (err) {
    showError(`example ${ex.name}: ${err.message}`);
  }
}

export function usePasted() {
  clearError();
  const text = $("paste").value.trim();
  if (!text) {
    setMessage("paste a polygon first", "bad");
    return;
  }
  let data;
  try {
    data = JSON.parse(text);
  } catch (err) {
    setMessage(`the pasted text is not valid JSON: ${err.message}`, "bad");
    return;
  }
  try {
    const { ring, payload } = parsePolygon(data);
    if (!ring.length) throw new Error("the polygon has no vertices");
    setPolygon(ring, payload, "pasted polygon");
  } catch (err) {
    setMessage(`the pasted polygon: ${err.message}`, "bad");
  }
}

// ------------------------------------------------------------------ drawing by clicks
export function toggleDrawing() {
  if (app.drawing) {
    endDrawing(false);
    return;
  }
  clearError();
  stopTracking("idle");
  cancelPlan();
  app.plan = null;
  clearPlanLayers();
  $("result").hidden = true;
  $("track-start").disabled = true;
  if (!app.frame) app.frame = makeFrame(...DEFAULT_FRAME);
  drawGrid();
  clear("layer-polygon");
  app.drawing = { vertices: [] };
  $("view").classList.add("drawing");
  $("draw-toggle").classList.add("active");
  $("draw-toggle").textContent = "Cancel drawing";
  $("plan-button").disabled = true;
  setMessage("Click in the drawing to add vertices; click the first (green) vertex or Finish to close.", "");
  renderDrawing();
}

export function endDrawing(finish) {
  const drawing = app.drawing;
  app.drawing = null;
  $("view").classList.remove("drawing");
  $("draw-toggle").classList.remove("active");
  $("draw-toggle").textContent = "Draw";
  $("draw-finish").disabled = true;
  $("draw-undo").disabled = true;
  clear("layer-draw");
  if (finish && drawing) {
    setPolygon(drawing.vertices, drawing.vertices.map((p) => [...p]), "drawn polygon");
  } else if (app.polygon) {
    setPolygon(app.polygon, app.payload, app.source);
  } else {
    setMessage("", "");
  }
}

function snap(p) {
  if (!$("draw-snap").checked) return [Number(p[0].toFixed(3)), Number(p[1].toFixed(3))];
  return [Math.round(p[0] * 2) / 2, Math.round(p[1] * 2) / 2];
}

export function onDrawClick(event) {
  const q = eventToView(event);
  const vertices = app.drawing.vertices;
  if (vertices.length >= 3) {
    const first = px(vertices[0]);
    if (Math.hypot(first[0] - q[0], first[1] - q[1]) < 10) {
      endDrawing(true);
      return;
    }
  }
  const p = snap(world(q));
  const last = vertices[vertices.length - 1];
  if (last && last[0] === p[0] && last[1] === p[1]) return;
  vertices.push(p);
  renderDrawing();
}

export function renderDrawing() {
  const g = clear("layer-draw");
  const vertices = app.drawing.vertices;
  const crossings = crossingEdges(vertices, false);
  const bad = new Set(crossings.flat());
  for (let i = 0; i + 1 < vertices.length; i++) {
    const [a, b] = [px(vertices[i]), px(vertices[i + 1])];
    svgEl("line", { class: `draw-edge${bad.has(i) ? " crossing" : ""}`, x1: a[0], y1: a[1], x2: b[0], y2: b[1] }, g);
  }
  if (vertices.length && app.mouse) {
    const [a, b] = [px(vertices[vertices.length - 1]), px(snap(app.mouse))];
    svgEl("line", { class: "draw-preview", x1: a[0], y1: a[1], x2: b[0], y2: b[1] }, g);
  }
  vertices.forEach((v, i) => {
    const [x, y] = px(v);
    svgEl("circle", { class: `draw-vertex${i === 0 ? " first" : ""}`, cx: x, cy: y, r: i === 0 ? 6 : 4 }, g);
  });
  $("draw-finish").disabled = vertices.length < 3;
  $("draw-undo").disabled = vertices.length === 0;
  g.dataset.vertices = String(vertices.length);
  if (crossings.length) {
    const [i, j] = crossings[0];
    setMessage(`${vertices.length} vertices so far: edges ${i} and ${j} cross, so this is not a simple polygon.`, "bad");
  } else if (vertices.length) {
    setMessage(`${vertices.length} vertices so far; click the first (green) vertex or Finish to close.`, "");
  }
}
