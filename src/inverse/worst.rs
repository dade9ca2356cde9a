//! Worst-vertex passes after the θ2 optimization: our addition to METHOD.md §4
//! (`docs/method.md`).
//!
//! METHOD.md's objective weighs each vertex's squared distance by its lumped area, so a few
//! vertices can end far from the target while the average is small: on the 100 × 10 mm cap
//! a rim rolls 5.6 mm (3.97 % of the diagonal) at an average of 0.28 %. Weighting those
//! vertices more finds plates whose farthest vertex is much closer for a slightly larger
//! average. When the farthest vertex is beyond the goal, the optimization runs again from
//! the best plate so far, with the weight of every vertex farther than half the goal
//! multiplied by (d / (goal/2))², the factors of earlier passes kept (iteratively reweighted
//! least squares, a step of Lawson's algorithm towards the minimax fit, restricted to the far
//! vertices). A pass's plate replaces the best only if it is stable from the target, lowers
//! the maximum and keeps the average within [`AVERAGE_GROWTH_LIMIT`]. A pass that fails
//! leaves the factors raised, so the next one pulls the same vertices harder; one whose
//! optimization returns its start (nothing its solve from the target reaches beats the best
//! plate), or that is kept but brings the maximum barely closer to the goal
//! ([`MIN_PASS_GAIN`]), ends the passes.
//!
//! Shallow targets at 10 layers are multistable (their rims roll one way or the other), and
//! which pass succeeds varies with the mesh: see `docs/method.md`.

use super::{optimize, EquilibriumModel, InverseOptions, InverseResult, Objective, StepReport};
use crate::Result;

/// Default goal for the farthest vertex (% of the target's bounding-box diagonal): the
/// passes run only when the optimized plate ends farther than this at some vertex.
pub const DEFAULT_MAX_DISTANCE_GOAL_PCT: f64 = 3.0;

/// At most this many passes (each a whole optimization, warm-started): one is usually enough,
/// a coarse mesh can need three (docs/method.md).
pub const MAX_PASSES: usize = 3;

/// Vertices farther than this fraction of the goal get heavier: only those beyond the goal
/// moved the maximum too little, much lower values weigh most of the plate and move it
/// erratically (docs/method.md).
pub const REWEIGHT_FROM: f64 = 0.5;

/// A pass's plate is kept only if its average distance is at most this multiple of the
/// optimized plate's: the passes trade some average for the maximum, not all of it (the
/// cap: 0.284 → 0.380 %).
pub const AVERAGE_GROWTH_LIMIT: f64 = 1.5;

/// A kept pass that lowers the farthest vertex by less than this fraction of its excess over
/// the goal ends the passes: heavier weights on the same vertices gain less still (the
/// 50,896-face noisy saddle: 3.15 → 3.109 → 3.103 → 3.100 %, its third pass 43 s), while
/// the passes that reach the goal gain far more (the coarse cap: 3.93 → 3.36 %, 61 % of its
/// excess).
pub const MIN_PASS_GAIN: f64 = 0.1;

/// What [`reduce_worst_distance`] did.
#[derive(Debug, Clone)]
pub struct WorstVertexPasses {
    /// The plate with the smallest maximum distance (the optimized one when no pass beat it).
    /// Its iteration count, seconds and timings cover the optimization and every pass; its
    /// objective history is that of the run that produced it.
    pub result: InverseResult,
    /// Passes run.
    pub passes: usize,
    /// Largest vertex distance before the passes (the positions' unit).
    pub max_before: f64,
    /// Average vertex distance before the passes.
    pub average_before: f64,
}

/// What [`reduce_worst_distance`] tells its caller after each pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassReport {
    /// Passes run so far, this one included (from 1).
    pub pass: usize,
    /// Average vertex distance of the pass's plate (the positions' unit).
    pub average: f64,
    /// Largest vertex distance of the pass's plate.
    pub max: f64,
    /// Whether the pass's plate became the best so far.
    pub kept: bool,
}

