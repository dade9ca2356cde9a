//! `shrink-morph design`: the whole pipeline (METHOD.md §1–5, then §6–8 where built):
//! target → plate and θ1 → simulation with θ2 = 0 → θ2 optimization → files of CONTRACT.md.
//!
//! Everything is computed before anything is written, and every file is written atomically,
//! so a failing run leaves no half-written output.

use super::args::{DesignArgs, LayerCount};
use crate::as_printed::{
    self, AsPrinted, AsPrintedOptions, FollowInputs, FollowOptions, RobustnessOptions,
};
use crate::flatten::{self, FlattenOptions};
use crate::formats::{ply, report, PlateFile, Report};
use crate::inverse::shell::{objective_for_target, to_coordinates, to_points, ShellEquilibrium};
use crate::inverse::{self, orientation, InverseOptions};
use crate::mesh::{self, Topology, TriMesh};
use crate::profiles::{load_material, load_printer, GcodeFormat, Material};
use crate::progress::Progress;
use crate::simulate::{NewtonOptions, ShellModel};
use crate::{Error, Result};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a design run computed, before it is written.
pub struct Design {
    /// Target at the final scale (same vertices and faces as the plate).
    pub target: TriMesh,
    /// The plate with θ1 and the optimized θ2.
    pub plate: PlateFile,
    /// Equilibrium with θ2 = 0.
    pub simulated_initial: Vec<Vector3<f64>>,
    /// Equilibrium with the optimized θ2.
    pub simulated: Vec<Vector3<f64>>,
    /// Equilibrium of the plate as printed, once paths were made.
    pub simulated_as_printed: Option<Vec<Vector3<f64>>>,
    /// The report so far.
    pub report: Report,
}

pub use crate::formats::report::distances;

pub(crate) fn check_options(args: &DesignArgs) -> Result<()> {
    let o = &args.options;
    if !(o.width.is_finite() && o.width > 0.0) {
        return Err(Error::usage(format!(
            "--width must be a positive number of mm, got {}",
            o.width
        )));
    }
    if !(o.smoothing.is_finite() && o.smoothing >= 0.0) {
        return Err(Error::usage(format!(
            "--smoothing must be zero or positive, got {}",
            o.smoothing
        )));
    }
    for (flag, weight) in [
        ("--theta2-regularization", o.theta2_regularization),
        ("--theta2-smoothness", o.theta2_smoothness),
    ] {
        match weight {
            Some(w) if !(w.is_finite() && w > 0.0) => {
                return Err(Error::usage(format!(
                    "{flag} must be a positive number, got {w}"
                )))
            }
            _ => {}
        }
    }
    if o.theta2_limit.is_nan() || o.theta2_limit <= 0.0 {
        return Err(Error::usage(format!(
            "--theta2-limit must be a positive number of radians, got {}",
            o.theta2_limit
        )));
    }
    if !(o.accuracy_goal.is_finite() && o.accuracy_goal >= 0.0) {
        return Err(Error::usage(format!(
            "--accuracy-goal must be zero or a positive percentage, got {}",
            o.accuracy_goal
        )));
    }
    if !(o.max_distance_goal.is_finite() && o.max_distance_goal > 0.0) {
        return Err(Error::usage(format!(
            "--max-distance-goal must be a positive percentage, got {}",
            o.max_distance_goal
        )));
    }
    if o.min_faces == 0 {
        return Err(Error::usage("--min-faces must be at least 1"));
    }
    if let Some(layers) = o.fixed_layers() {
        if layers < 2 {
            return Err(Error::usage(format!(
                "--layers must be at least 2, got {layers}"
            )));
        }
    }
    Ok(())
}

/// The material with `--layers` applied.
pub fn material_with_layers(name: &str, layers: Option<u32>) -> Result<Material> {
    let material = load_material(name)?;
    Ok(match layers {
        Some(layers) => material.with_layers(layers),
        None => material,
    })
}

