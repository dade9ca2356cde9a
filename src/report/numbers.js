// The numbers: report.json's summary as a table, the θ2 optimization's objective per
// Gauss-Newton step as a plot, and the command line that reproduces the design.

function fillTable(table, rows) {
  table.textContent = "";
  for (const row of rows) {
    const tr = document.createElement("tr");
    if (row.length === 1) {
      const th = document.createElement("th");
      th.colSpan = 2;
      th.textContent = row[0];
      tr.appendChild(th);
    } else {
      const label = document.createElement("td");
      label.textContent = row[0];
      const value = document.createElement("td");
      value.className = "num";
      value.textContent = String(row[1]);
      tr.append(label, value);
    }
    table.appendChild(tr);
  }
}

const pair = (d) => (d ? `${fmt(d.avg_pct)} / ${fmt(d.max_pct)} %` : "–");

function summaryRows(r) {
  const t = r.timings_s || {};
  const it = r.iterations || {};
  const inv = r.invocation || {};
  const layers = r.layers || [];
  const minutes = (r.print_time_s || 0) / 60;
  return [
    ["target"], ["faces", r.faces], ["vertices", r.vertices],
    ["distance to the target (avg / max of the bbox diagonal)"],
    ["as printed", pair(r.distance_as_printed)], ["designed field", pair(r.distance_optimized)],
    ["θ2 = 0", pair(r.distance_initial)],
    ["robustness (90th percentile)", pair(r.robustness && r.robustness.p90)],
    ["time (s)"], ["flatten", fmt(t.parameterization)], ["simulate θ2 = 0", fmt(t.simulation)],
    ["optimize θ2", fmt(t.optimization)], ["trajectories", fmt(t.trajectories)],
    ["ordering", fmt(t.ordering)], ["G-code", fmt(t.gcode)], ["as printed", fmt(t.as_printed)],
    ["robustness", fmt(t.robustness)], ["total", fmt(t.total)],
    ["iterations"], ["Newton (θ2 = 0)", it.newton_initial], ["Gauss-Newton steps", it.gauss_newton],
    ["worst-vertex passes", it.worst_vertex_passes || 0],
    ["print"], ["layers", layers.length], ["top at", layers.length ? `${fmt(layers[layers.length - 1].z_mm)} mm` : "–"],
    ["filament", `${fmt(r.filament_mm, 0)} mm, ${fmt(r.filament_g, 1)} g`],
    ["print time", `${Math.floor(minutes / 60)} h ${fmt(minutes % 60, 0)} min`],
    ["largest |θ2|", `${fmt(r.theta2_max_rad, 3)} rad (limit ${fmt(r.theta2_limit_rad, 2)})`],
    ["set-up"], ["printer", inv.printer || "–"], ["material", inv.material || "–"],
    ["trajectory plugin", inv.trajectory || "–"], ["ordering plugin", inv.ordering || "–"],
  ];
}

// The steps split into runs: each optimization (one per layer count tried) and each pass.
function convergenceRuns(steps) {
  const runs = [];
  let optimizations = 0, passes = 0;
  for (const s of steps) {
    const run = runs[runs.length - 1];
    if (!run || s.step <= run.steps[run.steps.length - 1].step || s.worst_vertex_pass !== run.pass) {
      const label = s.worst_vertex_pass ? `worst-vertex pass ${++passes}` : `optimization ${++optimizations}`;
      runs.push({ label, pass: s.worst_vertex_pass, steps: [] });
    }
    runs[runs.length - 1].steps.push(s);
  }
  return runs;
}

function drawConvergence(canvas, steps) {
  const { ctx, w, h } = prepareCanvas(canvas);
  const runs = convergenceRuns(steps);
  const values = steps.map((s) => s.objective).filter((v) => v > 0);
  if (!values.length) return runs;
  const lo = Math.floor(Math.log10(Math.min(...values)));
  const hi = Math.max(lo + 1, Math.ceil(Math.log10(Math.max(...values))));
  const box = { x: 60, y: 28, w: w - 80, h: h - 72 };
  const px = (i) => box.x + (box.w * i) / Math.max(1, steps.length - 1);
  const py = (v) => box.y + (box.h * (hi - Math.log10(v))) / (hi - lo);
  ctx.font = "12px system-ui, sans-serif";
  ctx.fillStyle = "#444";
  ctx.strokeStyle = "#ddd";
  for (let e = lo; e <= hi; e++) {
    ctx.beginPath();
    ctx.moveTo(box.x, py(10 ** e));
    ctx.lineTo(box.x + box.w, py(10 ** e));
    ctx.stroke();
    ctx.fillText(`1e${e}`, 8, py(10 ** e) + 4);
  }
  ctx.fillText("objective (log scale)", 8, 14);
  const every = Math.max(1, Math.ceil(steps.length / 10));
  ctx.textAlign = "center";
  for (let i = 0; i < steps.length; i += every) ctx.fillText(String(i + 1), px(i), box.y + box.h + 16);
  ctx.textAlign = "left";
  ctx.fillText("Gauss-Newton step (all runs in order) →", box.x, h - 4);
  let i = 0;
  runs.forEach((run, r) => {
    run.color = css(orderColor(runs.length > 1 ? r / (runs.length - 1) : 0));
    ctx.beginPath();
    for (const s of run.steps) ctx.lineTo(px(i++), py(Math.max(s.objective, 10 ** lo)));
    ctx.strokeStyle = run.color;
    ctx.lineWidth = 2;
    ctx.stroke();
  });
  return runs;
}

function shellQuote(arg) {
  return /^[A-Za-z0-9_./=:,+@%-]+$/.test(arg) ? arg : `'${arg.replace(/'/g, "'\\''")}'`;
}

function setUpNumbersView(data) {
  const r = data.report;
  fillTable(document.getElementById("summary"), summaryRows(r));
  const inv = r.invocation;
  document.getElementById("invocation").textContent = inv
    ? `${inv.command_line.map(shellQuote).join(" ")}\n\nshrink-morph ${inv.version}`
    : "not recorded (a design written before report.html existed)";
  const canvas = document.getElementById("convergence-canvas");
  const note = document.getElementById("convergence-note");
  const draw = () => {
    const steps = r.convergence || [];
    const runs = drawConvergence(canvas, steps);
    note.textContent = steps.length
      ? `Objective per step, log scale: ${runs.map((run) => `${run.label} (${run.steps.length} steps)`).join(", ")}. ` +
        "Colours run from blue (first run) to red (last)."
      : "No Gauss-Newton steps recorded.";
  };
  return { draw };
}
