//! The θ2 = 0 equilibrium of each layer-count candidate, and the θ2 optimization of the
//! closest ones (METHOD.md §4–5) with its worst-vertex passes.

use super::observer::{
    GaussNewtonStep, Observer, OptimizationTimings, Stage, Warning, WorstVertexPass,
};
use super::plate::shell_model;
use super::{DesignConfig, Layers};
use crate::formats::report::{self, distances, Distance, Report};
use crate::inverse::shell::{objective_for_target, to_coordinates, to_points, ShellEquilibrium};
use crate::inverse::worst::PassReport;
use crate::inverse::{
    self, EquilibriumModel, InverseOptions, InverseResult, Objective, StepReport,
};
use crate::mesh::TriMesh;
use crate::profiles::Material;
use crate::simulate::{NewtonOptions, ShellModel};
use crate::Result;
use std::path::Path;
use std::time::Instant;

/// How many of the layer counts [`Layers::Auto`] tries are θ2-optimized (the closest with
/// θ2 = 0; the closest with θ2 = 0 is not always the closest after: a thicker plate needs a
/// larger θ2 for the same twist).
const AUTO_LAYERS_OPTIMIZED: usize = 2;

/// Layer counts [`Layers::Auto`] tries: the material's ×1, ×1.5, ×2 and ×3 (rounded up,
/// without repeats). The plate's natural curl along its paths, Δλ·λ1/h, falls as 1/h, so a
/// shallow target may land closer on a thicker plate.
pub fn layer_candidates(material_layers: u32) -> Vec<u32> {
    let mut counts: Vec<u32> = [2, 3, 4, 6]
        .iter()
        .map(|k| (material_layers * k).div_ceil(2))
        .collect();
    counts.dedup();
    counts
}

/// The flat plate's geometry, for more layer counts' shell models.
pub(super) struct FlatPlate<'a> {
    /// Target at the plate's scale.
    pub target: &'a TriMesh,
    /// Plate positions (mm).
    pub positions: &'a [nalgebra::Vector2<f64>],
    /// θ1 per face (radians).
    pub theta1: &'a [f64],
}

/// A layer count tried, with its plate's θ2 = 0 equilibrium.
pub(super) struct Candidate {
    /// The material at this layer count.
    pub material: Material,
    /// The plate's shell model at this layer count.
    pub model: ShellModel,
    /// Equilibrium coordinates with θ2 = 0, solved from the target.
    pub x0: Vec<f64>,
    /// Distance of that equilibrium to the target.
    pub distance: Distance,
}

/// The θ2 = 0 equilibrium of every candidate (one, unless [`Layers::Auto`]), solved from the
/// target (which selects the branch near it); records the Newton iterations and, for
/// `Auto`, each candidate's distance in `report`.
pub(super) fn simulate_candidates(
    plate: &FlatPlate,
    model: ShellModel,
    config: &DesignConfig,
    material: &Material,
    report: &mut Report,
) -> Result<Vec<Candidate>> {
    let target = plate.target;
    let zero = vec![0.0; target.vertex_count()];
    let target_x = to_coordinates(&target.positions);
    let auto = config.layers == Layers::Auto;
    let mut models = vec![(material.clone(), model)];
    if auto {
        for layers in layer_candidates(material.print.layers).into_iter().skip(1) {
            let thicker = material.with_layers(layers);
            let model = shell_model(target, plate.positions, plate.theta1, &thicker)?;
            models.push((thicker, model));
        }
    }
    let mut candidates = Vec::with_capacity(models.len());
    let mut newton_initial = 0;
    for (material, model) in models {
        let mut forward = ShellEquilibrium::new(&model, NewtonOptions::default())?;
        let x0 = forward
            .equilibrium(&zero, &target_x)
            .map_err(|e| match e {
                crate::Error::Computation { message, .. } => crate::Error::computation(
                    "simulate",
                    format!(
                        "the plate's shape with θ2 = 0 could not be found from the target ({message}); \
                         a rough or noisy target, such as a raw scan, does this: smooth it first"
                    ),
                ),
                other => other,
            })?;
        newton_initial += forward.newton_iterations;
        let distance = distances(target, &to_points(&x0)).1;
        if auto {
            report.layer_candidates.push(report::LayerCandidate {
                layers: material.print.layers,
                distance_initial: distance.clone(),
                distance_optimized: None,
            });
        }
        candidates.push(Candidate {
            material,
            model,
            x0,
            distance,
        });
    }
    report.iterations.newton_initial = newton_initial;
    Ok(candidates)
}

