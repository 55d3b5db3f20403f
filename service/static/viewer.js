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
//
// An ES module (<script type="module">, no bundler, no build step): this entry wires the
// page; the parts live in ./viewer/ (state, dom, geometry, frame, polygon, plan, tracking),
// imported by relative URL. The modules import each other in a cycle (polygon <-> plan <->
// tracking): fine for ES modules, since none calls another at load time, only from events.

import { $, app, DEFAULT_FRAME } from "./viewer/state.js";
import { clearError, fmtPoint } from "./viewer/dom.js";
import { drawGrid, eventToView, makeFrame, world } from "./viewer/frame.js";
import {
  endDrawing,
  loadExample,
  loadExamples,
  onDrawClick,
  renderDrawing,
  toggleDrawing,
  usePasted,
} from "./viewer/polygon.js";
import { applyLayerToggles, cancelPlan, runPlan } from "./viewer/plan.js";
import { startTracking, stopTracking } from "./viewer/tracking.js";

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
