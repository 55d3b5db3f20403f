// proute viewer, geometry.js: light polygon geometry for instant feedback before the
// server answers (crossings, orientation, point in ring, seeded random points); the server
// stays the judge.

import { fmtPoint } from "./dom.js";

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
export function crossingEdges(vertices, closed) {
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
export function checkRing(ring) {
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

export function pointInRing(p, ring) {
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

export function segmentInside(a, b, ring) {
  if (!pointInRing(b, ring)) return false;
  const mid = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2];
  if (!pointInRing(mid, ring)) return false;
  for (let i = 0; i < ring.length; i++) {
    if (segmentsCross(a, b, ring[i], ring[(i + 1) % ring.length])) return false;
  }
  return true;
}

export function interiorPoint(ring) {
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

export function bbox(points) {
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
export function randomGenerator(seed) {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}