/// The flat plate of a target, ready to simulate (METHOD.md §1–2 and the print side).
pub struct PreparedPlate {
    /// Target at the final scale (same vertices and faces as the plate).
    pub target: TriMesh,
    /// Plate positions (mm).
    pub plate_positions: Vec<nalgebra::Vector2<f64>>,
    /// θ1 per face (radians).
    pub theta1: Vec<f64>,
    /// The shell model of the plate.
    pub model: ShellModel,
    /// Distortion figures of the flattening.
    pub distortion: report::Distortion,
    /// Time of the parameterization (s).
    pub parameterization_s: f64,
}

/// Loads, scales, subdivides and flattens a target, and turns the plate the side up that
/// curls like the target.
pub fn prepare_plate(
    target_path: &Path,
    options: &super::args::DesignOptions,
    material: &Material,
) -> Result<PreparedPlate> {
    let o = options;
    let (input, _topology, _summary) = mesh::load_target(target_path)?;
    let t = Instant::now();
    let scaled = flatten::scale_to_width(&input, o.width)?;
    let (prepared, _subdivision) = mesh::subdivide_to_min_faces(&scaled, o.min_faces)?;
    let prepared_topology = Topology::build(prepared.vertex_count(), &prepared.faces)
        .map_err(|e| Error::computation("subdivide", e.to_string()))?;
    let flat_options = FlattenOptions {
        width_mm: o.width,
        smoothing_wd: o.smoothing,
        ..FlattenOptions::default()
    };
    let flat = flatten::flatten(
        &prepared,
        &prepared_topology,
        material.shrinkage.lambda1,
        material.shrinkage.lambda2,
        &flat_options,
    )?;
    let parameterization_s = t.elapsed().as_secs_f64();
    let mut target = flat.target;
    let mut plate_positions = flat.plate_positions;
    let mut theta1 = flat.theta1;

    let mut model = shell_model(&target, &plate_positions, &theta1, material)?;
    // The plate curls one way only: print it the side up that bends like the target.
    if orientation::bends_against_curl(&model, &target) {
        orientation::flip_side(&mut plate_positions, &mut theta1, &mut target);
        model = shell_model(&target, &plate_positions, &theta1, material)?;
    }
    Ok(PreparedPlate {
        target,
        plate_positions,
        theta1,
        model,
        distortion: flat.distortion,
        parameterization_s,
    })
}

/// The shell model of a plate whose faces are the target's.
fn shell_model(
    target: &TriMesh,
    plate: &[nalgebra::Vector2<f64>],
    theta1: &[f64],
    material: &Material,
) -> Result<ShellModel> {
    let topology = Topology::build(target.vertex_count(), &target.faces)
        .map_err(|e| Error::computation("flatten", e.to_string()))?;
    ShellModel::new(plate, &target.faces, &topology, theta1, material)
}

/// How many of the layer counts `--layers auto` tries are θ2-optimized (the closest with
/// θ2 = 0). Measured on a 100 × 20 mm cap: closest with θ2 = 0 at 15 layers (0.55 / 1.96 %),
/// optimized there 0.474 / 1.965 %, at 10 layers 0.141 / 1.449 %.
const AUTO_LAYERS_OPTIMIZED: usize = 2;

/// Layer counts `--layers auto` tries: the material's ×1, ×1.5, ×2 and ×3. The plate's natural
/// curl along its paths, Δλ·λ1/h, falls as 1/h. Measured (`bench_unseen`): a 100 × 10 mm cap
/// and bump come out at 0.142 / 1.318 % and 0.193 / 1.417 % with 20 layers, against
/// 0.303 / 4.080 % and 0.397 / 2.140 % with 10; 100 × 30 mm caps keep 10.
pub fn layer_candidates(material_layers: u32) -> Vec<u32> {
    let mut counts: Vec<u32> = [2, 3, 4, 6]
        .iter()
        .map(|k| (material_layers * k).div_ceil(2))
        .collect();
    counts.dedup();
    counts
}

