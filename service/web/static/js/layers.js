// Draw one layer: closed sections filled even-odd (holes stay empty), open curves dashed.
// Paths carry the result's own coordinates (the y flip is a transform), so what is drawn
// can be read back exactly.

import { svgElement } from "./svg.js";

/** The xy box of every contour of every layer (one frame for all layers). */
export function frameOf(result) {
  let [minX, minY, maxX, maxY] = [Infinity, Infinity, -Infinity, -Infinity];
  for (const layer of result.layers) {
    for (const contour of layer.contours) {
      for (const [x, y] of contour.points) {
        minX = Math.min(minX, x);
        maxX = Math.max(maxX, x);
        minY = Math.min(minY, y);
        maxY = Math.max(maxY, y);
      }
    }
  }
  if (!Number.isFinite(minX)) return { minX: 0, minY: 0, maxX: 1, maxY: 1 };
  return { minX, minY, maxX, maxY };
}

function polyline(points, closed) {
  const body = points.map(([x, y]) => `${x} ${y}`).join("L");
  return `M${body}${closed ? "Z" : ""}`;
}

/** Replace the drawing in `svg` with layer `layer`, framed by `frame`. */
export function drawLayer(svg, layer, frame) {
  const span = Math.max(frame.maxX - frame.minX, frame.maxY - frame.minY) || 1;
  const pad = span * 0.04;
  const width = frame.maxX - frame.minX + 2 * pad;
  const height = frame.maxY - frame.minY + 2 * pad;
  svg.setAttribute("viewBox", `${frame.minX - pad} ${-(frame.maxY + pad)} ${width} ${height}`);
  svg.dataset.layer = String(layer.index);
  svg.replaceChildren();
  const plane = svgElement("g", { transform: "scale(1,-1)" });  // y up, as on the bed
  const closed = layer.contours.filter((contour) => contour.closed);
  const open = layer.contours.filter((contour) => !contour.closed);
  if (closed.length) {
    const d = closed.map((contour) => polyline(contour.points, true)).join("");
    plane.append(svgElement("path", { class: "sections", "fill-rule": "evenodd", d }));
  }
  for (const hole of closed.filter((contour) => contour.hole)) {
    plane.append(svgElement("path", { class: "hole-outline", d: polyline(hole.points, true) }));
  }
  open.forEach((curve, index) => {
    const path = svgElement("path", { class: "open", d: polyline(curve.points, false) });
    path.dataset.index = String(index);
    if (curve.reason) path.append(svgElement("title", {}, curve.reason));
    plane.append(path);
  });
  svg.append(plane);
}

/**
 * Draw a layer's points (the body of GET .../layers/{index}/points) under its sections:
 * one path of zero-length subpaths `M x yh0`, each a round dot. Nothing happens when the
 * drawing shows another layer meanwhile (the points came late). Returns whether it drew.
 */
export function drawPoints(svg, body) {
  const plane = svg.querySelector("g");
  if (!plane || svg.dataset.layer !== String(body.index)) return false;
  plane.querySelector("path.points")?.remove();
  if (!body.points.length) return true;
  const d = body.points.map(([x, y]) => `M${x} ${y}h0`).join("");
  const path = svgElement("path", { class: "points", d });
  path.dataset.count = String(body.count);
  path.dataset.total = String(body.total);
  plane.prepend(path);  // first: under the sections and curves
  return true;
}
