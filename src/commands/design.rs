//! `shrink-morph design`: the command line of [`shrink_morph::design`]. Maps the flags to a
//! [`DesignConfig`], shows progress, writes the files of CONTRACT.md and prints the summary.
//!
//! Everything is computed before anything is written, and every file is written atomically,
//! so a failing run leaves no half-written output.

use super::args::DesignArgs;
use crate::commands::progress::Progress;
use indicatif::ProgressBar;
use shrink_morph::design::{
    self, GaussNewtonStep, Observer, OptimizationTimings, Phase, Stage, Warning, WorstVertexPass,
};
use shrink_morph::formats::report::{ConvergenceStep, Distance};
use shrink_morph::formats::Report;
use shrink_morph::profiles::{load_printer, GcodeFormat};
use shrink_morph::{Error, Result};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The command line's view of a design run: a spinner per phase with the current step, and
/// under `SHRINK_MORPH_VERBOSE` a line per Gauss-Newton step, optimization and pass. It
/// also keeps every step for `report.json`'s convergence history.
pub struct CliObserver {
    progress: Progress,
    verbose: bool,
    spinner: RefCell<Option<ProgressBar>>,
    steps: RefCell<Vec<ConvergenceStep>>,
}

impl CliObserver {
    /// Shows `progress`' spinners; verbose lines when `SHRINK_MORPH_VERBOSE` is set.
    pub fn new(progress: Progress) -> Self {
        CliObserver {
            progress,
            verbose: std::env::var_os("SHRINK_MORPH_VERBOSE").is_some(),
            spinner: RefCell::new(None),
            steps: RefCell::new(Vec::new()),
        }
    }

    /// The Gauss-Newton steps seen so far, in order; the record starts empty again.
    pub fn take_convergence(&self) -> Vec<ConvergenceStep> {
        self.steps.take()
    }

    fn message(&self, message: String) {
        if let Some(spinner) = self.spinner.borrow().as_ref() {
            spinner.set_message(message);
        }
    }
}

impl Observer for CliObserver {
    fn phase_started(&self, phase: Phase) {
        *self.spinner.borrow_mut() = Some(self.progress.spinner(phase.name()));
    }

    fn phase_finished(&self, _phase: Phase) {
        if let Some(spinner) = self.spinner.borrow_mut().take() {
            spinner.finish_and_clear();
        }
    }

    fn gauss_newton_step(&self, s: &GaussNewtonStep) {
        let prefix = match s.stage {
            Stage::Optimization => "",
            Stage::WorstVertexPass => "worst-vertex pass: ",
        };
        let (i, f, dec) = (s.step.step, s.step.objective, s.step.decrement);
        self.steps.borrow_mut().push(ConvergenceStep {
            worst_vertex_pass: s.stage == Stage::WorstVertexPass,
            step: i,
            objective: f,
            decrement: dec,
            elapsed_s: s.elapsed_s,
        });
        if self.verbose {
            eprintln!(
                "{prefix}gauss-newton step {i}: objective {f:.6e}, decrement {dec:.3e}, step size {}, {:.2} s",
                s.step.step_length, s.elapsed_s
            );
        }
        self.message(format!(
            "{prefix}step {i}: objective {f:.3e}, decrement {dec:.1e}"
        ));
    }

    fn optimization_finished(&self, t: &OptimizationTimings) {
        if self.verbose {
            eprintln!(
                "θ2 optimization: {:.2} s = steps {:.2} s (KKT {:.2} s) + {} trials {:.2} s + other {:.2} s; {} equilibrium solves, {} Newton iterations",
                t.total_s,
                t.steps_s,
                t.kkt_s,
                t.trials,
                t.trials_s,
                t.total_s - t.steps_s - t.trials_s,
                t.equilibrium_solves,
                t.newton_iterations
            );
        }
    }

    fn worst_vertex_pass(&self, p: &WorstVertexPass) {
        if self.verbose {
            eprintln!(
                "worst-vertex pass {}: {:.3} / {:.3} % ({})",
                p.pass,
                p.avg_pct,
                p.max_pct,
                if p.kept { "kept" } else { "not kept" }
            );
        }
        self.message(format!(
            "worst-vertex pass {}: max {:.2} %",
            p.pass, p.max_pct
        ));
    }

    fn trace(&self, d: &Distance) {
        self.message(format!(
            "trace: as printed {:.2} / {:.2} %",
            d.avg_pct, d.max_pct
        ));
    }