/// Runs the pipeline up to the optimized plate.
pub fn compute(
    target_path: &Path,
    args: &DesignArgs,
    material: &Material,
    progress: Progress,
) -> Result<Design> {
    let started = Instant::now();
    let mut report = Report::default();

    let spinner = progress.spinner("flatten");
    let PreparedPlate {
        target,
        plate_positions,
        theta1,
        model,
        distortion,
        parameterization_s,
    } = prepare_plate(target_path, &args.options, material)?;
    report.timings_s.parameterization = parameterization_s;
    report.distortion = Some(distortion);
    spinner.finish_and_clear();
    report.faces = target.face_count();
    report.vertices = target.vertex_count();

    // Initial simulation from the target shape (selects the branch near it); with
    // `--layers auto`, one per candidate layer count, keeping the closest.
    let spinner = progress.spinner("simulate");
    let t = Instant::now();
    let zero = vec![0.0; target.vertex_count()];
    let target_x = to_coordinates(&target.positions);
    let auto_layers = args.options.layers == Some(LayerCount::Auto);
    let mut candidates = vec![(material.clone(), model)];
    if auto_layers {
        for layers in layer_candidates(material.print.layers).into_iter().skip(1) {
            let thicker = material.with_layers(layers);
            let model = shell_model(&target, &plate_positions, &theta1, &thicker)?;
            candidates.push((thicker, model));
        }
    }
    let mut initial = Vec::with_capacity(candidates.len());
    let mut newton_initial = 0;
    for (candidate, model) in &candidates {
        let mut forward = ShellEquilibrium::new(model, NewtonOptions::default())?;
        let x0 = inverse::EquilibriumModel::equilibrium(&mut forward, &zero, &target_x)?;
        newton_initial += forward.newton_iterations;
        let distance = distances(&target, &to_points(&x0)).1;
        if auto_layers {
            report.layer_candidates.push(report::LayerCandidate {
                layers: candidate.print.layers,
                distance_initial: distance.clone(),
                distance_optimized: None,
            });
        }
        initial.push((x0, distance));
    }
    let (w, w_smooth) = theta2_weights(&args.options);
    let objective = objective_for_target(&target, w, w_smooth, args.options.theta2_limit);
    // The closest candidates by the objective's own measure, the mass-weighted squared
    // distance; with `--layers auto` the best two are optimized (the closest with θ2 = 0 is
    // not always the closest after: a thicker plate needs a larger θ2 for the same twist).
    let mut order: Vec<usize> = (0..initial.len()).collect();
    order.sort_by(|&a, &b| {
        let d = |i: usize| objective.distance_term(&initial[i].0);
        d(a).total_cmp(&d(b))
    });
    order.truncate(if auto_layers {
        AUTO_LAYERS_OPTIMIZED
    } else {
        1
    });
    report.iterations.newton_initial = newton_initial;
    report.timings_s.simulation = t.elapsed().as_secs_f64();
    spinner.finish_and_clear();

    let spinner = progress.spinner("optimize θ2");
    let t = Instant::now();
    report.theta2_regularization = w;
    report.theta2_smoothness = w_smooth;
    report.theta2_limit_rad = args.options.theta2_limit;
    report.accuracy_goal_pct = args.options.accuracy_goal;
    let verbose = std::env::var_os("SHRINK_MORPH_VERBOSE").is_some();
    // The best candidate so far, with its equilibrium model (the worst-vertex passes reuse it).
    let mut best: Option<(usize, inverse::InverseResult, ShellEquilibrium)> = None;
    let mut gauss_newton = 0;
    let diagonal = target.bounding_box_diagonal();
    let inverse_options = InverseOptions {
        far_distance: args.options.accuracy_goal / 100.0 * diagonal,
        ..InverseOptions::default()
    };
    for &candidate in &order {
        let mut forward =
            ShellEquilibrium::new(&candidates[candidate].1, NewtonOptions::default())?;
        let optimization_started = Instant::now();
        let result = inverse::optimize(
            &mut forward,
            &objective,
            &zero,
            &initial[candidate].0,
            &inverse_options,
            gauss_newton_reporter(verbose, "", optimization_started, &spinner),
        )?;
        gauss_newton += result.iterations;
        if verbose {
            let t = &result.timings;
            eprintln!(
                "θ2 optimization: {:.2} s = steps {:.2} s (KKT {:.2} s) + {} trials {:.2} s + other {:.2} s; {} equilibrium solves, {} Newton iterations",
                result.seconds,
                t.steps_s,
                t.kkt_s,
                t.trials,
                t.trials_s,
                result.seconds - t.steps_s - t.trials_s,
                forward.solves,
                forward.newton_iterations
            );
        }
        if auto_layers {
            report.layer_candidates[candidate].distance_optimized =
                Some(distances(&target, &to_points(&result.positions)).1);
        }
        let value = |r: &inverse::InverseResult| objective.value(&r.positions, &r.theta);
        if best
            .as_ref()
            .is_none_or(|(_, b, _)| value(&result) < value(b))
        {
            best = Some((candidate, result, forward));
        }
    }
    let (chosen, result, mut forward) = best.expect("at least one candidate is optimized");
    report.max_distance_goal_pct = args.options.max_distance_goal;
    let max_goal = args.options.max_distance_goal / 100.0 * diagonal;
    let optimized_steps = result.iterations;
    let percent = |mm: f64| 100.0 * mm / diagonal;
    // Runs passes only while some vertex is beyond the goal.
    let worst = inverse::worst::reduce_worst_distance(
        &mut forward,
        &objective,
        result,
        max_goal,
        // The passes trade average for maximum: they stop at the first slow progress.
        &InverseOptions {
            far_distance: f64::INFINITY,
            ..inverse_options
        },
        gauss_newton_reporter(verbose, "worst-vertex pass: ", Instant::now(), &spinner),
        |report| {
            let (pass, average, max, kept) = (report.pass, report.average, report.max, report.kept);
            if verbose {
                eprintln!(
                    "worst-vertex pass {pass}: {:.3} / {:.3} % ({})",
                    percent(average),
                    percent(max),
                    if kept { "kept" } else { "not kept" }
                );
            }
            spinner.set_message(format!(
                "worst-vertex pass {pass}: max {:.2} %",
                percent(max)
            ));
        },
    )?;
    gauss_newton += worst.result.iterations - optimized_steps;
    report.iterations.worst_vertex_passes = worst.passes;
    if worst.passes > 0 {
        report.distance_before_worst_vertex_passes = Some(report::Distance {
            avg_pct: percent(worst.average_before),
            max_pct: percent(worst.max_before),
        });
    }
    let result = worst.result;
    if result.kept_start {
        eprintln!(
            "warning: {}: the θ2 optimization ended on a shape farther from the target than θ2 = 0 \
             (the shell is multistable); the plate keeps θ2 = 0",
            target_path.display()
        );
    }
    let material = &candidates[chosen].0;
    let (x0, distance_initial) = initial.swap_remove(chosen);
    let simulated_initial = to_points(&x0);
    report.distance_initial = distance_initial;
    report.timings_s.optimization = t.elapsed().as_secs_f64();
    report.iterations.gauss_newton = gauss_newton;
    spinner.finish_and_clear();
    report.theta2_max_rad = result.theta.iter().fold(0.0, |m: f64, t| m.max(t.abs()));
    let simulated = to_points(&result.positions);
    report.distance_optimized = distances(&target, &simulated).1;
    report.timings_s.total = started.elapsed().as_secs_f64();

    let plate = PlateFile::new(
        plate_positions.iter().map(|p| [p.x, p.y]).collect(),
        target.faces.clone(),
        theta1.clone(),
        result.theta.clone(),
        Some(material.clone()),
    );
    Ok(Design {
        target,
        plate,
        simulated_initial,
        simulated,
        simulated_as_printed: None,
        report,
    })
}

