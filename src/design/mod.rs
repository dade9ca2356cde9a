//! The whole design of a plate as a library call: target → plate and θ1 → simulation with
//! θ2 = 0 → θ2 optimization → paths and the plate as printed → files.
//!
//! [`DesignConfig`] holds the settings (plain fields with defaults, checked by
//! [`DesignConfig::validate`]); [`compute`] runs up to the optimized plate, [`print_paths`]
//! adds the paths and the as-printed shape, [`write_print_files`] the G-code and
//! [`write_outputs`] the design's files. Progress and
//! warnings go to an [`Observer`]; nothing here prints or reads the environment. Each stage
//! is also callable on its own ([`prepare_plate`], and the stage modules of the crate).

mod config;
mod feasibility;
mod observer;
mod optimize;
mod output;
mod paths;
mod plate;
mod print_files;

pub use config::{ConfigError, DesignConfig, Layers, PathConfig, DEFAULT_MAX_FACES};
pub use feasibility::{assess, FeasibilityInputs};
pub use observer::{
    GaussNewtonStep, Observer, OptimizationTimings, Phase, Silent, Stage, Warning, WorstVertexPass,
};
pub use optimize::layer_candidates;
pub use output::write_outputs;
pub use paths::{print_paths, unsettled};
pub use plate::{prepare_plate, PreparedPlate};
pub use print_files::{write_print_files, PrintFiles, PrintJob, PrintProfiles};

use crate::formats::report::{distances, Report};
use crate::formats::PlateFile;
use crate::inverse::shell::to_points;
use crate::mesh::TriMesh;
use crate::profiles::{load_material, Material};
use crate::Result;
use nalgebra::Vector3;
use std::path::Path;
use std::time::Instant;

/// What a design run computed, before it is written.
pub struct Design {
    /// Target at the final scale (same vertices and faces as the plate).
    pub target: TriMesh,
    /// The plate with θ1 and the optimized θ2, and the material (layer count) it was designed for.
    pub plate: PlateFile,
    /// Equilibrium with θ2 = 0.
    pub simulated_initial: Vec<Vector3<f64>>,
    /// Equilibrium with the optimized θ2.
    pub simulated: Vec<Vector3<f64>>,
    /// Equilibrium of the plate as printed, once [`print_paths`] made its paths.
    pub simulated_as_printed: Option<Vec<Vector3<f64>>>,
    /// The report so far.
    pub report: Report,
}

/// The material profile `name` (a shipped name or a TOML file) with `layers` applied.
pub fn material_with_layers(name: &str, layers: Option<u32>) -> Result<Material> {
    let material = load_material(name)?;
    Ok(match layers {
        Some(layers) => material.with_layers(layers),
        None => material,
    })
}

/// Runs the pipeline on the target file at `target_path` up to the optimized plate, with
/// `material` (its layer count, unless `config.layers` is [`Layers::Auto`]). The report
/// has the flattening, simulation and optimization figures; the plate carries the material
/// it was designed for. Fails on an invalid `config` (nothing is computed), an unreadable or
/// invalid target, or a stage that does not succeed.
pub fn compute(
    target_path: &Path,
    config: &DesignConfig,
    material: &Material,
    observer: &dyn Observer,
) -> Result<Design> {
    config.validate()?;
    let started = Instant::now();
    let mut report = Report::default();

    observer.phase_started(Phase::Flatten);
    let PreparedPlate {
        target,
        plate_positions,
        theta1,
        model,
        distortion,
        parameterization_s,
        remeshing,
    } = prepare_plate(target_path, config, material)?;
    report.timings_s.parameterization = parameterization_s;
    report.distortion = Some(distortion);
    report.remeshing = remeshing;
    observer.phase_finished(Phase::Flatten);
    report.faces = target.face_count();
    report.vertices = target.vertex_count();

    observer.phase_started(Phase::Simulate);
    let t = Instant::now();
    let flat = optimize::FlatPlate {
        target: &target,
        positions: &plate_positions,
        theta1: &theta1,
    };
    let mut candidates =
        optimize::simulate_candidates(&flat, model, config, material, &mut report)?;
    let goal = optimize::Goal {
        target: &target,
        objective: optimize::objective(&target, config),
        config,
        diagonal: target.bounding_box_diagonal(),
        target_path,
    };
    let order = optimize::closest(&candidates, &goal.objective, config.layers == Layers::Auto);
    report.timings_s.simulation = t.elapsed().as_secs_f64();
    observer.phase_finished(Phase::Simulate);

    observer.phase_started(Phase::OptimizeTheta2);
    let t = Instant::now();
    let (w, w_smooth) = config.theta2_weights();
    report.theta2_regularization = w;
    report.theta2_smoothness = w_smooth;
    report.theta2_limit_rad = config.theta2_limit_rad;
    report.accuracy_goal_pct = config.accuracy_goal_pct;
    report.max_distance_goal_pct = config.max_distance_goal_pct;
    let optimized = optimize::optimize_closest(&candidates, &order, &goal, &mut report, observer)?;
    let chosen = candidates.swap_remove(optimized.chosen);
    let result = optimized.result;
    report.distance_initial = chosen.distance;
    report.timings_s.optimization = t.elapsed().as_secs_f64();
    observer.phase_finished(Phase::OptimizeTheta2);
    report.theta2_max_rad = result.theta.iter().fold(0.0, |m: f64, t| m.max(t.abs()));
    let simulated = to_points(&result.positions);
    report.distance_optimized = distances(&target, &simulated).1;
    report.timings_s.total = started.elapsed().as_secs_f64();

    let plate = PlateFile::new(
        plate_positions.iter().map(|p| [p.x, p.y]).collect(),
        target.faces.clone(),
        theta1,
        result.theta,
        Some(chosen.material),
    );
    let mut design = Design {
        target,
        plate,
        simulated_initial: to_points(&chosen.x0),
        simulated,
        simulated_as_printed: None,
        report,
    };
    record_feasibility(&mut design, &chosen.model, config);
    Ok(design)
}

/// Records in `design`'s report what limits its accuracy ([`assess`]), for the plate as
/// printed once it has paths, else as designed. `model` is the plate's shell model.
pub(super) fn record_feasibility(
    design: &mut Design,
    model: &crate::simulate::ShellModel,
    config: &DesignConfig,
) {
    let (shape, distance) = match (
        &design.simulated_as_printed,
        &design.report.distance_as_printed,
    ) {
        (Some(shape), Some(d)) => (shape, d.clone()),
        _ => (&design.simulated, design.report.distance_optimized.clone()),
    };
    let distances_mm = distances(&design.target, shape).0;
    design.report.feasibility = Some(assess(&FeasibilityInputs {
        target: &design.target,
        model,
        distances_mm: &distances_mm,
        distance: &distance,
        accuracy_goal_pct: config.accuracy_goal_pct,
        max_distance_goal_pct: config.max_distance_goal_pct,
        layers_chosen: config.layers == Layers::Auto,
    }));
}
