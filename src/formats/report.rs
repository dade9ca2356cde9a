//! `report.json`: what a `design` run measured (CONTRACT.md "Files"). Every field listed
//! by the contract is always present; stages not run leave zeros.

use crate::mesh::TriMesh;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The report of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Faces of the (subdivided) target.
    pub faces: usize,
    /// Vertices of the (subdivided) target.
    pub vertices: usize,
    /// Wall-clock seconds per phase.
    pub timings_s: Timings,
    /// Distance of the θ2 = 0 simulation to the target.
    pub distance_initial: Distance,
    /// Distance of the optimized simulation to the target.
    pub distance_optimized: Distance,
    /// Solver iteration counts.
    pub iterations: Iterations,
    /// Per-layer toolpath statistics.
    pub layers: Vec<LayerReport>,
    /// Filament length (mm).
    pub filament_mm: f64,
    /// Estimated print time (s).
    pub print_time_s: f64,
    /// Flattening distortion figures, when the flattening stage ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<Distortion>,
    /// What remeshing the target to its working resolution did (only when it was remeshed:
    /// above `--max-faces`, or badly shaped triangles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remeshing: Option<Remeshing>,
    /// Filament mass (g).
    #[serde(default)]
    pub filament_g: f64,
    /// Weight wM of θ2's mass in the regularization the optimization used.
    #[serde(default)]
    pub theta2_regularization: f64,
    /// Weight wL of θ2's gradient in that regularization.
    #[serde(default)]
    pub theta2_smoothness: f64,
    /// Largest |θ2| the optimization was allowed (radians).
    #[serde(default)]
    pub theta2_limit_rad: f64,
    /// Accuracy goal of the θ2 optimization (average distance, % of the bbox diagonal): above
    /// it the optimization stopped only on very slow progress.
    #[serde(default)]
    pub accuracy_goal_pct: f64,
    /// Goal for the farthest vertex (% of the bbox diagonal): beyond it, worst-vertex passes
    /// ran after the θ2 optimization.
    #[serde(default)]
    pub max_distance_goal_pct: f64,
    /// Distance after METHOD.md's θ2 optimization, before the worst-vertex passes (only when
    /// passes ran; `distance_optimized` is the distance after them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_before_worst_vertex_passes: Option<Distance>,
    /// Distance of the plate the θ2 optimization started from when that was the θ2 matched to
    /// the target's curvature (absent when it started from θ2 = 0, `distance_initial`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_start: Option<Distance>,
    /// Largest |θ2| of the written plate (radians).
    #[serde(default)]
    pub theta2_max_rad: f64,
    /// With `--layers auto`: each layer count tried and its distance with θ2 = 0.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub layer_candidates: Vec<LayerCandidate>,
    /// Distance of the as-printed plate (its layers along the printed curves, solved from the
    /// target) to the target: the accuracy a maker gets. Present once paths were made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_as_printed: Option<Distance>,
    /// How the as-printed plate was computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub as_printed: Option<AsPrintedReport>,
    /// The as-printed plate under seeded direction noise and λ scatter (absent with
    /// `--no-robustness`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robustness: Option<RobustnessReport>,
    /// Every accepted Gauss-Newton step, in the order taken (filled by the command line from
    /// the design's observer; empty when the caller did not record them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub convergence: Vec<ConvergenceStep>,
    /// What reproduces the run (filled by the command line).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub invocation: Option<Invocation>,
    /// What limits the plate's accuracy, measured on the target (present after a design).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feasibility: Option<Feasibility>,
}

/// What limits how close a plate of this material can land, measured on the target.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Feasibility {
    /// Whether the plate (as printed, else as designed) is within both distance goals.
    pub meets_goals: bool,
    /// Radius (mm) the plate curls to by itself along its paths (θ2 = 0): Δλ/(λ1·h) inverted.
    pub natural_curl_radius_mm: f64,
    /// Share of the vertices farther from the target than the accuracy goal (%).
    pub far_vertices_pct: f64,
    /// Each kind of region the plate cannot follow well, when the target has some.
    pub limits: Vec<FeasibilityLimit>,
    /// What to try, most promising first (empty when the goals are met).
    pub advice: Vec<String>,
}

/// One kind of region a plate of this material cannot follow well.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FeasibilityLimit {
    /// `in_plane` (lengths that λ1, λ2 cannot make), `tighter_than_curl` or
    /// `flatter_than_curl` (curvature far from the plate's own curl).
    pub kind: String,
    /// Share of the target's area (%).
    pub area_pct: f64,
    /// Share of the far vertices that lie there (%).
    pub far_vertices_pct: f64,
    /// The region's typical figure: the length error (%) for `in_plane`, the curvature
    /// radius (mm, area-weighted median) for the others.
    pub measure: f64,
    /// The finding in words.
    pub explanation: String,
}