/// The candidates to optimize, closest first by the objective's own measure (the
/// mass-weighted squared distance): the best [`AUTO_LAYERS_OPTIMIZED`] with `auto`, else the one.
pub(super) fn closest(candidates: &[Candidate], objective: &Objective, auto: bool) -> Vec<usize> {
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by(|&a, &b| {
        let d = |i: usize| objective.distance_term(&candidates[i].x0);
        d(a).total_cmp(&d(b))
    });
    order.truncate(if auto { AUTO_LAYERS_OPTIMIZED } else { 1 });
    order
}

/// The optimized θ2 of the chosen candidate.
pub(super) struct Optimized {
    /// Index of the chosen candidate.
    pub chosen: usize,
    /// Its optimization after the worst-vertex passes.
    pub result: InverseResult,
}

/// What the optimization works toward, from the target and the settings.
pub(super) struct Goal<'a> {
    /// The target at the plate's scale.
    pub target: &'a TriMesh,
    /// The objective of METHOD.md §5 with the configured regularization.
    pub objective: Objective,
    /// The design's settings.
    pub config: &'a DesignConfig,
    /// The target's bounding-box diagonal (mm).
    pub diagonal: f64,
    /// The target file, named in warnings.
    pub target_path: &'a Path,
}

/// Optimizes θ2 from each of `order`'s candidates, keeps the lowest objective and runs the
/// worst-vertex passes on it; records the steps, passes and layer-candidate distances in
/// `report`.
pub(super) fn optimize_closest(
    candidates: &[Candidate],
    order: &[usize],
    goal: &Goal,
    report: &mut Report,
    observer: &dyn Observer,
) -> Result<Optimized> {
    let target = goal.target;
    let inverse_options = InverseOptions {
        far_distance: goal.config.accuracy_goal_pct / 100.0 * goal.diagonal,
        ..InverseOptions::default()
    };
    // The best candidate so far, with its equilibrium model (the worst-vertex passes reuse it)
    // and its start's distance when that was not θ2 = 0.
    let mut best: Option<(usize, InverseResult, ShellEquilibrium, Option<Distance>)> = None;
    let mut gauss_newton = 0;
    for &candidate in order {
        let mut forward =
            ShellEquilibrium::new(&candidates[candidate].model, NewtonOptions::default())?;
        let started = Instant::now();
        let start = optimization_start(&candidates[candidate], &mut forward, goal);
        let start_distance = start
            .matched
            .then(|| distances(target, &to_points(&start.x)).1);
        let result = inverse::optimize(
            &mut forward,
            &goal.objective,
            &start.theta,
            &start.x,
            &inverse_options,
            step_reporter(observer, Stage::Optimization, started),
        )?;
        gauss_newton += result.iterations;
        observer.optimization_finished(&optimization_timings(&result, &forward));
        if goal.config.layers == Layers::Auto {
            report.layer_candidates[candidate].distance_optimized =
                Some(distances(target, &to_points(&result.positions)).1);
        }
        let value = |r: &InverseResult| goal.objective.value(&r.positions, &r.theta);
        if best
            .as_ref()
            .is_none_or(|(_, b, _, _)| value(&result) < value(b))
        {
            best = Some((candidate, result, forward, start_distance));
        }
    }
    let (chosen, result, mut forward, start_distance) =
        best.expect("at least one candidate is optimized");
    report.distance_start = start_distance;
    let optimized_steps = result.iterations;
    let worst = worst_vertex_passes(&mut forward, goal, result, &inverse_options, observer)?;
    gauss_newton += worst.result.iterations - optimized_steps;
    report.iterations.gauss_newton = gauss_newton;
    report.iterations.worst_vertex_passes = worst.passes;
    let percent = |mm: f64| 100.0 * mm / goal.diagonal;
    if worst.passes > 0 {
        report.distance_before_worst_vertex_passes = Some(Distance {
            avg_pct: percent(worst.average_before),
            max_pct: percent(worst.max_before),
        });
    }
    if worst.result.kept_start {
        observer.warning(&Warning::KeptFlatStart {
            target: goal.target_path.to_path_buf(),
        });
    }
    Ok(Optimized {
        chosen,
        result: worst.result,
    })
}

