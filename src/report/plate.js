// The flat plate: θ1 per face on the hue wheel with ticks along it (left), θ2 per vertex on
// a blue-white-red scale (right), both seen from above with one pan and zoom.

class PlateView {
  constructor(data) {
    this.vertices = data.plate.vertices;
    this.faces = data.faces;
    this.theta1 = data.plate.theta1;
    this.theta2 = data.plate.theta2;
    this.outline = data.plate.outline;
    this.view = new PlaneView(bounds2(this.vertices));
    this.theta2Max = this.theta2.reduce((m, t) => Math.max(m, Math.abs(t)), 0) || 1e-3;
    this.ticks = this.tickFaces();
  }
  centroid(k) {
    const v = this.vertices, f = this.faces;
    let x = 0, y = 0;
    for (let j = 0; j < 3; j++) {
      x += v[2 * f[3 * k + j]] / 3;
      y += v[2 * f[3 * k + j] + 1] / 3;
    }
    return [x, y];
  }
  // One face per cell of a grid of 28 cells across the plate: where θ1's ticks go.
  tickFaces() {
    const b = this.view.bounds;
    this.cell = Math.max(b.x1 - b.x0, b.y1 - b.y0) / 28;
    const seen = new Map();
    for (let k = 0; k < this.faces.length / 3; k++) {
      const [x, y] = this.centroid(k);
      const key = `${Math.floor((x - b.x0) / this.cell)},${Math.floor((y - b.y0) / this.cell)}`;
      if (!seen.has(key)) seen.set(key, k);
    }
    return [...seen.values()];
  }
  fillFaces(ctx, color) {
    const v = this.vertices, f = this.faces, view = this.view;
    ctx.lineWidth = 0.6;
    for (let k = 0; k < f.length / 3; k++) {
      const corner = (j) => [view.px(v[2 * f[3 * k + j]]), view.py(v[2 * f[3 * k + j] + 1])];
      fillTriangle(ctx, corner(0), corner(1), corner(2), css(color(k)));
    }
  }
  drawTicks(ctx) {
    const view = this.view;
    const half = 0.35 * this.cell;
    ctx.beginPath();
    for (const k of this.ticks) {
      const [x, y] = this.centroid(k);
      const dx = half * Math.cos(this.theta1[k]), dy = half * Math.sin(this.theta1[k]);
      ctx.moveTo(view.px(x - dx), view.py(y - dy));
      ctx.lineTo(view.px(x + dx), view.py(y + dy));
    }
    ctx.strokeStyle = "rgba(20,20,20,0.75)";
    ctx.lineWidth = 1.2;
    ctx.stroke();
  }
  draw(canvas) {
    const { ctx, w, h } = prepareCanvas(canvas);
    const half = w / 2;
    this.view.fit(0, 24, half, h - 60);
    const f = this.faces, t2 = this.theta2, m = this.theta2Max;
    const panels = [
      () => {
        this.fillFaces(ctx, (k) => directionColor(this.theta1[k]));
        this.drawTicks(ctx);
      },
      () => this.fillFaces(ctx, (k) =>
        divergingColor(0.5 + (t2[f[3 * k]] + t2[f[3 * k + 1]] + t2[f[3 * k + 2]]) / (6 * m))),
    ];
    panels.forEach((drawPanel, i) => {
      ctx.save();
      ctx.beginPath();
      ctx.rect(i * half, 0, half, h);
      ctx.clip();
      ctx.translate(i * half, 0);
      drawPanel();
      drawOutline(ctx, this.view, this.outline);
      drawScaleBar(ctx, this.view.s, 16, h - 16);
      ctx.restore();
    });
    ctx.fillStyle = "#ccc";
    ctx.fillRect(half, 0, 1, h);
  }
}

function setUpPlateView(data, redraw) {
  const plate = new PlateView(data);
  const canvas = document.getElementById("plate-canvas");
  interact(canvas, (dx, dy) => {
    plate.view.pan(dx, dy);
    redraw();
  }, (factor, x, y) => {
    plate.view.zoom(factor, x % (canvas.clientWidth / 2), y);
    redraw();
  });
  const deg = (r) => `${fmt((r * 180) / Math.PI, 0)}°`;
  drawLegend(document.getElementById("theta1-legend"), "θ1: path direction (from the x axis)",
    (t) => directionColor(t * Math.PI), [[0, 45, 90, 135, 180].map((a) => `${a}°`)],
    "0° and 180° are the same direction: the colour wheel closes.");
  const m = plate.theta2Max;
  drawLegend(document.getElementById("theta2-legend"), "θ2: bottom-to-top turn", divergingColor,
    [[-m, -m / 2, 0, m / 2, m].map(deg)], `largest |θ2| ${deg(m)} (${fmt(m, 3)} rad)`);
  return { draw: () => plate.draw(canvas) };
}
