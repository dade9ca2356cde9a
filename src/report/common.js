"use strict";
// Helpers every view shares: the embedded data, colour maps, canvases, legends, scale bars
// and the pan/zoom of the flat views.

// base64 → typed array. The arrays are little-endian, as is every platform browsers run on.
function decodeBase64(text, Type) {
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  return new Type(bytes.buffer);
}
const f32 = (text) => decodeBase64(text, Float32Array);
const u32 = (text) => decodeBase64(text, Uint32Array);

function lerpStops(stops, t) {
  t = Math.min(1, Math.max(0, t));
  for (let i = 1; i < stops.length; i++) {
    if (t <= stops[i][0] || i === stops.length - 1) {
      const [t0, c0] = stops[i - 1];
      const [t1, c1] = stops[i];
      const u = t1 > t0 ? (t - t0) / (t1 - t0) : 0;
      return [0, 1, 2].map((k) => c0[k] + u * (c1[k] - c0[k]));
    }
  }
  return stops[0][1];
}

// Distance to the target: dark blue (on target) → cyan → green → yellow → red (farthest).
const DISTANCE_STOPS = [
  [0, [35, 50, 170]], [0.25, [20, 150, 225]], [0.5, [40, 185, 80]],
  [0.75, [235, 195, 30]], [1, [205, 30, 30]],
];
const distanceColor = (t) => lerpStops(DISTANCE_STOPS, t);
// θ2: blue (negative) → white → red (positive).
const DIVERGING_STOPS = [[0, [40, 80, 200]], [0.5, [240, 240, 240]], [1, [200, 40, 35]]];
const divergingColor = (t) => lerpStops(DIVERGING_STOPS, t);
// Print order within a layer, as in the layer SVGs: blue (first) → green → red (last).
function orderColor(t) {
  return [255 * t, 60 + 120 * (1 - Math.abs(2 * t - 1)), 255 * (1 - t)];
}
// A line direction (period π) on the hue wheel.
function directionColor(angle) {
  const turn = (((2 * angle) / (2 * Math.PI)) % 1 + 1) % 1;
  return hslToRgb(turn, 0.75, 0.5);
}
function hslToRgb(h, s, l) {
  const a = s * Math.min(l, 1 - l);
  const f = (n) => {
    const k = (n + h * 12) % 12;
    return 255 * (l - a * Math.max(-1, Math.min(k - 3, 9 - k, 1)));
  };
  return [f(0), f(8), f(4)];
}
const css = (c, shade = 1) =>
  `rgb(${Math.round(c[0] * shade)},${Math.round(c[1] * shade)},${Math.round(c[2] * shade)})`;

// Sizes `canvas` to its box at the device's pixel ratio; drawing is in CSS pixels.
function prepareCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const w = Math.max(1, canvas.clientWidth);
  const h = Math.max(1, canvas.clientHeight);
  if (canvas.width !== Math.round(w * ratio) || canvas.height !== Math.round(h * ratio)) {
    canvas.width = Math.round(w * ratio);
    canvas.height = Math.round(h * ratio);
  }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  ctx.clearRect(0, 0, w, h);
  return { ctx, w, h };
}

// A legend: a title, a colour bar of `color(t)` for t in [0, 1], rows of tick labels spread
// under it, and a note.
function drawLegend(element, title, color, rows, note = "") {
  element.textContent = "";
  const head = document.createElement("div");
  head.className = "title";
  head.textContent = title;
  const bar = document.createElement("canvas");
  bar.width = 256;
  bar.height = 1;
  const ctx = bar.getContext("2d");
  for (let i = 0; i < 256; i++) {
    ctx.fillStyle = css(color(i / 255));
    ctx.fillRect(i, 0, 1, 1);
  }
  element.append(head, bar);
  for (const ticks of rows) {
    const labels = document.createElement("div");
    labels.className = "ticks";
    for (const t of ticks) {
      const span = document.createElement("span");
      span.textContent = t;
      labels.appendChild(span);
    }
    element.appendChild(labels);
  }
  if (note) {
    const p = document.createElement("p");
    p.textContent = note;
    element.appendChild(p);
  }
}