/// The regularization weights (wM, wL) of `options`: `--theta2-regularization W` sets both
/// unless `--theta2-smoothness` sets wL; the defaults are
/// [`crate::inverse::DEFAULT_REGULARIZATION`] and [`crate::inverse::DEFAULT_SMOOTHNESS`].
fn theta2_weights(options: &super::args::DesignOptions) -> (f64, f64) {
    let mass = options
        .theta2_regularization
        .unwrap_or(crate::inverse::DEFAULT_REGULARIZATION);
    let smooth = options.theta2_smoothness.unwrap_or(
        options
            .theta2_regularization
            .unwrap_or(crate::inverse::DEFAULT_SMOOTHNESS),
    );
    (mass, smooth)
}

/// Traces the paths of `design`'s plate, correcting each layer's field until its printed
/// plate stops landing closer ([`as_printed::follow_field`]), and records the chosen paths'
/// printed plate in `design` (its shape, the as-printed distance, every trace and, with
/// `robustness`, the perturbed draws). A solve that does not settle within its bounds is
/// reported (`converged: false`, a warning), not an error.
pub fn print_paths(
    design: &mut Design,
    material: &Material,
    options: &super::args::DesignOptions,
    progress: Progress,
) -> Result<crate::formats::PathsFile> {
    let registry = crate::plugin_host::PluginRegistry::discover(&options.paths.plugin_dirs)?;
    let trajectory = registry.trajectory(&options.paths.trajectory)?;
    let ordering = registry.ordering(&options.paths.ordering)?;
    let follow = FollowOptions {
        max_corrections: options.path_corrections,
        ..FollowOptions::default()
    };
    let printed = AsPrintedOptions {
        robustness: (!options.no_robustness).then(RobustnessOptions::default),
        ..AsPrintedOptions::default()
    };
    let spinner = progress.spinner("toolpaths and as printed");
    let followed = as_printed::follow_field(
        &FollowInputs {
            target: &design.target,
            plate: &design.plate,
            material,
            trajectory: &trajectory,
            ordering: &ordering,
        },
        &printed,
        &follow,
        |trace| {
            spinner.set_message(format!(
                "trace: as printed {:.2} / {:.2} %",
                trace.distance.avg_pct, trace.distance.max_pct
            ))
        },
    )?;
    spinner.finish_and_clear();
    warn_unsettled(&followed.printed, &printed);
    let report = &mut design.report;
    report.timings_s.trajectories = followed.toolpaths.trajectory_s;
    report.timings_s.ordering = followed.toolpaths.ordering_s;
    record_as_printed(report, &followed.printed);
    if let Some(r) = report.as_printed.as_mut() {
        r.chosen_trace = followed.chosen;
        r.traces = followed
            .traces
            .iter()
            .map(|t| report::TraceReport {
                distance: t.distance.clone(),
                mean_turn_deg: t.mean_turn_deg,
            })
            .collect();
    }
    design.simulated_as_printed = Some(followed.printed.equilibrium.positions);
    Ok(followed.toolpaths.paths)
}