    fn warning(&self, warning: &Warning) {
        eprintln!("warning: {warning}");
    }
}

/// Default output directory: `<stem>.morph/` next to the target.
pub fn default_out_dir(target: &Path) -> PathBuf {
    let stem = target
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "target".into());
    target.with_file_name(format!("{stem}.morph"))
}

/// Prints the summary table on stderr.
pub fn print_summary(report: &Report, dir: &Path) {
    let t = &report.timings_s;
    eprintln!(
        "{} faces, {} vertices → {}",
        report.faces,
        report.vertices,
        dir.display()
    );
    if let Some(r) = &report.remeshing {
        eprintln!(
            "  remeshed {} → {} faces (edges ≈ {:.2} mm) in {:.1} s: surface within {:.2} mm max / {:.3} mm mean ({:.2} / {:.3} % of the diagonal), outline within {:.2} mm; smallest angle {:.1}° → {:.1}°",
            r.input_faces, r.output_faces, r.target_edge_mm, r.time_s, r.max_deviation_mm,
            r.mean_deviation_mm, r.max_deviation_pct, r.mean_deviation_pct,
            r.boundary_deviation_mm, r.min_angle_before_deg, r.min_angle_after_deg
        );
    }
    if let Some(d) = &report.distance_as_printed {
        let robust = report.robustness.as_ref().map_or(String::new(), |r| {
            format!(", robust p90 {:.2} / {:.2}", r.p90.avg_pct, r.p90.max_pct)
        });
        eprintln!(
            "  as printed: {:.2} / {:.2} % avg / max of the bbox diagonal{robust} (designed field {:.2} / {:.2})",
            d.avg_pct, d.max_pct, report.distance_optimized.avg_pct, report.distance_optimized.max_pct
        );
    }
    eprintln!("  phase             time (s)   distance avg / max (% of bbox diagonal)");
    eprintln!("  flatten         {:>10.2}", t.parameterization);
    eprintln!(
        "  simulate θ2 = 0 {:>10.2}   {:.2} / {:.2}   ({} Newton iterations)",
        t.simulation,
        report.distance_initial.avg_pct,
        report.distance_initial.max_pct,
        report.iterations.newton_initial
    );
    // What METHOD.md's optimization reached, before any worst-vertex pass.
    let method_optimized = report
        .distance_before_worst_vertex_passes
        .as_ref()
        .unwrap_or(&report.distance_optimized);
    if !report.layer_candidates.is_empty() {
        let tried: Vec<String> = report
            .layer_candidates
            .iter()
            .map(|c| {
                let optimized = c
                    .distance_optimized
                    .as_ref()
                    .map(|d| format!(" → {:.2} / {:.2}", d.avg_pct, d.max_pct))
                    .unwrap_or_default();
                let chosen = c.distance_optimized.as_ref() == Some(method_optimized);
                format!(
                    "{} layers {:.2} / {:.2}{optimized}{}",
                    c.layers,
                    c.distance_initial.avg_pct,
                    c.distance_initial.max_pct,
                    if chosen { " (chosen)" } else { "" }
                )
            })
            .collect();
        eprintln!("  --layers auto (θ2 = 0 → optimized): {}", tried.join(", "));
    }
    eprintln!(
        "  optimize θ2     {:>10.2}   {:.2} / {:.2}   ({} Gauss-Newton steps)",
        t.optimization,
        report.distance_optimized.avg_pct,
        report.distance_optimized.max_pct,
        report.iterations.gauss_newton
    );
    if report.iterations.worst_vertex_passes > 0 {
        eprintln!(
            "  worst-vertex passes: {} (from {:.2} / {:.2}, farthest-vertex goal {:.2} %)",
            report.iterations.worst_vertex_passes,
            method_optimized.avg_pct,
            method_optimized.max_pct,
            report.max_distance_goal_pct
        );
    }
    if t.trajectories + t.ordering + t.gcode > 0.0 {
        eprintln!("  toolpaths       {:>10.2}", t.trajectories + t.ordering);
        if let (Some(d), Some(a)) = (&report.distance_as_printed, &report.as_printed) {
            eprintln!(
                "  as printed      {:>10.2}   {:.2} / {:.2}   (the plate along its printed curves: trace {} of {})",
                t.as_printed,
                d.avg_pct,
                d.max_pct,
                a.chosen_trace + 1,
                a.traces.len()
            );
        }
        if let Some(r) = &report.robustness {
            eprintln!(
                "  robustness      {:>10.2}   {:.2} / {:.2}   (90th percentile of {} draws: {:.0}° noise, ±{:.0} % λ)",
                t.robustness, r.p90.avg_pct, r.p90.max_pct, r.draws, r.direction_noise_deg, r.lambda_scatter_pct
            );
        }
        eprintln!(
            "  G-code          {:>10.2}   {:.0} mm filament, {:.0} min",
            t.gcode,
            report.filament_mm,
            report.print_time_s / 60.0
        );
    }
    eprintln!("  total           {:>10.2}", t.total);
    print_feasibility(report);
}