/// Where the θ2 optimization of one candidate starts.
struct Start {
    /// θ2 per vertex (radians).
    theta: Vec<f64>,
    /// Its equilibrium coordinates.
    x: Vec<f64>,
    /// True for the curvature-matched θ2, false for θ2 = 0.
    matched: bool,
}

/// θ2 = 0 (the candidate's equilibrium) when that plate is within the max-distance goal
/// everywhere; otherwise the closer, by the objective, of θ2 = 0 and the curvature-matched θ2
/// ([`inverse::start::curvature_matched_theta2`]) with its equilibrium solved from the target
/// (θ2 = 0 when that solve fails).
fn optimization_start(candidate: &Candidate, forward: &mut ShellEquilibrium, goal: &Goal) -> Start {
    let target = goal.target;
    let zero = Start {
        theta: vec![0.0; target.vertex_count()],
        x: candidate.x0.clone(),
        matched: false,
    };
    // A plate already near the target everywhere needs no other start: the matched one costs
    // an equilibrium solve and, on hemisphere-big, two more steps to the same plate.
    if candidate.distance.max_pct <= goal.config.max_distance_goal_pct {
        return zero;
    }
    let theta = inverse::start::curvature_matched_theta2(
        &candidate.model,
        target,
        goal.config.theta2_limit_rad,
    );
    let Ok(x) = forward.equilibrium(&theta, &to_coordinates(&target.positions)) else {
        return zero;
    };
    let matched = Start {
        theta,
        x,
        matched: true,
    };
    let value = |s: &Start| goal.objective.value(&s.x, &s.theta);
    if value(&matched) < value(&zero) {
        matched
    } else {
        zero
    }
}

/// The worst-vertex passes (run only while some vertex is beyond the farthest-vertex goal).
fn worst_vertex_passes(
    forward: &mut ShellEquilibrium,
    goal: &Goal,
    result: InverseResult,
    inverse_options: &InverseOptions,
    observer: &dyn Observer,
) -> Result<inverse::worst::WorstVertexPasses> {
    let max_goal = goal.config.max_distance_goal_pct / 100.0 * goal.diagonal;
    let percent = |mm: f64| 100.0 * mm / goal.diagonal;
    inverse::worst::reduce_worst_distance(
        forward,
        &goal.objective,
        result,
        max_goal,
        // The passes trade average for maximum: they stop at the first slow progress, and a
        // pass whose plate the solve from the target does not reproduce ends there (its
        // verified plate competes) rather than optimizing again from that landing.
        &InverseOptions {
            far_distance: f64::INFINITY,
            target_restarts: 0,
            ..inverse_options.clone()
        },
        step_reporter(observer, Stage::WorstVertexPass, Instant::now()),
        |p: PassReport| {
            observer.worst_vertex_pass(&WorstVertexPass {
                pass: p.pass,
                avg_pct: percent(p.average),
                max_pct: percent(p.max),
                kept: p.kept,
            })
        },
    )
}

/// The Gauss-Newton step callback of `stage`, forwarding to `observer`.
fn step_reporter(
    observer: &dyn Observer,
    stage: Stage,
    started: Instant,
) -> impl FnMut(StepReport) + '_ {
    move |step| {
        observer.gauss_newton_step(&GaussNewtonStep {
            stage,
            step,
            elapsed_s: started.elapsed().as_secs_f64(),
        })
    }
}

fn optimization_timings(result: &InverseResult, forward: &ShellEquilibrium) -> OptimizationTimings {
    let t = &result.timings;
    OptimizationTimings {
        total_s: result.seconds,
        steps_s: t.steps_s,
        kkt_s: t.kkt_s,
        trials: t.trials,
        trials_s: t.trials_s,
        equilibrium_solves: forward.solves,
        newton_iterations: forward.newton_iterations,
    }
}

/// The objective of `plate`'s target with `config`'s regularization and θ2 limit.
pub(super) fn objective(target: &TriMesh, config: &DesignConfig) -> Objective {
    let (w, w_smooth) = config.theta2_weights();
    objective_for_target(target, w, w_smooth, config.theta2_limit_rad)
}