/// The warning for an as-printed solve that stopped at its bounds.
pub fn warn_unsettled(printed: &AsPrinted, options: &AsPrintedOptions) {
    if !printed.equilibrium.converged {
        eprintln!(
            "warning: the as-printed plate did not settle within {} Newton iterations or {:.0} s \
             ({} run); its distance is that of the last iterate",
            options.newton.max_iterations,
            options.newton.time_limit_s,
            printed.equilibrium.iterations
        );
    }
    if let Some(r) = &printed.robustness {
        if r.converged_draws < r.draws.len() {
            eprintln!(
                "warning: {} of {} robustness draws did not settle within their bounds",
                r.draws.len() - r.converged_draws,
                r.draws.len()
            );
        }
    }
}

/// Writes the as-printed figures into `report`.
pub fn record_as_printed(report: &mut Report, printed: &AsPrinted) {
    report.distance_as_printed = Some(printed.distance.clone());
    report.as_printed = Some(report::AsPrintedReport {
        faces_filled_from_nearest: printed.filled_per_layer.iter().sum(),
        filled_per_layer: printed.filled_per_layer.clone(),
        newton_iterations: printed.equilibrium.iterations,
        converged: printed.equilibrium.converged,
        stable: printed.equilibrium.stable,
        ..report::AsPrintedReport::default()
    });
    let robust_s = printed.robustness.as_ref().map_or(0.0, |r| r.seconds);
    report.timings_s.as_printed = printed.seconds - robust_s;
    report.timings_s.robustness = robust_s;
    report.robustness = printed
        .robustness
        .as_ref()
        .map(|r| report::RobustnessReport {
            draws: r.draws.len(),
            direction_noise_deg: r.options.direction_noise_deg,
            lambda_scatter_pct: 100.0 * r.options.lambda_scatter,
            seed: r.options.seed,
            p90: r.p90.clone(),
            distances: r.draws.clone(),
            converged_draws: r.converged_draws,
        });
}