/// One accepted Gauss-Newton step of the θ2 optimization.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceStep {
    /// `true` for a step of a worst-vertex pass, `false` for the optimization itself.
    pub worst_vertex_pass: bool,
    /// Steps of this optimization (or pass) so far, this one included (from 1).
    pub step: usize,
    /// Objective after the step.
    pub objective: f64,
    /// Gauss-Newton decrement of the step.
    pub decrement: f64,
    /// Seconds since this optimization (or pass) started.
    pub elapsed_s: f64,
}

/// The program and command line that produced a design.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Invocation {
    /// Program version.
    pub version: String,
    /// The command line, program first.
    pub command_line: Vec<String>,
    /// Printer profile (a shipped name or a file).
    pub printer: String,
    /// Material profile (a shipped name or a file).
    pub material: String,
    /// Trajectory plugin.
    pub trajectory: String,
    /// Ordering plugin.
    pub ordering: String,
}

/// How the as-printed plate was computed.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AsPrintedReport {
    /// Face-layer pairs no printed curve crossed, which took the nearest printed direction.
    pub faces_filled_from_nearest: usize,
    /// The same, per layer (bottom first).
    pub filled_per_layer: Vec<usize>,
    /// Newton iterations of the solve from the target.
    pub newton_iterations: usize,
    /// Whether the solve converged within its bounds.
    pub converged: bool,
    /// Whether the equilibrium is stable.
    pub stable: bool,
    /// Every trace of the paths, the first along the designed field, each after correcting
    /// the fields by how far the previous one's printed curves turned.
    #[serde(default)]
    pub traces: Vec<TraceReport>,
    /// Index in `traces` of the paths kept (those whose printed plate lands closest).
    #[serde(default)]
    pub chosen_trace: usize,
}

/// One trace of the paths.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TraceReport {
    /// Distance of its printed plate to the target.
    pub distance: Distance,
    /// Area-weighted mean angle (degrees, over faces and layers) between its printed curves
    /// and the designed field.
    pub mean_turn_deg: f64,
}

/// The as-printed plate under perturbations.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobustnessReport {
    /// Number of draws.
    pub draws: usize,
    /// Standard deviation of the white direction noise per face and layer (degrees).
    pub direction_noise_deg: f64,
    /// Half-width of the uniform scatter of λ1 and λ2, one value each per draw (%).
    pub lambda_scatter_pct: f64,
    /// Seed of the draws.
    pub seed: u64,
    /// 90th percentile over the draws of the average, and of the maximum, distance.
    pub p90: Distance,
    /// Each draw's distance.
    pub distances: Vec<Distance>,
    /// Draws whose solve converged within its bounds.
    pub converged_draws: usize,
}

/// A layer count `--layers auto` tried.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LayerCandidate {
    /// Number of layers.
    pub layers: u32,
    /// Distance of the plate with θ2 = 0, simulated from the target.
    pub distance_initial: Distance,
    /// Distance after the θ2 optimization, for the counts that were optimized.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_optimized: Option<Distance>,
}

/// Wall seconds per phase.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Flattening (Tutte, ARAP, anisotropic map, smoothing).
    pub parameterization: f64,
    /// Equilibrium solve with θ2 = 0.
    pub simulation: f64,
    /// θ2 optimization with all its solves.
    pub optimization: f64,
    /// Trajectory generation, summed over layers.
    pub trajectories: f64,
    /// Ordering, summed over layers.
    pub ordering: f64,
    /// G-code writing.
    pub gcode: f64,
    /// As-printed plate: printed directions measured and solved.
    #[serde(default)]
    pub as_printed: f64,
    /// The robustness draws.
    #[serde(default)]
    pub robustness: f64,
    /// Whole run.
    pub total: f64,
}

/// Average and maximum per-vertex distance, in % of the target's bounding-box diagonal.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Distance {
    /// Mean distance (%).
    pub avg_pct: f64,
    /// Largest distance (%).
    pub max_pct: f64,
}

/// Iteration counts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Iterations {
    /// Newton iterations of the θ2 = 0 equilibrium solve.
    pub newton_initial: usize,
    /// Sparse Gauss-Newton steps of the θ2 optimization (worst-vertex passes included).
    pub gauss_newton: usize,
    /// Worst-vertex passes run after the θ2 optimization (see `--max-distance-goal`).
    #[serde(default)]
    pub worst_vertex_passes: usize,
}

