// The layers: one layer's paths inside the plate outline, coloured by print order, with the
// travel moves between them; a slider picks the layer, drag and wheel pan and zoom.

class LayerView {
  constructor(data) {
    this.layers = data.layers;
    this.outline = data.plate.outline;
    this.stats = data.report.layers || [];
    this.view = new PlaneView(bounds2(data.plate.vertices));
    this.current = 0;
    this.travels = true;
  }
  // Calls visit(start, count, k) for each path of the current layer: its first point's
  // index in `points` (pairs), its number of points and its rank in print order.
  eachPath(visit) {
    const counts = this.layers[this.current].counts;
    let start = 0;
    for (let k = 0; k < counts.length; k++) {
      visit(start, counts[k], k);
      start += counts[k];
    }
  }
  drawTravels(ctx, p) {
    const view = this.view;
    ctx.beginPath();
    let end = null;
    this.eachPath((start, count) => {
      if (end !== null) {
        ctx.moveTo(view.px(p[2 * end]), view.py(p[2 * end + 1]));
        ctx.lineTo(view.px(p[2 * start]), view.py(p[2 * start + 1]));
      }
      end = start + count - 1;
    });
    ctx.strokeStyle = "rgba(110,110,110,0.7)";
    ctx.lineWidth = 0.7;
    ctx.stroke();
  }
  draw(canvas) {
    const { ctx, w, h } = prepareCanvas(canvas);
    const view = this.view;
    view.fit(0, 24, w, h - 60);
    const layer = this.layers[this.current];
    const p = layer.points;
    if (this.travels) this.drawTravels(ctx, p);
    const last = Math.max(1, layer.counts.length - 1);
    ctx.lineWidth = Math.max(0.9, Math.min(8, 0.2 * view.s));
    ctx.lineCap = "round";
    ctx.lineJoin = "round";
    this.eachPath((start, count, k) => {
      ctx.beginPath();
      for (let i = start; i < start + count; i++) ctx.lineTo(view.px(p[2 * i]), view.py(p[2 * i + 1]));
      ctx.strokeStyle = css(orderColor(k / last));
      ctx.stroke();
    });
    drawOutline(ctx, view, this.outline);
    drawScaleBar(ctx, view.s, 16, h - 16);
  }
}

function setUpLayerView(data, redraw) {
  const layers = new LayerView(data);
  const canvas = document.getElementById("layer-canvas");
  const slider = document.getElementById("layer-slider");
  slider.max = String(layers.layers.length);
  slider.addEventListener("input", () => {
    layers.current = Number(slider.value) - 1;
    redraw();
  });
  document.getElementById("layer-travels").addEventListener("change", (e) => {
    layers.travels = e.target.checked;
    redraw();
  });
  document.getElementById("layer-reset").addEventListener("click", () => {
    layers.view.reset();
    redraw();
  });
  interact(canvas, (dx, dy) => {
    layers.view.pan(dx, dy);
    redraw();
  }, (factor, x, y) => {
    layers.view.zoom(factor, x, y);
    redraw();
  });
  drawLegend(document.getElementById("layer-legend"), "print order", (t) => orderColor(t),
    [["first path", "last path"]], "grey: travel moves between paths; black: the plate outline");
  const apply = (params) => {
    const wanted = Number(params.get("layer"));
    if (wanted >= 1 && wanted <= layers.layers.length) layers.current = wanted - 1;
  };
  const draw = () => {
    slider.value = String(layers.current + 1);
    layers.draw(canvas);
    const layer = layers.layers[layers.current];
    const n = layers.layers.length;
    document.getElementById("layer-number").textContent = `${layer.index} of ${n}`;
    document.getElementById("layer-caption").textContent =
      `layer ${layer.index} of ${n} · top at z = ${fmt(layer.z, 2)} mm · ${layer.counts.length} paths`;
    const stats = layers.stats.find((s) => s.index === layer.index);
    const rows = stats ? [["paths", stats.paths], ["printed", `${fmt(stats.print_mm, 0)} mm`],
      ["travel", `${fmt(stats.travel_mm, 0)} mm`], ["retractions", stats.retractions]] : [];
    fillTable(document.getElementById("layer-table"), rows);
  };
  return { apply, draw };
}
