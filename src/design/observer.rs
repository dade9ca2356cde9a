//! What a design run tells its caller while it works: the phase it is in, each optimization
//! step, each path trace, and its warnings. The library never prints; the command line shows
//! these as spinners and stderr lines.

use crate::formats::report::Distance;
use crate::inverse::StepReport;
use std::path::PathBuf;

/// A phase of [`super::compute`] and [`super::print_paths`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Loading, scaling, subdividing and flattening the target.
    Flatten,
    /// The equilibrium with θ2 = 0 (per layer-count candidate).
    Simulate,
    /// The θ2 optimization and its worst-vertex passes.
    OptimizeTheta2,
    /// Tracing and ordering the paths, and the plate as printed along them.
    Paths,
}

impl Phase {
    /// A short lowercase name ("flatten", "optimize θ2", …).
    pub fn name(self) -> &'static str {
        match self {
            Phase::Flatten => "flatten",
            Phase::Simulate => "simulate",
            Phase::OptimizeTheta2 => "optimize θ2",
            Phase::Paths => "toolpaths and as printed",
        }
    }
}

/// Which optimization a Gauss-Newton step belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The θ2 optimization itself (METHOD.md §5).
    Optimization,
    /// A worst-vertex pass after it.
    WorstVertexPass,
}

/// One accepted Gauss-Newton step of the θ2 optimization.
#[derive(Debug, Clone, Copy)]
pub struct GaussNewtonStep {
    /// Which optimization.
    pub stage: Stage,
    /// The step's number, objective, decrement and length.
    pub step: StepReport,
    /// Seconds since this optimization (or pass) started.
    pub elapsed_s: f64,
}

/// Where the time of one θ2 optimization went.
#[derive(Debug, Clone, Copy)]
pub struct OptimizationTimings {
    /// Whole optimization (s).
    pub total_s: f64,
    /// Computing steps (s), of which [`Self::kkt_s`] in the KKT solves.
    pub steps_s: f64,
    /// KKT solves (s).
    pub kkt_s: f64,
    /// Line-search trials.
    pub trials: usize,
    /// Line-search trials (s).
    pub trials_s: f64,
    /// Equilibrium solves.
    pub equilibrium_solves: usize,
    /// Newton iterations of those solves.
    pub newton_iterations: usize,
}

/// One worst-vertex pass, kept or not.
#[derive(Debug, Clone, Copy)]
pub struct WorstVertexPass {
    /// Pass number from 1.
    pub pass: usize,
    /// Average distance after it (% of the bounding-box diagonal).
    pub avg_pct: f64,
    /// Farthest vertex after it (%).
    pub max_pct: f64,
    /// Whether the pass's result was kept.
    pub kept: bool,
}

/// Something the user should know about a finished design.
#[derive(Debug, Clone, PartialEq)]
pub enum Warning {
    /// The optimization ended farther from the target than θ2 = 0 (a multistable shell):
    /// the plate keeps θ2 = 0.
    KeptFlatStart {
        /// The target file.
        target: PathBuf,
    },
    /// The as-printed solve stopped at its bounds; its distance is that of the last iterate.
    AsPrintedUnsettled {
        /// Newton iteration bound.
        max_iterations: usize,
        /// Time bound (s).
        time_limit_s: f64,
        /// Iterations run.
        iterations: usize,
    },
    /// Some robustness draws stopped at their bounds.
    RobustnessUnsettled {
        /// Draws that did not settle.
        unsettled: usize,
        /// All draws.
        draws: usize,
    },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Warning::KeptFlatStart { target } => write!(
                f,
                "{}: the θ2 optimization ended on a shape farther from the target than θ2 = 0 \
                 (the shell is multistable); the plate keeps θ2 = 0",
                target.display()
            ),
            Warning::AsPrintedUnsettled {
                max_iterations,
                time_limit_s,
                iterations,
            } => write!(
                f,
                "the as-printed plate did not settle within {max_iterations} Newton iterations \
                 or {time_limit_s:.0} s ({iterations} run); its distance is that of the last iterate"
            ),
            Warning::RobustnessUnsettled { unsettled, draws } => write!(
                f,
                "{unsettled} of {draws} robustness draws did not settle within their bounds"
            ),
        }
    }
}

/// Receives a design run's progress. Every method has an empty default, so an observer
/// implements only what it shows; [`Silent`] shows nothing. Methods take `&self` because
/// several callbacks of one phase hold the observer at once: use interior mutability.
pub trait Observer {
    /// `phase` starts; the previous phase, if any, has finished.
    fn phase_started(&self, _phase: Phase) {}
    /// `phase` has finished.
    fn phase_finished(&self, _phase: Phase) {}
    /// A Gauss-Newton step was accepted.
    fn gauss_newton_step(&self, _step: &GaussNewtonStep) {}
    /// A θ2 optimization (one per layer-count candidate) finished.
    fn optimization_finished(&self, _timings: &OptimizationTimings) {}
    /// A worst-vertex pass finished.
    fn worst_vertex_pass(&self, _pass: &WorstVertexPass) {}
    /// A path trace's plate as printed was solved.
    fn trace(&self, _distance: &Distance) {}
    /// A warning about the result.
    fn warning(&self, _warning: &Warning) {}
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Observer for Silent {}