// A scale bar of a round length in mm, at the bottom left of a view of `pxPerMm`.
function drawScaleBar(ctx, pxPerMm, x, y) {
  const target = 120 / pxPerMm;
  const power = Math.pow(10, Math.floor(Math.log10(target)));
  const mm = [5, 2, 1].map((m) => m * power).find((m) => m <= target) || power;
  const len = mm * pxPerMm;
  ctx.save();
  ctx.fillStyle = "rgba(255,255,255,0.85)";
  ctx.fillRect(x - 6, y - 22, len + 12, 30);
  ctx.fillStyle = "#111";
  ctx.fillRect(x, y, len, 4);
  ctx.fillRect(x, y - 5, 2, 9);
  ctx.fillRect(x + len - 2, y - 5, 2, 9);
  ctx.font = "12px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.fillText(`${+mm.toPrecision(3)} mm`, x + len / 2, y - 8);
  ctx.restore();
}

// Drag and wheel on `canvas`: onDrag(dx, dy, panning) in CSS px, onZoom(factor, x, y).
function interact(canvas, onDrag, onZoom) {
  let last = null;
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerdown", (e) => {
    last = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button !== 0 };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!last) return;
    onDrag(e.clientX - last.x, e.clientY - last.y, last.pan);
    last.x = e.clientX;
    last.y = e.clientY;
  });
  canvas.addEventListener("pointerup", () => (last = null));
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const box = canvas.getBoundingClientRect();
    onZoom(Math.exp(-e.deltaY * 0.0015), e.clientX - box.left, e.clientY - box.top);
  }, { passive: false });
}

// Plate millimetres (y up) → canvas pixels: x' = ox + s·x, y' = oy − s·y.
class PlaneView {
  constructor(bounds) {
    this.bounds = bounds;
    this.fitted = null;
  }
  // Fits the bounds into the box (x, y, w, h) unless the user moved the view.
  fit(x, y, w, h) {
    const b = this.bounds;
    const s = 0.92 * Math.min(w / (b.x1 - b.x0), h / (b.y1 - b.y0));
    const key = `${x},${y},${w},${h}`;
    if (this.fitted !== key) {
      this.fitted = key;
      this.s = s;
      this.ox = x + w / 2 - (s * (b.x0 + b.x1)) / 2;
      this.oy = y + h / 2 + (s * (b.y0 + b.y1)) / 2;
    }
  }
  reset() {
    this.fitted = null;
  }
  pan(dx, dy) {
    this.ox += dx;
    this.oy += dy;
  }
  zoom(factor, x, y) {
    this.ox = x - (x - this.ox) * factor;
    this.oy = y - (y - this.oy) * factor;
    this.s *= factor;
  }
  px(x) {
    return this.ox + this.s * x;
  }
  py(y) {
    return this.oy - this.s * y;
  }
}

function bounds2(points) {
  const b = { x0: Infinity, y0: Infinity, x1: -Infinity, y1: -Infinity };
  for (let i = 0; i < points.length; i += 2) {
    b.x0 = Math.min(b.x0, points[i]);
    b.x1 = Math.max(b.x1, points[i]);
    b.y0 = Math.min(b.y0, points[i + 1]);
    b.y1 = Math.max(b.y1, points[i + 1]);
  }
  return b;
}

// Fills the triangle of canvas points a, b, c ([x, y]) in `style`, its edges too, so that
// neighbouring triangles leave no seam.
function fillTriangle(ctx, a, b, c, style) {
  ctx.beginPath();
  ctx.moveTo(a[0], a[1]);
  ctx.lineTo(b[0], b[1]);
  ctx.lineTo(c[0], c[1]);
  ctx.closePath();
  ctx.fillStyle = style;
  ctx.strokeStyle = style;
  ctx.fill();
  ctx.stroke();
}

function tracePolygon(ctx, view, loop) {
  ctx.moveTo(view.px(loop[0]), view.py(loop[1]));
  for (let i = 2; i < loop.length; i += 2) ctx.lineTo(view.px(loop[i]), view.py(loop[i + 1]));
  ctx.closePath();
}

// The plate's boundary loops, in pure black (nothing else is: the browser test finds them).
function drawOutline(ctx, view, outline) {
  ctx.beginPath();
  for (const loop of outline) tracePolygon(ctx, view, loop);
  ctx.strokeStyle = "#000";
  ctx.lineWidth = 2;
  ctx.stroke();
}

const fmt = (x, digits = 2) => (Number.isFinite(x) ? x.toFixed(digits) : "–");