/// The summary's account of what keeps the plate from its goals, and what to try
/// (`report.feasibility`, see docs/design.md): nothing when the goals are met.
fn print_feasibility(report: &Report) {
    let Some(f) = report.feasibility.as_ref().filter(|f| !f.meets_goals) else {
        return;
    };
    eprintln!(
        "  goals not met: {:.0} % of the vertices are farther than the accuracy goal ({:.2} %)",
        f.far_vertices_pct, report.accuracy_goal_pct
    );
    for limit in &f.limits {
        eprintln!("  why: {}", limit.explanation);
    }
    if f.limits.is_empty() {
        eprintln!(
            "  why: no region of the target is out of this material's reach; the θ2 optimization stopped there"
        );
    }
    eprintln!("  try: {}", f.advice.join("; "));
}

/// Runs `design`.
pub fn run(args: &DesignArgs, quiet: bool) -> Result<()> {
    let config = args.options.checked_config()?;
    // Profiles and plugins first: a broken profile or an unknown plugin must fail before
    // minutes of computation.
    let printer = load_printer(&args.options.profiles.printer)?;
    let material =
        design::material_with_layers(&args.options.profiles.material, config.layers.fixed())?;
    let registry = shrink_morph::plugin_host::PluginRegistry::discover(
        &config.paths.plugin_dirs,
        &config.paths.plugin_search_path,
    )?;
    registry.trajectory(&config.paths.trajectory)?;
    registry.ordering(&config.paths.ordering)?;
    let dir = args
        .out_dir
        .clone()
        .unwrap_or_else(|| default_out_dir(&args.target));
    let observer = CliObserver::new(Progress::new(quiet));
    let started = Instant::now();
    let mut design = design::compute(&args.target, &config, &material, &observer)?;
    design.report.convergence = observer.take_convergence();
    design.report.invocation = Some(super::report::invocation(&args.options));
    // `--layers auto` may have chosen another layer count: the plate carries its material.
    let material = design.plate.material.clone().unwrap_or(material);
    let model = args
        .target
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    // The G-code stage checks the bed, temperatures and heights before it writes anything,
    // and it runs before the other files are written: a refusal leaves no output.
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, &e))?;
    let profiles = design::PrintProfiles {
        printer: &printer,
        material: &material,
        printer_name: &args.options.profiles.printer,
        material_name: &args.options.profiles.material,
    };
    // plate.gcode always (CONTRACT.md); binary G-code beside it where asked for.
    let binary = args
        .gcode_format
        .map(GcodeFormat::from)
        .unwrap_or(printer.gcode_format)
        == GcodeFormat::Binary;
    let gcode_path = dir.join("plate.gcode");
    let binary_path = dir.join("plate.bgcode");
    let paths_path = dir.join("paths.json");
    let files = design::PrintFiles {
        gcode: &gcode_path,
        paths_json: Some(&paths_path),
        pictures_dir: Some(&dir),
        format: Some(GcodeFormat::Text),
        binary_copy: binary.then_some(binary_path.as_path()),
    };
    let paths = design::print_paths(&mut design, &material, &config, &observer)?;
    let job = design::PrintJob {
        paths: &paths,
        plate: &design.plate,
        copies: config.paths.copies,
        model_name: &model,
    };
    design::write_print_files(&job, &profiles, &files, &mut design.report)?;
    design.report.timings_s.total = started.elapsed().as_secs_f64();
    design::write_outputs(&dir, &design)?;
    super::report::write_design_report(&dir, &design, &paths)?;
    if !quiet {
        print_summary(&design.report, &dir);
    }
    Ok(())
}
