// The 3D view: the target (left, grey) and a predicted shape (right, coloured by its
// distance to the target), under one orbit camera. Drawn on a 2D canvas, farthest face
// first, so it needs no GPU.

const SHAPES = [
  ["simulated", "designed plate"],
  ["simulated_as_printed", "as printed"],
  ["simulated_initial", "θ2 = 0"],
];
const GREY = [205, 205, 200];
// Unit vector towards the light in screen axes (x right, y down, depth away).
const LIGHT = [-0.45, -0.55, -0.7].map((c, _, v) => c / Math.hypot(...v));
const START_CAMERA = { yaw: -0.6, pitch: 0.45, zoom: 1, panX: 0, panY: 0 };

class ShapeView {
  constructor(data) {
    this.faces = data.faces;
    this.target = data.shapes.target;
    this.shapes = {};
    for (const [key] of SHAPES) if (data.shapes[key]) this.shapes[key] = data.shapes[key];
    this.shown = "simulated";
    this.camera = { ...START_CAMERA };
    this.setBounds();
    this.diagonal = Math.hypot(this.size[0], this.size[1], this.size[2]);
  }
  setBounds() {
    const lo = [Infinity, Infinity, Infinity];
    const hi = [-Infinity, -Infinity, -Infinity];
    const t = this.target;
    for (let i = 0; i < t.length; i++) {
      lo[i % 3] = Math.min(lo[i % 3], t[i]);
      hi[i % 3] = Math.max(hi[i % 3], t[i]);
    }
    this.center = lo.map((v, k) => (v + hi[k]) / 2);
    this.size = hi.map((v, k) => v - lo[k]);
  }
  // Per-vertex distance (mm) of shape `key` to the target.
  distances(key) {
    const p = this.shapes[key];
    const t = this.target;
    const d = new Float32Array(t.length / 3);
    for (let i = 0; i < d.length; i++) {
      d[i] = Math.hypot(p[3 * i] - t[3 * i], p[3 * i + 1] - t[3 * i + 1], p[3 * i + 2] - t[3 * i + 2]);
    }
    return d;
  }
  // Screen position and depth of every vertex of `positions` in a panel centred at (cx, cy).
  project(positions, cx, cy, scale) {
    const { yaw, pitch } = this.camera;
    const [cy0, sy0, cp, sp] = [Math.cos(yaw), Math.sin(yaw), Math.cos(pitch), Math.sin(pitch)];
    const out = new Float32Array(positions.length);
    const c = this.center;
    for (let i = 0; i < positions.length; i += 3) {
      const x = positions[i] - c[0], y = positions[i + 1] - c[1], z = positions[i + 2] - c[2];
      const x1 = x * cy0 - y * sy0, y1 = x * sy0 + y * cy0;
      out[i] = cx + scale * x1;
      out[i + 1] = cy - scale * (z * cp + y1 * sp);
      out[i + 2] = y1 * cp - z * sp;
    }
    return out;
  }
  // Fills every face of `positions`, farthest first, in colour faceColor(face) shaded by
  // how squarely it faces the viewer.
  drawMesh(ctx, positions, cx, cy, scale, faceColor) {
    const q = this.project(positions, cx, cy, scale);
    const f = this.faces;
    const n = f.length / 3;
    const depth = new Float32Array(n);
    const order = new Uint32Array(n);
    for (let k = 0; k < n; k++) {
      depth[k] = q[3 * f[3 * k] + 2] + q[3 * f[3 * k + 1] + 2] + q[3 * f[3 * k + 2] + 2];
      order[k] = k;
    }
    order.sort((a, b) => depth[b] - depth[a]);
    ctx.lineWidth = 0.6;
    ctx.lineJoin = "round";
    for (const k of order) {
      const a = 3 * f[3 * k], b = 3 * f[3 * k + 1], c = 3 * f[3 * k + 2];
      const ux = q[b] - q[a], uy = q[b + 1] - q[a + 1], uz = q[b + 2] - q[a + 2];
      const vx = q[c] - q[a], vy = q[c + 1] - q[a + 1], vz = q[c + 2] - q[a + 2];
      // The normal in mm² (screen x and y are in pixels, depth in mm).
      const nx = (uy * vz - uz * vy) / scale, ny = (uz * vx - ux * vz) / scale;
      const nz = (ux * vy - uy * vx) / (scale * scale);
      const len = Math.hypot(nx, ny, nz) || 1;
      // Light from the upper left, in front: either side of a face is lit.
      const light = Math.abs((LIGHT[0] * nx + LIGHT[1] * ny + LIGHT[2] * nz) / len);
      const style = css(faceColor(k), 0.35 + 0.65 * Math.min(1, light));
      fillTriangle(ctx, [q[a], q[a + 1]], [q[b], q[b + 1]], [q[c], q[c + 1]], style);
    }
  }
  draw(canvas) {
    const { ctx, w, h } = prepareCanvas(canvas);
    const cam = this.camera;
    const scale = (cam.zoom * 0.9 * Math.min(w / 2, h)) / this.diagonal;
    const cy = h / 2 + cam.panY;
    this.drawMesh(ctx, this.target, w / 4 + cam.panX, cy, scale, () => GREY);
    const d = this.distances(this.shown);
    const top = d.reduce((m, v) => Math.max(m, v), 0) || 1;
    const f = this.faces;
    const color = (k) => distanceColor((d[f[3 * k]] + d[f[3 * k + 1]] + d[f[3 * k + 2]]) / (3 * top));
    this.drawMesh(ctx, this.shapes[this.shown], (3 * w) / 4 + cam.panX, cy, scale, color);
    ctx.fillStyle = "#ccc";
    ctx.fillRect(w / 2, 0, 1, h);
    drawScaleBar(ctx, scale, 16, h - 16);
    return { top, average: d.reduce((s, v) => s + v, 0) / d.length };
  }
}

