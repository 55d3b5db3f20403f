// proute viewer: load a polygon, plan it (POST /plan), look at the plan, track (POST /track).
//
// Plain modern JavaScript, no dependencies and no build step. Everything drawn comes from
// the plan document, except the star regions R(v) and the worst pair's regions R'_ij, which
// the document does not hold: they are taken from the server's picture (GET
// /plans/{id}/svg), mapped back to world coordinates, rather than recomputed here.
//
// For tests, the drawing <svg id="view"> carries counts of what it drew (data-cuts,
// data-route-edges, data-representatives, data-star-regions, data-worst-regions), and
// #los-counter carries data-steps, data-visible, data-lost and data-state.
"use strict";

(() => {
  const SVG_NS = "http://www.w3.org/2000/svg";
  const VIEW_W = 800;
  const VIEW_H = 600;
  const PAD = 36;
  // Tolerance of the intruder's step against v_I * dt (the server allows 1e-6 relative).
  const STEP_FRACTION = 0.999;
  const MAX_TRAIL = 4000;
  const DEFAULT_FRAME = [[0, 0], [20, 15]];

  const $ = (id) => document.getElementById(id);

  const app = {
    polygon: null, // outer ring, [[x, y], ...] without a closing vertex
    payload: null, // what POST /plan receives (a ring or a GeoJSON Polygon)
    source: "",
    frame: null,
    plan: null,
    drawing: null, // {vertices: [[x, y], ...]} while drawing
    mouse: null, // world position of the cursor over the drawing
    planAbort: null,
    planJob: null, // id of the plan job being waited for (DELETE /jobs/{id} on Cancel)
    tracking: null,
    examples: [],
  };
  window.prouteViewer = app; // for debugging in the browser console

  // ------------------------------------------------------------------ small helpers
  function svgEl(tag, attrs = {}, parent = null) {
    const el = document.createElementNS(SVG_NS, tag);
    for (const [key, value] of Object.entries(attrs)) {
      if (value !== null && value !== undefined) el.setAttribute(key, String(value));
    }
    if (parent) parent.appendChild(el);
    return el;
  }

  function clear(id) {
    const el = $(id);
    while (el.firstChild) el.removeChild(el.firstChild);
    return el;
  }

  function fmt(value, digits = 4) {
    if (value === null || value === undefined) return "n/a";
    if (!Number.isFinite(value)) return "∞";
    if (value === 0) return "0";
    return Number(value.toPrecision(digits)).toString();
  }

  function fmtPoint(p) {
    return `(${fmt(p[0], 4)}, ${fmt(p[1], 4)})`;
  }

  const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

  // ------------------------------------------------------------------ errors
  class ApiError extends Error {
    constructor(message, status, code) {
      super(message);
      this.status = status;
      this.code = code;
    }
  }

  function showError(message) {
    $("error-text").textContent = message;
    $("error").hidden = false;
  }

  function clearError() {
    $("error").hidden = true;
    $("error-text").textContent = "";
  }

  function describeDetail(detail) {
    if (detail === null || detail === undefined) return "";
    if (typeof detail === "string") return detail;
    if (Array.isArray(detail)) return detail.map((d) => d.msg || JSON.stringify(d)).join("; ");
    if (typeof detail === "object") return detail.message || JSON.stringify(detail);
    return String(detail);
  }

  async function api(method, url, body = undefined, signal = undefined, headers = {}) {
    const init = { method, headers: { Accept: "application/json", ...headers }, signal };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    let response;
    try {
      response = await fetch(url, init);
    } catch (err) {
      if (err.name === "AbortError") throw err;
      throw new ApiError(`could not reach the server (${method} ${url}): ${err.message}`, 0, "network");
    }
    const text = await response.text();
    let data = null;
    try {
      data = text ? JSON.parse(text) : null;
    } catch {
      data = null;
    }
    if (!response.ok) {
      const detail = data && data.detail;
      const code = detail && typeof detail === "object" && !Array.isArray(detail) ? detail.code : undefined;
      let message = describeDetail(detail) || text.slice(0, 200) || response.statusText;
      const retry = response.headers.get("Retry-After");
      if (retry) message += ` (retry after ${retry} s)`;
      const label = `${method} ${url.split("?")[0]} → ${response.status}`;
      throw new ApiError(`${label}: ${message}${code ? ` [${code}]` : ""}`, response.status, code);
    }
    if (data === null) throw new ApiError(`${method} ${url}: the answer is not JSON`, response.status);
    return data;
  }

  // ------------------------------------------------------------------ geometry (light)
  function orient(a, b, c) {
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
  }

  function onSegment(a, b, p) {
    return (
      Math.min(a[0], b[0]) <= p[0] && p[0] <= Math.max(a[0], b[0]) &&
      Math.min(a[1], b[1]) <= p[1] && p[1] <= Math.max(a[1], b[1])
    );
  }

  // Whether closed segments ab and cd share a point (touching counts).
  function segmentsMeet(a, b, c, d) {
    const o1 = orient(a, b, c);
    const o2 = orient(a, b, d);
    const o3 = orient(c, d, a);
    const o4 = orient(c, d, b);
    if (((o1 > 0 && o2 < 0) || (o1 < 0 && o2 > 0)) && ((o3 > 0 && o4 < 0) || (o3 < 0 && o4 > 0))) {
      return true;
    }
    return (
      (o1 === 0 && onSegment(a, b, c)) || (o2 === 0 && onSegment(a, b, d)) ||
      (o3 === 0 && onSegment(c, d, a)) || (o4 === 0 && onSegment(c, d, b))
    );
  }

  // Whether open segments ab and cd cross (a proper crossing, not a touch).
  function segmentsCross(a, b, c, d) {
    const o1 = orient(a, b, c);
    const o2 = orient(a, b, d);
    const o3 = orient(c, d, a);
    const o4 = orient(c, d, b);
    return o1 * o2 < 0 && o3 * o4 < 0;
  }

  function crossingPoint(a, b, c, d) {
    const den = (a[0] - b[0]) * (c[1] - d[1]) - (a[1] - b[1]) * (c[0] - d[0]);
    if (den === 0) return c;
    const t = ((a[0] - c[0]) * (c[1] - d[1]) - (a[1] - c[1]) * (c[0] - d[0])) / den;
    return [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
  }

  function signedArea(ring) {
    let s = 0;
    for (let i = 0; i < ring.length; i++) {
      const p = ring[i];
      const q = ring[(i + 1) % ring.length];
      s += p[0] * q[1] - q[0] * p[1];
    }
    return s / 2;
  }

  // Pairs of edges [i, j] of a chain (closed or not) that meet although they are not
  // neighbours, or neighbours that fold back over each other. Edge i joins vertex i to i+1.
  function crossingEdges(vertices, closed) {
    const n = vertices.length;
    const m = closed ? n : n - 1;
    const found = [];
    const edge = (i) => [vertices[i], vertices[(i + 1) % n]];
    for (let i = 0; i < m; i++) {
      for (let j = i + 1; j < m; j++) {
        const [a, b] = edge(i);
        const [c, d] = edge(j);
        const adjacent = j === i + 1 || (closed && i === 0 && j === n - 1);
        if (adjacent) {
          // Neighbours share one vertex; they are bad only when collinear and folding back.
          const shared = j === i + 1 ? b : a;
          const p = j === i + 1 ? a : b;
          const q = j === i + 1 ? d : c;
          if (orient(p, shared, q) === 0 &&
              (p[0] - shared[0]) * (q[0] - shared[0]) + (p[1] - shared[1]) * (q[1] - shared[1]) > 0) {
            found.push([i, j]);
          }
        } else if (segmentsMeet(a, b, c, d)) {
          found.push([i, j]);
        }
      }
    }
    return found;
  }

  // A client-side check of a ring: {ok, message, crossings}. The server has the last word
  // (its 422 is shown too); this is only so that a drawing's problem shows at once.
  function checkRing(ring) {
    if (ring.length < 3) {
      return { ok: false, message: `a polygon needs at least 3 vertices, this one has ${ring.length}`, crossings: [] };
    }
    const seen = new Map();
    for (let i = 0; i < ring.length; i++) {
      const key = `${ring[i][0]},${ring[i][1]}`;
      if (seen.has(key)) {
        return { ok: false, message: `vertices ${seen.get(key)} and ${i} coincide at ${fmtPoint(ring[i])}`, crossings: [] };
      }
      seen.set(key, i);
    }
    const crossings = crossingEdges(ring, true);
    if (crossings.length) {
      const [i, j] = crossings[0];
      const n = ring.length;
      const at = crossingPoint(ring[i], ring[(i + 1) % n], ring[j], ring[(j + 1) % n]);
      const more = crossings.length > 1 ? ` (and ${crossings.length - 1} more pair${crossings.length > 2 ? "s" : ""})` : "";
      return { ok: false, message: `not a simple polygon: edges ${i} and ${j} cross near ${fmtPoint(at)}${more}`, crossings };
    }
    if (Math.abs(signedArea(ring)) === 0) {
      return { ok: false, message: "the polygon has zero area", crossings: [] };
    }
    return { ok: true, message: "", crossings: [] };
  }

  function pointInRing(p, ring) {
    let inside = false;
    for (let i = 0, j = ring.length - 1; i < ring.length; j = i++) {
      const a = ring[i];
      const b = ring[j];
      if ((a[1] > p[1]) !== (b[1] > p[1]) &&
          p[0] < ((b[0] - a[0]) * (p[1] - a[1])) / (b[1] - a[1]) + a[0]) {
        inside = !inside;
      }
    }
    return inside;
  }

  function segmentInside(a, b, ring) {
    if (!pointInRing(b, ring)) return false;
    const mid = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2];
    if (!pointInRing(mid, ring)) return false;
    for (let i = 0; i < ring.length; i++) {
      if (segmentsCross(a, b, ring[i], ring[(i + 1) % ring.length])) return false;
    }
    return true;
  }

  function interiorPoint(ring) {
    const [lo, hi] = bbox(ring);
    const a = Math.abs(signedArea(ring));
    if (a > 0) {
      let cx = 0;
      let cy = 0;
      for (let i = 0; i < ring.length; i++) {
        const p = ring[i];
        const q = ring[(i + 1) % ring.length];
        const f = p[0] * q[1] - q[0] * p[1];
        cx += (p[0] + q[0]) * f;
        cy += (p[1] + q[1]) * f;
      }
      const s = 6 * signedArea(ring);
      const c = [cx / s, cy / s];
      if (pointInRing(c, ring)) return c;
    }
    for (let k = 1; k <= 12; k++) {
      for (let i = 1; i < 2 * k; i += 2) {
        for (let j = 1; j < 2 * k; j += 2) {
          const p = [lo[0] + ((hi[0] - lo[0]) * i) / (2 * k), lo[1] + ((hi[1] - lo[1]) * j) / (2 * k)];
          if (pointInRing(p, ring)) return p;
        }
      }
    }
    return ring[0];
  }

  function bbox(points) {
    const lo = [Infinity, Infinity];
    const hi = [-Infinity, -Infinity];
    for (const p of points) {
      lo[0] = Math.min(lo[0], p[0]);
      lo[1] = Math.min(lo[1], p[1]);
      hi[0] = Math.max(hi[0], p[0]);
      hi[1] = Math.max(hi[1], p[1]);
    }
    return [lo, hi];
  }

  // A seeded generator (mulberry32) for the scripted intruder: same seed, same walk.
  function randomGenerator(seed) {
    let a = seed >>> 0;
    return () => {
      a = (a + 0x6d2b79f5) >>> 0;
      let t = a;
      t = Math.imul(t ^ (t >>> 15), t | 1);
      t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
      return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
    };
  }

  // ------------------------------------------------------------------ world <-> view
  function makeFrame(lo, hi) {
    const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], 1e-9);
    const w = Math.max(hi[0] - lo[0], 1e-3 * span);
    const h = Math.max(hi[1] - lo[1], 1e-3 * span);
    const scale = Math.min((VIEW_W - 2 * PAD) / w, (VIEW_H - 2 * PAD) / h);
    const left = (VIEW_W - w * scale) / 2;
    const top = (VIEW_H - h * scale) / 2;
    return { lo, hi: [lo[0] + w, lo[1] + h], scale, left, top };
  }

  function px(p, frame = app.frame) {
    return [frame.left + (p[0] - frame.lo[0]) * frame.scale, frame.top + (frame.hi[1] - p[1]) * frame.scale];
  }

  function world(q, frame = app.frame) {
    return [frame.lo[0] + (q[0] - frame.left) / frame.scale, frame.hi[1] - (q[1] - frame.top) / frame.scale];
  }

  function pointsAttr(ring) {
    return ring.map((p) => px(p).map((v) => v.toFixed(2)).join(",")).join(" ");
  }

  function eventToView(event) {
    const svg = $("view");
    const pt = svg.createSVGPoint();
    pt.x = event.clientX;
    pt.y = event.clientY;
    const q = pt.matrixTransform(svg.getScreenCTM().inverse());
    return [q.x, q.y];
  }

  // Client (page) coordinates of a world point: for tests that move the mouse to a place.
  app.toClient = (p) => {
    const svg = $("view");
    const q = px(p);
    const pt = svg.createSVGPoint();
    pt.x = q[0];
    pt.y = q[1];
    const r = pt.matrixTransform(svg.getScreenCTM());
    return [r.x, r.y];
  };

  function niceStep(span) {
    const target = span / 12;
    const power = 10 ** Math.floor(Math.log10(target));
    for (const m of [1, 2, 5, 10]) if (m * power >= target) return m * power;
    return 10 * power;
  }

  function drawGrid() {
    const g = clear("layer-grid");
    const [lo0, hi0] = [world([0, VIEW_H]), world([VIEW_W, 0])];
    const step = niceStep(Math.max(hi0[0] - lo0[0], hi0[1] - lo0[1]));
    for (let x = Math.ceil(lo0[0] / step) * step; x <= hi0[0]; x += step) {
      const [X] = px([x, 0]);
      svgEl("line", { class: "grid-line", x1: X, y1: 0, x2: X, y2: VIEW_H }, g);
      svgEl("text", { class: "axis-label", x: X + 2, y: VIEW_H - 4 }, g).textContent = fmt(x, 3);
    }
    for (let y = Math.ceil(lo0[1] / step) * step; y <= hi0[1]; y += step) {
      const [, Y] = px([0, y]);
      svgEl("line", { class: "grid-line", x1: 0, y1: Y, x2: VIEW_W, y2: Y }, g);
      svgEl("text", { class: "axis-label", x: 2, y: Y - 2 }, g).textContent = fmt(y, 3);
    }
  }

  // ------------------------------------------------------------------ polygon input
  function asRing(raw, what) {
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

  function drawPolygon(ring) {
    const g = clear("layer-polygon");
    svgEl("polygon", { id: "polygon-outline", class: "polygon", points: pointsAttr(ring) }, g);
  }

  async function loadExamples() {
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

  async function loadExample(id) {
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

  function usePasted() {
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
  function toggleDrawing() {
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

  function endDrawing(finish) {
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

  function onDrawClick(event) {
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

  function renderDrawing() {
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

  // ------------------------------------------------------------------ planning
  function readNumber(id, { integer = false, min = -Infinity, max = Infinity, optional = false, label }) {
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

  function cancelPlan() {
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

  async function runPlan() {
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

  function clearPlanLayers() {
    if (!app.planAbort) $("progress").hidden = true; // a finished plan's "planned in" is stale now
    for (const id of ["layer-stars", "layer-worst-regions", "layer-cuts", "layer-stage-routes", "layer-route",
      "layer-reflex", "layer-reps", "layer-worst", "layer-trails", "layer-tracking"]) {
      clear(id);
    }
    clear("stage-toggles");
    $("layer-note").textContent = "";
    resetCounter();
  }

  function setCounts() {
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
    drawPolygon(ring);
    const route = doc.route;
    const vertices = route.vertices;

    const reflex = $("layer-reflex");
    for (const k of doc.reflex_vertices || []) {
      const [x, y] = px(ring[k] || doc.polygon[k]);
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

  function applyLayerToggles() {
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

  // ------------------------------------------------------------------ tracking
  function resetCounter() {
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

  function stopTracking(status = "stopped") {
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

  async function startTracking() {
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

  // ------------------------------------------------------------------ wiring
  function onMouseMove(event) {
    if (!app.frame) return;
    app.mouse = world(eventToView(event));
    $("cursor").textContent = `cursor ${fmtPoint(app.mouse)}`;
    if (app.drawing) renderDrawing();
  }

  function init() {
    app.frame = makeFrame(...DEFAULT_FRAME);
    drawGrid();
    $("error-close").addEventListener("click", clearError);
    $("load-example").addEventListener("click", () => loadExample($("example").value));
    $("use-paste").addEventListener("click", usePasted);
    $("draw-toggle").addEventListener("click", toggleDrawing);
    $("draw-finish").addEventListener("click", () => {
      if (app.drawing && app.drawing.vertices.length >= 3) endDrawing(true);
    });
    $("draw-undo").addEventListener("click", () => {
      if (app.drawing) {
        app.drawing.vertices.pop();
        renderDrawing();
      }
    });
    $("plan-button").addEventListener("click", runPlan);
    $("plan-cancel").addEventListener("click", cancelPlan);
    $("track-start").addEventListener("click", startTracking);
    $("track-stop").addEventListener("click", () => stopTracking("stopped"));
    for (const input of document.querySelectorAll("#layer-toggles input")) {
      input.addEventListener("change", applyLayerToggles);
    }
    const view = $("view");
    view.addEventListener("mousemove", onMouseMove);
    view.addEventListener("click", (event) => {
      if (app.drawing) onDrawClick(event);
    });
    document.addEventListener("keydown", (event) => {
      if (event.key === "Escape" && app.drawing) endDrawing(false);
    });
    applyLayerToggles();
    document.body.dataset.ready = "true";
    loadExamples();
  }

  document.addEventListener("DOMContentLoaded", init);
})();
