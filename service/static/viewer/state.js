// proute viewer, state.js: the shared state (one mutable `app` object) and the
// constants.

export const SVG_NS = "http://www.w3.org/2000/svg";
export const VIEW_W = 800;
export const VIEW_H = 600;
export const PAD = 36;
// Tolerance of the intruder's step against v_I * dt (the server allows 1e-6 relative).
export const STEP_FRACTION = 0.999;
export const MAX_TRAIL = 4000;
export const DEFAULT_FRAME = [[0, 0], [20, 15]];

export const $ = (id) => document.getElementById(id);

export const app = {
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
