// proute viewer, dom.js: DOM and number-formatting helpers, the error banner and the
// API client (fetch).

import { $, SVG_NS } from "./state.js";

// ------------------------------------------------------------------ small helpers
export function svgEl(tag, attrs = {}, parent = null) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (value !== null && value !== undefined) el.setAttribute(key, String(value));
  }
  if (parent) parent.appendChild(el);
  return el;
}

export function clear(id) {
  const el = $(id);
  while (el.firstChild) el.removeChild(el.firstChild);
  return el;
}

export function fmt(value, digits = 4) {
  if (value === null || value === undefined) return "n/a";
  if (!Number.isFinite(value)) return "∞";
  if (value === 0) return "0";
  return Number(value.toPrecision(digits)).toString();
}

export function fmtPoint(p) {
  return `(${fmt(p[0], 4)}, ${fmt(p[1], 4)})`;
}

export const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

// ------------------------------------------------------------------ errors
export class ApiError extends Error {
  constructor(message, status, code) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

export function showError(message) {
  $("error-text").textContent = message;
  $("error").hidden = false;
}

export function clearError() {
  $("error").hidden = true;
  $("error-text").textContent = "";
}

export function describeDetail(detail) {
  if (detail === null || detail === undefined) return "";
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) return detail.map((d) => d.msg || JSON.stringify(d)).join("; ");
  if (typeof detail === "object") return detail.message || JSON.stringify(detail);
  return String(detail);
}

export async function api(method, url, body = undefined, signal = undefined, headers = {}) {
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