/// Runs worst-vertex passes on `optimized` (the result of [`optimize`] on `objective`) while
/// its farthest vertex is beyond `goal` (the positions' unit). `on_step` gets each pass's
/// Gauss-Newton steps as [`optimize`] reports them, `on_pass` each pass's outcome.
pub fn reduce_worst_distance<M: EquilibriumModel>(
    model: &mut M,
    objective: &Objective,
    optimized: InverseResult,
    goal: f64,
    options: &InverseOptions,
    mut on_step: impl FnMut(StepReport),
    mut on_pass: impl FnMut(PassReport),
) -> Result<WorstVertexPasses> {
    let before = objective.distance_stats(&optimized.positions);
    let (max_before, average_before) = (before.max, before.average);
    let threshold = REWEIGHT_FROM * goal;
    let base_total: f64 = objective.position_mass.iter().step_by(3).sum();
    // Per-vertex weight factors over METHOD.md's lumped areas, kept across passes.
    let mut factors = vec![1.0; optimized.positions.len() / 3];
    let mut weighted = objective.clone();
    let mut best_max = max_before;
    let mut passes = 0;
    let (mut iterations, mut seconds) = (optimized.iterations, optimized.seconds);
    let mut timings = optimized.timings.clone();
    let mut best = optimized;
    while best_max > goal && passes < MAX_PASSES {
        // From the best plate's distances: after a pass that failed, the same far vertices
        // weigh more again, so the next pass pulls them harder.
        for (factor, d) in factors
            .iter_mut()
            .zip(objective.vertex_distances(&best.positions))
        {
            *factor *= (d / threshold).max(1.0).powi(2);
        }
        let total: f64 = objective
            .position_mass
            .iter()
            .step_by(3)
            .zip(&factors)
            .map(|(m, f)| m * f)
            .sum();
        // Same total mass as METHOD.md's M, so the regularization weighs as much as before.
        let scale = base_total / total;
        for ((w, m), f) in weighted
            .position_mass
            .iter_mut()
            .zip(&objective.position_mass)
            .zip(factors.iter().flat_map(|f| [f; 3]))
        {
            *w = m * f * scale;
        }
        // A pass is an attempt: when its solves fail, the plate optimized so far stands.
        let Ok(next) = optimize(
            model,
            &weighted,
            &best.theta,
            &best.positions,
            options,
            &mut on_step,
        ) else {
            break;
        };
        passes += 1;
        iterations += next.iterations;
        seconds += next.seconds;
        timings.steps_s += next.timings.steps_s;
        timings.kkt_s += next.timings.kkt_s;
        timings.trials += next.timings.trials;
        timings.trials_s += next.timings.trials_s;
        let stats = objective.distance_stats(&next.positions);
        let (worst, average) = (stats.max, stats.average);
        // A plate that would not stay in that shape is no plate.
        let stable = model.is_stable(&next.positions, &next.theta);
        let kept_average = average <= AVERAGE_GROWTH_LIMIT * average_before;
        let kept = stable && kept_average && worst < best_max;
        on_pass(PassReport {
            pass: passes,
            average,
            max: worst,
            kept,
        });
        let returned_start = next.kept_start;
        let small_gain = kept && best_max - worst < MIN_PASS_GAIN * (best_max - goal);
        if kept {
            best_max = worst;
            best = next;
            // It is not the θ = 0 plate the optimization may have kept, whatever its pass did.
            best.kept_start = false;
        }
        if returned_start || small_gain {
            // Nothing the solve from the target reproduces beats the best plate even under
            // these weights, or barely: heavier ones start from it and find as little.
            break;
        }
    }
    best.iterations = iterations;
    best.seconds = seconds;
    best.timings = timings;
    Ok(WorstVertexPasses {
        result: best,
        passes,
        max_before,
        average_before,
    })
}