function setUpShapeView(data, redraw) {
  const view = new ShapeView(data);
  const canvas = document.getElementById("shape-canvas");
  const choice = document.getElementById("shape-choice");
  for (const [key, label] of SHAPES) {
    if (!view.shapes[key]) continue;
    const item = document.createElement("label");
    const input = document.createElement("input");
    Object.assign(input, { type: "radio", name: "shape", value: key, checked: key === view.shown });
    input.addEventListener("change", () => {
      view.shown = key;
      redraw();
    });
    item.append(input, " " + label);
    choice.appendChild(item);
  }
  const legend = document.getElementById("shape-legend");
  const caption = document.getElementById("shape-caption");
  interact(canvas, (dx, dy, pan) => {
    const cam = view.camera;
    if (pan) {
      cam.panX += dx;
      cam.panY += dy;
    } else {
      cam.yaw += dx * 0.01;
      cam.pitch = Math.max(-1.55, Math.min(1.55, cam.pitch + dy * 0.01));
    }
    redraw();
  }, (factor) => {
    view.camera.zoom *= factor;
    redraw();
  });
  document.getElementById("shape-reset").addEventListener("click", () => {
    view.camera = { ...START_CAMERA };
    redraw();
  });
  const draw = () => {
    const { top, average } = view.draw(canvas);
    const label = SHAPES.find((s) => s[0] === view.shown)[1];
    caption.textContent = `predicted: ${label}`;
    const ticks = [0, 0.25, 0.5, 0.75, 1];
    drawLegend(legend, "distance to the target", distanceColor, [
      ticks.map((t) => `${fmt(t * top, 2)} mm`),
      ticks.map((t) => `${fmt((100 * t * top) / view.diagonal, 2)} %`),
    ], `average ${fmt(average, 2)} mm (${fmt((100 * average) / view.diagonal, 2)} %), ` +
      `farthest ${fmt(top, 2)} mm; % of the target's bounding-box diagonal (${fmt(view.diagonal, 1)} mm)`);
  };
  return { draw };
}