/// One layer's toolpath statistics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LayerReport {
    /// 1-based layer index.
    pub index: u32,
    /// Layer top height (mm).
    pub z_mm: f64,
    /// Number of paths.
    pub paths: usize,
    /// Extruding length (mm).
    pub print_mm: f64,
    /// Travel length (mm).
    pub travel_mm: f64,
    /// Retractions.
    pub retractions: usize,
}

/// Flattening distortion: |σ − target| per singular value over faces.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Distortion {
    /// Mean |σ_big − 1/λ1|.
    pub big_mean: f64,
    /// Max |σ_big − 1/λ1|.
    pub big_max: f64,
    /// Mean |σ_small − 1/λ2|.
    pub small_mean: f64,
    /// Max |σ_small − 1/λ2|.
    pub small_max: f64,
}

/// The remeshing of the target to its working resolution, distances at the design's scale.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Remeshing {
    /// Faces of the target as read (scaled).
    pub input_faces: usize,
    /// Faces after remeshing.
    pub output_faces: usize,
    /// Edge length the remeshing aimed at (mm).
    pub target_edge_mm: f64,
    /// Largest distance between the remeshed and the input surface, sampled both ways (mm).
    pub max_deviation_mm: f64,
    /// Mean of those distances (mm).
    pub mean_deviation_mm: f64,
    /// `max_deviation_mm` in % of the remeshed target's bounding-box diagonal.
    pub max_deviation_pct: f64,
    /// `mean_deviation_mm` in % of that diagonal.
    pub mean_deviation_pct: f64,
    /// Largest distance between the two outlines (boundary loops), both ways (mm).
    pub boundary_deviation_mm: f64,
    /// Smallest triangle angle of the input (degrees).
    pub min_angle_before_deg: f64,
    /// Smallest triangle angle after remeshing (degrees).
    pub min_angle_after_deg: f64,
    /// Wall-clock seconds of the remeshing.
    pub time_s: f64,
}

impl Remeshing {
    /// The figures of `done`, with percentages of `diagonal_mm` (> 0) and its time.
    pub fn new(done: &crate::mesh::RemeshReport, diagonal_mm: f64, time_s: f64) -> Self {
        let pct = |mm: f64| 100.0 * mm / diagonal_mm;
        Remeshing {
            input_faces: done.input_faces,
            output_faces: done.output_faces,
            target_edge_mm: done.target_edge_mm,
            max_deviation_mm: done.deviation.max_mm,
            mean_deviation_mm: done.deviation.mean_mm,
            max_deviation_pct: pct(done.deviation.max_mm),
            mean_deviation_pct: pct(done.deviation.mean_mm),
            boundary_deviation_mm: done.boundary_deviation_mm,
            min_angle_before_deg: done.min_angle_before_deg,
            min_angle_after_deg: done.min_angle_after_deg,
            time_s,
        }
    }
}

/// Per-vertex distances and their average and maximum in % of the target's bbox diagonal.
pub fn distances(target: &TriMesh, shape: &[Vector3<f64>]) -> (Vec<f64>, Distance) {
    let d: Vec<f64> = target
        .positions
        .iter()
        .zip(shape)
        .map(|(a, b)| (a - b).norm())
        .collect();
    let diag = target.bounding_box_diagonal();
    let stats = crate::numerics::DistanceStats::of(&d);
    (
        d,
        Distance {
            avg_pct: 100.0 * stats.average / diag,
            max_pct: 100.0 * stats.max / diag,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_report_has_every_contract_field() {
        let value = serde_json::to_value(Report::default()).unwrap();
        for key in [
            "faces",
            "vertices",
            "timings_s",
            "distance_initial",
            "distance_optimized",
            "iterations",
            "layers",
            "filament_mm",
            "print_time_s",
        ] {
            assert!(value.get(key).is_some(), "missing {key}");
        }
        for key in [
            "parameterization",
            "simulation",
            "optimization",
            "trajectories",
            "ordering",
            "gcode",
            "total",
        ] {
            assert!(
                value["timings_s"].get(key).is_some(),
                "missing timings_s.{key}"
            );
        }
        assert!(value["iterations"].get("newton_initial").is_some());
        assert!(value["distance_initial"].get("avg_pct").is_some());
    }

    #[test]
    fn round_trip() {
        let mut r = Report {
            faces: 3,
            ..Default::default()
        };
        r.layers.push(LayerReport {
            index: 1,
            z_mm: 0.08,
            paths: 2,
            print_mm: 10.5,
            travel_mm: 1.0,
            retractions: 0,
        });
        let text = serde_json::to_string(&r).unwrap();
        assert_eq!(serde_json::from_str::<Report>(&text).unwrap(), r);
    }
}