/// What a Gauss-Newton step reports: a line on stderr under `SHRINK_MORPH_VERBOSE`, the
/// spinner's message always. `prefix` tells the optimization's steps from a pass's.
fn gauss_newton_reporter<'a>(
    verbose: bool,
    prefix: &'a str,
    started: Instant,
    spinner: &'a indicatif::ProgressBar,
) -> impl FnMut(inverse::StepReport) + 'a {
    move |report| {
        let (i, f, dec, step) = (
            report.step,
            report.objective,
            report.decrement,
            report.step_length,
        );
        if verbose {
            eprintln!(
                "{prefix}gauss-newton step {i}: objective {f:.6e}, decrement {dec:.3e}, step size {step}, {:.2} s",
                started.elapsed().as_secs_f64()
            );
        }
        spinner.set_message(format!(
            "{prefix}step {i}: objective {f:.3e}, decrement {dec:.1e}"
        ));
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

/// Writes the files of a design into `dir`.
pub fn write_outputs(dir: &Path, design: &Design) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, &e))?;
    design.plate.write(&dir.join("plate.json"))?;
    mesh::write_obj(&dir.join("target.obj"), &design.target)?;
    let faces = design.target.faces.clone();
    mesh::write_obj(
        &dir.join("simulated_initial.obj"),
        &TriMesh::new(design.simulated_initial.clone(), faces.clone()),
    )?;
    let simulated = TriMesh::new(design.simulated.clone(), faces);
    mesh::write_obj(&dir.join("simulated.obj"), &simulated)?;
    let (d, _) = distances(&design.target, &design.simulated);
    let (d0, _) = distances(&design.target, &design.simulated_initial);
    // One colour scale for both shapes, so the pictures compare.
    let top = d0.iter().chain(&d).copied().fold(0.0, f64::max);
    ply::write_colored_ply(
        &dir.join("simulated.ply"),
        &simulated,
        &d,
        (0.0, top),
        "shrink-morph simulated shape, colour = distance to target (mm)",
    )?;
    ply::write_colored_ply(
        &dir.join("simulated_initial.ply"),
        &TriMesh::new(
            design.simulated_initial.clone(),
            design.target.faces.clone(),
        ),
        &d0,
        (0.0, top),
        "shrink-morph simulated shape with theta2 = 0, colour = distance to target (mm)",
    )?;
    if let Some(printed) = &design.simulated_as_printed {
        let shape = TriMesh::new(printed.clone(), design.target.faces.clone());
        mesh::write_obj(&dir.join("simulated_as_printed.obj"), &shape)?;
        let (dp, _) = distances(&design.target, printed);
        ply::write_colored_ply(
            &dir.join("simulated_as_printed.ply"),
            &shape,
            &dp,
            (0.0, top),
            "shrink-morph simulated shape as printed, colour = distance to target (mm)",
        )?;
    }
    crate::formats::write_json(&dir.join("report.json"), &design.report)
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
    if let Some(note) = thicker_plate_note(report) {
        eprintln!("  note: {note}");
    }
}

