// Start-up: decode the embedded data, set up the four views, show the one the fragment
// names (#view=shape|plate|layer|numbers, &layer=N) and mark the page ready.

function decodeData(raw) {
  const s = raw.shapes;
  const shapes = {};
  for (const key of Object.keys(s)) if (s[key]) shapes[key] = f32(s[key]);
  return {
    name: raw.name,
    report: raw.report,
    faces: u32(raw.faces),
    shapes,
    plate: {
      vertices: f32(raw.plate.vertices),
      theta1: f32(raw.plate.theta1),
      theta2: f32(raw.plate.theta2),
      outline: raw.plate.outline.map(f32),
    },
    layers: raw.layers.map((l) => ({ index: l.index, z: l.z, points: f32(l.points), counts: u32(l.counts) })),
  };
}

function start() {
  const data = decodeData(JSON.parse(document.getElementById("report-data").textContent));
  const views = {};
  let shown = null;
  let pending = false;
  // One redraw per frame however many events ask for it.
  const redraw = () => {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      views[shown].draw();
    });
  };
  views.shape = setUpShapeView(data, redraw);
  views.plate = setUpPlateView(data, redraw);
  views.layer = setUpLayerView(data, redraw);
  views.numbers = setUpNumbersView(data);
  const show = () => {
    const params = new URLSearchParams(location.hash.slice(1));
    shown = views[params.get("view")] ? params.get("view") : "shape";
    for (const name of Object.keys(views)) {
      document.getElementById(`view-${name}`).hidden = name !== shown;
    }
    for (const a of document.querySelectorAll("#tabs a")) {
      a.classList.toggle("active", a.dataset.view === shown);
    }
    if (views[shown].apply) views[shown].apply(params);
    views[shown].draw();
    // Where the view's canvas is on the page, for whoever checks a picture of it.
    const box = document.querySelector(`#view-${shown} canvas`).getBoundingClientRect();
    document.documentElement.setAttribute("data-box",
      [box.left, box.top, box.right, box.bottom].map((v) => v.toFixed(0)).join(","));
    document.documentElement.setAttribute("data-ready", shown);
    window.reportReady = true;
  };
  window.addEventListener("hashchange", show);
  window.addEventListener("resize", redraw);
  show();
}

try {
  start();
} catch (e) {
  window.reportError(`error: ${e && e.stack ? e.stack : e}`);
}
if (performance.getEntriesByType) {
  for (const entry of performance.getEntriesByType("resource")) {
    window.reportError(`request: ${entry.name}`);
  }
}
