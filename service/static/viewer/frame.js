// proute viewer, frame.js: world <-> view coordinates of the drawing (<svg id="view">,
// y flipped) and its grid.

import { $, app, PAD, VIEW_H, VIEW_W } from "./state.js";
import { clear, fmt, svgEl } from "./dom.js";

// ------------------------------------------------------------------ world <-> view
export function makeFrame(lo, hi) {
  const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], 1e-9);
  const w = Math.max(hi[0] - lo[0], 1e-3 * span);
  const h = Math.max(hi[1] - lo[1], 1e-3 * span);
  const scale = Math.min((VIEW_W - 2 * PAD) / w, (VIEW_H - 2 * PAD) / h);
  const left = (VIEW_W - w * scale) / 2;
  const top = (VIEW_H - h * scale) / 2;
  return { lo, hi: [lo[0] + w, lo[1] + h], scale, left, top };
}

export function px(p, frame = app.frame) {
  return [frame.left + (p[0] - frame.lo[0]) * frame.scale, frame.top + (frame.hi[1] - p[1]) * frame.scale];
}

export function world(q, frame = app.frame) {
  return [frame.lo[0] + (q[0] - frame.left) / frame.scale, frame.hi[1] - (q[1] - frame.top) / frame.scale];
}

export function pointsAttr(ring) {
  return ring.map((p) => px(p).map((v) => v.toFixed(2)).join(",")).join(" ");
}

export function eventToView(event) {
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

export function drawGrid() {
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