/// The summary's suggestion of `--layers auto`, when the layers were not already chosen by
/// it and the plate ends far from the target: on average beyond the accuracy goal, or at
/// some vertex beyond the farthest-vertex goal, which the worst-vertex passes did not reach
/// (the 100 × 10 mm cap of 24 rings: 0.26 / 4.20 % with 10 layers, 0.15 / 1.69 % with 20).
fn thicker_plate_note(report: &Report) -> Option<String> {
    if !report.layer_candidates.is_empty() {
        return None;
    }
    let d = &report.distance_optimized;
    let why = if d.avg_pct > report.accuracy_goal_pct {
        // Measured on the 100 × 10 mm cap: 0.30 / 4.08 % with 10 layers, 0.14 / 1.32 % with 20.
        format!(
            "the plate ends above the accuracy goal ({:.2} % average)",
            report.accuracy_goal_pct
        )
    } else if d.max_pct > report.max_distance_goal_pct {
        format!(
            "the plate ends {:.2} % from the target at its farthest vertex (goal {:.2} %)",
            d.max_pct, report.max_distance_goal_pct
        )
    } else {
        return None;
    };
    Some(format!(
        "{why}; a shallow target often lands closer on a thicker plate: try --layers auto"
    ))
}

/// Runs `design`.
pub fn run(args: &DesignArgs, quiet: bool) -> Result<()> {
    check_options(args)?;
    // Profiles and plugins first: a broken profile or an unknown plugin must fail before
    // minutes of computation.
    let printer = load_printer(&args.options.profiles.printer)?;
    let material =
        material_with_layers(&args.options.profiles.material, args.options.fixed_layers())?;
    let registry = crate::plugin_host::PluginRegistry::discover(&args.options.paths.plugin_dirs)?;
    registry.trajectory(&args.options.paths.trajectory)?;
    registry.ordering(&args.options.paths.ordering)?;
    let dir = args
        .out_dir
        .clone()
        .unwrap_or_else(|| default_out_dir(&args.target));
    let progress = Progress::new(quiet);
    let started = Instant::now();
    let mut design = compute(&args.target, args, &material, progress)?;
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
    let profiles = super::toolpaths::Profiles {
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
    let outputs = super::toolpaths::Outputs {
        gcode: &gcode_path,
        paths_json: Some(&paths_path),
        pictures_dir: Some(&dir),
        format: Some(GcodeFormat::Text),
        binary_copy: binary.then_some(binary_path.as_path()),
    };
    let paths = print_paths(&mut design, &material, &args.options, progress)?;
    super::toolpaths::write_stages(
        &paths,
        &design.plate,
        &profiles,
        &args.options.paths,
        &model,
        &outputs,
        &mut design.report,
    )?;
    design.report.timings_s.total = started.elapsed().as_secs_f64();
    write_outputs(&dir, &design)?;
    if !quiet {
        print_summary(&design.report, &dir);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thicker_plate_is_suggested_when_the_average_or_the_worst_vertex_is_far() {
        let mut report = Report {
            accuracy_goal_pct: 0.3,
            max_distance_goal_pct: 3.0,
            ..Report::default()
        };
        report.distance_optimized.avg_pct = 0.2;
        report.distance_optimized.max_pct = 1.5;
        assert_eq!(thicker_plate_note(&report), None);
        // The 100 × 10 mm cap of 24 rings: the average meets the goal, its rim does not.
        report.distance_optimized.avg_pct = 0.262;
        report.distance_optimized.max_pct = 4.2;
        let note = thicker_plate_note(&report).unwrap();
        assert!(
            note.contains("4.20 % from the target at its farthest vertex (goal 3.00 %)")
                && note.contains("--layers auto"),
            "{note}"
        );
        // The user's farthest-vertex goal, not a fixed one, decides.
        report.max_distance_goal_pct = 5.0;
        assert_eq!(thicker_plate_note(&report), None);
        report.max_distance_goal_pct = 3.0;
        report.distance_optimized.avg_pct = 0.35;
        report.distance_optimized.max_pct = 1.5;
        let note = thicker_plate_note(&report).unwrap();
        assert!(note.contains("accuracy goal (0.30 % average)"), "{note}");
        // Already chosen by `--layers auto`: nothing to suggest.
        report.layer_candidates.push(report::LayerCandidate {
            layers: 20,
            distance_initial: Default::default(),
            distance_optimized: None,
        });
        assert_eq!(thicker_plate_note(&report), None);
    }
}
