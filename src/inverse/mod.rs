//! Inverse design of θ2 (METHOD.md §4): find the through-thickness rotation of the paths,
//! per vertex, whose equilibrium shape is closest to the target.
//!
//! Objective E(θ) = (x − x_T)ᵀ M (x − x_T) + wM θᵀ Mθ θ + wL θᵀ L θ subject to ∂W/∂x = 0.
//! The gradient comes from the adjoint method; steps from Sparse Gauss-Newton (Zehnder et al.
//! 2021): the symmetric indefinite system
//! `[[2M, 0, Hxx], [0, R, Hxθᵀ], [Hxx, Hxθ, 0]] · [Δx; Δθ; μ] = [0; −g; 0]`, R = 2wM·Mθ + 2wL·L,
//! over the free coordinates. Δx is eliminated and the remaining quasi-definite system is
//! factorized by a sparse LDLᵀ whose symbolic analysis is reused (`kkt`); a general sparse LU
//! of the full system is the fallback when the equilibrium Hessian is singular. The line
//! search re-solves the equilibrium warm-started at x + s·Δx for each trial θ + s·Δθ.
//!
//! The forward model is reached through [`EquilibriumModel`], so the optimizer is tested on
//! models with known answers as well as on the shell simulation.

mod kkt;
pub mod orientation;
pub mod shell;
pub mod start;
pub mod worst;

use crate::numerics::{self, CholeskySolver, DistanceStats, FreeDofs, LuSolver, SparseMatrix};
use crate::{Error, Result};
use std::time::Instant;

/// What the optimizer needs from a forward model W(x, θ).
pub trait EquilibriumModel {
    /// Number of position coordinates (3 × vertices).
    fn position_count(&self) -> usize;
    /// Number of design parameters θ.
    fn parameter_count(&self) -> usize;
    /// Position coordinates held fixed (rigid motions removed), sorted.
    fn fixed_coordinates(&self) -> Vec<usize>;
    /// Equilibrium positions for `theta`, starting from `x_start` (fixed coordinates keep
    /// their values from `x_start`).
    fn equilibrium(&mut self, theta: &[f64], x_start: &[f64]) -> Result<Vec<f64>>;
    /// [`EquilibriumModel::equilibrium`] for a line-search trial: may give up with an error
    /// after `max_iterations` solver iterations. A trial whose warm start x + s·Δx is that far
    /// from its equilibrium lies where the linearization is poor, and is rejected anyway.
    /// `refuse` tells, from positions, that the trial will be rejected: the model may offer
    /// it nearly converged positions and give up (an error) when it refuses them.
    fn trial_equilibrium(
        &mut self,
        theta: &[f64],
        x_start: &[f64],
        max_iterations: usize,
        refuse: &dyn Fn(&[f64]) -> bool,
    ) -> Result<Vec<f64>> {
        let _ = (max_iterations, refuse);
        self.equilibrium(theta, x_start)
    }
    /// ∂²W/∂x² (full symmetric storage, `position_count` square) and ∂²W/∂x∂θ
    /// (`position_count × parameter_count`) at (x, θ).
    fn second_derivatives(&self, x: &[f64], theta: &[f64]) -> Result<(SparseMatrix, SparseMatrix)>;
    /// [`EquilibriumModel::second_derivatives`] over the free coordinates only (increasing
    /// order; rows and columns of fixed coordinates removed). The default restricts the full
    /// matrices; a model may reuse what its last equilibrium solve assembled.
    fn free_second_derivatives(
        &mut self,
        x: &[f64],
        theta: &[f64],
    ) -> Result<(SparseMatrix, SparseMatrix)> {
        let free = FreeDofs::all_but(self.position_count(), &self.fixed_coordinates());
        let (hxx, hxt) = self.second_derivatives(x, theta)?;
        Ok((free.restrict(&hxx, true), free.restrict(&hxt, false)))
    }
    /// ∂²W/∂x² with every element Hessian projected onto the PSD cone, for when the exact
    /// Hessian cannot be factorized.
    fn projected_hessian(&self, x: &[f64], theta: &[f64]) -> Result<SparseMatrix>;

    /// Factorizes the free block of ∂²W/∂x² at (x, θ), plus 1e-10 on the diagonal, with the
    /// model's own solver, for [`EquilibriumModel::solve_hessian`]. False (the default) when
    /// the model has no such solver or the matrix is not positive definite; the generic
    /// sparse factorizations are used then.
    fn factorize_hessian(&mut self, _x: &[f64], _theta: &[f64]) -> bool {
        false
    }

    /// Like [`EquilibriumModel::factorize_hessian`] for an exact Hessian that is not positive
    /// definite (an equilibrium that is not a strict minimum), as a symmetric indefinite
    /// factorization in the model's own memory; false when the model has none or it fails.
    fn factorize_hessian_indefinite(&mut self, _x: &[f64], _theta: &[f64]) -> bool {
        false
    }

    /// Whether `x`, an equilibrium of θ, is stable: a strict local minimum of W, its exact
    /// Hessian's free block positive definite. The default, true, suits models whose
    /// equilibria are all stable.
    fn is_stable(&mut self, _x: &[f64], _theta: &[f64]) -> bool {
        true
    }

    /// Solves with the factorization of the last successful
    /// [`EquilibriumModel::factorize_hessian`], over the free coordinates in increasing order.
    fn solve_hessian(&mut self, rhs: &[f64]) -> Vec<f64> {
        rhs.to_vec()
    }
}

/// The objective's data.
#[derive(Debug, Clone)]
pub struct Objective {
    /// Target positions x_T (3 × vertices).
    pub target: Vec<f64>,
    /// Diagonal of M: lumped target vertex areas over the total area, per coordinate.
    pub position_mass: Vec<f64>,
    /// Diagonal of Mθ: lumped target vertex areas (mm²).
    pub parameter_mass: Vec<f64>,
    /// Positive semi-definite cotangent Laplacian of the target (parameters × parameters).
    pub laplacian: SparseMatrix,
    /// wM.
    pub w_mass: f64,
    /// wL.
    pub w_laplacian: f64,
    /// Largest |θ| (radians) the parameters should take; beyond it a stiff penalty
    /// [`LIMIT_WEIGHT`]·Σ Mθ (|θ| − limit)² applies. `f64::INFINITY`: no limit.
    pub theta_limit: f64,
}

/// Weight of the penalty on |θ| beyond [`Objective::theta_limit`], a thousand times the
/// default regularization: an excess of 0.05 rad over the whole plate costs as much as the
/// θ2 = 0 distance term of the hat.
pub const LIMIT_WEIGHT: f64 = 1.0;

/// Default [`Objective::theta_limit`] for θ2 (radians). METHOD.md §3's rest curvature is
/// linear in θ2, while the layers' directions, θ1 ± θ2/2 at the faces, make the real twist
/// follow sin(2·angle): the through-thickness moment of the layers' metrics is 0.90 of the
/// linear model's at θ2 = 1 rad, 0.65 at 2 rad and 0.19 at 3.57 rad, where the θ2 optimization
/// of the hat goes when it is barely regularized (wM = wL = 1e-5).
pub const DEFAULT_THETA2_LIMIT: f64 = 1.0;

/// Default accuracy goal of `design` (average vertex distance, % of the target's bounding-box
/// diagonal): while the plate is farther, the θ2 optimization stops only on very slow progress
/// ([`InverseOptions::far_stall_fraction`]). Every Table 1 model ends below it at the 1 % stall
/// rule (0.05–0.27 %), so it only lets targets that are still far keep going.
pub const DEFAULT_ACCURACY_GOAL_PCT: f64 = 0.3;

impl Objective {
    /// Distance term (x − x_T)ᵀ M (x − x_T).
    pub fn distance_term(&self, x: &[f64]) -> f64 {
        x.iter()
            .zip(&self.target)
            .zip(&self.position_mass)
            .map(|((xi, ti), mi)| mi * (xi - ti) * (xi - ti))
            .sum()
    }

    /// Euclidean distance between `x` and the target at each vertex (three coordinates each).
    pub fn vertex_distances(&self, x: &[f64]) -> Vec<f64> {
        x.chunks_exact(3)
            .zip(self.target.chunks_exact(3))
            .map(|(p, q)| {
                let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .collect()
    }

    /// Average of [`Objective::vertex_distances`], unweighted: the average that report.json
    /// gives (in % of the bbox diagonal).
    pub fn average_vertex_distance(&self, x: &[f64]) -> f64 {
        self.distance_stats(x).average
    }

    /// Average and largest of [`Objective::vertex_distances`] (the positions' unit).
    pub fn distance_stats(&self, x: &[f64]) -> DistanceStats {
        DistanceStats::of(&self.vertex_distances(x))
    }

    /// Regularization wM θᵀMθθ + wL θᵀLθ.
    pub fn regularization(&self, theta: &[f64]) -> f64 {
        let mass: f64 = theta
            .iter()
            .zip(&self.parameter_mass)
            .map(|(t, m)| m * t * t)
            .sum();
        let lap = numerics::dot(theta, &numerics::mul_vec(&self.laplacian, theta));
        let beyond: f64 = theta
            .iter()
            .zip(&self.parameter_mass)
            .map(|(t, m)| m * self.excess(*t).powi(2))
            .sum();
        self.w_mass * mass + self.w_laplacian * lap + LIMIT_WEIGHT * beyond
    }

    /// How far |θ| is beyond the limit, with θ's sign (0 within it).
    fn excess(&self, theta: f64) -> f64 {
        theta.signum() * (theta.abs() - self.theta_limit).max(0.0)
    }

    /// R = 2wM·Mθ + 2wL·L (+ the limit penalty's curvature where |θ| is beyond it), the
    /// Hessian of the regularization at `theta` (full symmetric storage; the same pattern for
    /// every θ).
    pub fn regularization_matrix(&self, theta: &[f64]) -> SparseMatrix {
        let mut e: Vec<(usize, usize, f64)> = numerics::entries(&self.laplacian)
            .map(|(r, c, v)| (r, c, 2.0 * self.w_laplacian * v))
            .collect();
        e.extend(
            self.parameter_mass
                .iter()
                .zip(theta)
                .enumerate()
                .map(|(i, (w, t))| {
                    let beyond = if self.excess(*t) != 0.0 {
                        LIMIT_WEIGHT
                    } else {
                        0.0
                    };
                    (i, i, 2.0 * (self.w_mass + beyond) * w)
                }),
        );
        numerics::from_triplets(self.parameter_mass.len(), self.parameter_mass.len(), &e)
    }

    /// Gradient of the regularization.
    fn regularization_gradient(&self, theta: &[f64]) -> Vec<f64> {
        let lap = numerics::mul_vec(&self.laplacian, theta);
        theta
            .iter()
            .zip(&self.parameter_mass)
            .zip(&lap)
            .map(|((t, m), l)| {
                2.0 * self.w_mass * m * t
                    + 2.0 * self.w_laplacian * l
                    + 2.0 * LIMIT_WEIGHT * m * self.excess(*t)
            })
            .collect()
    }

    /// E(x, θ).
    pub fn value(&self, x: &[f64], theta: &[f64]) -> f64 {
        self.distance_term(x) + self.regularization(theta)
    }
}

/// Default weight wM of θ2's mass in the regularization. METHOD.md §4 uses wM = wL = 0.01; with it the
/// regularization, not the solver, limits the accuracy (on the saddle the θ2 mass term ends as
/// large as the distance term). What keeps θ2 where the model holds is the limit
/// [`DEFAULT_THETA2_LIMIT`]; the regularization only smooths it. At 0.001 the hat stopped at
/// a fold of its equilibrium branch (0.967 / 6.43 %, |θ2| ≤ 0.36 rad); at 1e-5 with the
/// limit it reaches 0.226 / 1.068 % (`docs/method.md`).
pub const DEFAULT_REGULARIZATION: f64 = 1e-5;

/// Default weight wL of θ2's gradient (θ2ᵀLθ2, L the target's cotangent Laplacian). A θ2
/// that turns sharply from vertex to vertex cannot be printed: straight stripe segments
/// within a face cannot follow it, and the shape it gives at the plate's resolution does
/// not survive a finer one. At 1e-3, with wM at its default, every Table 1 model lands
/// closer as designed and as printed than with wL = wM = 1e-5, in fewer Gauss-Newton steps
/// (`docs/method.md`, "θ2 smoothness").
pub const DEFAULT_SMOOTHNESS: f64 = 1e-3;

/// Largest system (unknowns) the generic sparse LU fallbacks may factorize, for equilibria
/// whose Hessian is singular or indefinite. Its fill grows far faster than the Cholesky's
/// (gigabytes on the hat, docs/method.md). Larger systems take the projected Hessian and
/// steepest descent instead.
const GENERIC_LU_MAX_UNKNOWNS: usize = 12_000;

/// A Gauss-Newton step whose predicted decrease ½|gᵀΔθ| exceeds this multiple of the
/// objective is not searched along. The Gauss-Newton model is a sum of squares (the
/// linearized distance plus the quadratic regularization), so in exact arithmetic a full step
/// lowers it by at most the objective itself; a step predicting more comes from a nearly
/// singular system (a plate near a fold, where dx/dθ is huge), and the trials along it fail
/// or gain next to nothing: on a 26,528-face two-bump target such steps predicted 40 to 2·10⁷
/// times the objective; ten of their searches failed (100 trials, 93 s), one lowered the
/// objective by 0.03 %. The slack covers rounding.
const IMPOSSIBLE_DECREASE: f64 = 2.0;

/// Relative objective increase up to which the equilibrium re-solved from the target counts as
/// the same one as the warm-started chain's.
const TARGET_RESTART_TOLERANCE: f64 = 0.05;

/// Stopping and line-search settings.
#[derive(Debug, Clone)]
pub struct InverseOptions {
    /// Stop when the Gauss-Newton decrement ½|gᵀΔθ| falls below this.
    pub decrement_tolerance: f64,
    /// Gauss-Newton step cap.
    pub max_iterations: usize,
    /// Halvings of the step before the line search gives up.
    pub max_line_search_steps: usize,
    /// Stop as stalled when the last `stall_window` steps together lowered the objective by
    /// less than this fraction of it (within `far_distance` of the target; beyond twice that,
    /// `far_stall_fraction`; between, a geometric blend). A fraction in [0, 1); 0 never
    /// stalls. With the weak default regularization the last steps only creep along the θ2
    /// limit, so a tighter fraction buys little accuracy for many more steps
    /// (`docs/benchmarks.md`).
    pub stall_fraction: f64,
    /// While the average vertex distance to the target
    /// ([`Objective::average_vertex_distance`], in the positions' unit) is above this, the
    /// stall test moves from `stall_fraction` toward `far_stall_fraction`, reached at twice
    /// this distance: a plate still far from the target keeps improving slowly but
    /// usefully, one close to it only creeps along the θ2 limit. `f64::INFINITY`: always
    /// `stall_fraction`; 0: always `far_stall_fraction`.
    pub far_distance: f64,
    /// Stall fraction at twice `far_distance` and beyond (same range as `stall_fraction`):
    /// smaller, so that a plate still far from the target keeps going.
    pub far_stall_fraction: f64,
    /// Steps over which progress is measured for `stall_fraction`.
    pub stall_window: usize,
    /// Levenberg–Marquardt damping of the shape (see [`damped_gauss_newton_step`]), adapted
    /// to the accepted step length: a step the line search had to shorten to s makes the
    /// next one s times as long along it; full steps relax it. Convergence is always checked
    /// on the undamped step.
    pub adaptive_damping: bool,
    /// Newton iterations allowed to a line-search trial's equilibrium before the trial is
    /// rejected: a trial that needs many more than an accepted one does (a few to a dozen)
    /// is almost always rejected afterwards, so its solve is cut short.
    pub trial_iterations: usize,
    /// After convergence the equilibrium is always re-solved from the target positions (what
    /// `simulate --init target.obj` does on the written plate); when that lands on another
    /// equilibrium, the optimization continues from it at most this many times (0: never;
    /// the last plate along the chain that the solve from the target agrees with, or that
    /// landing, is returned). The returned positions are always a solve from the target, so
    /// the reported distance is the plate's: a warm-started chain can drift to a shape that
    /// the solve from the target does not reach. Each restart costs a further optimization run.
    pub target_restarts: usize,
    /// Memory of the Anderson acceleration of the Gauss-Newton iteration (0: off). Where the
    /// target is not reachable, Gauss-Newton misses the curvature of x(θ) weighted by the
    /// residual and converges only linearly, with full steps. While steps are full and undamped, the
    /// next point is first tried at the Anderson extrapolation of the last steps; the plain
    /// line search runs only when that point does not lower the objective.
    pub anderson_memory: usize,
}

impl Default for InverseOptions {
    fn default() -> Self {
        InverseOptions {
            decrement_tolerance: 1e-6,
            max_iterations: 200,
            max_line_search_steps: 10,
            stall_fraction: 1e-2,
            far_distance: f64::INFINITY,
            far_stall_fraction: 1e-3,
            stall_window: 5,
            adaptive_damping: true,
            trial_iterations: 15,
            target_restarts: 1,
            anderson_memory: 4,
        }
    }
}

/// Outcome of the optimization.
#[derive(Debug, Clone)]
pub struct InverseResult {
    /// Optimized θ.
    pub theta: Vec<f64>,
    /// Equilibrium positions for `theta`.
    pub positions: Vec<f64>,
    /// Gauss-Newton steps taken.
    pub iterations: usize,
    /// Objective after each accepted step, starting with the initial value (a restart from
    /// the target's equilibrium, see [`InverseOptions::target_restarts`], is not an entry).
    pub objective_history: Vec<f64>,
    /// Final decrement.
    pub decrement: f64,
    /// Whether the decrement tolerance was reached (otherwise the line search stalled or the
    /// iteration cap was hit).
    pub converged: bool,
    /// The optimized plate did worse than the starting θ (its equilibrium solved from the
    /// target, with target restarts on): the start is returned instead.
    pub kept_start: bool,
    /// Times the optimization continued from the equilibrium solved from the target.
    pub target_restarts: usize,
    /// Wall seconds.
    pub seconds: f64,
    /// Where those seconds went.
    pub timings: InverseTimings,
}

/// Time spent per part of [`optimize`] (wall seconds), for `SHRINK_MORPH_VERBOSE` and the
/// benchmarks.
#[derive(Debug, Clone, Default)]
pub struct InverseTimings {
    /// Gauss-Newton steps: second derivatives, adjoint gradient and the KKT solve.
    pub steps_s: f64,
    /// Part of `steps_s` spent assembling, factorizing and solving the KKT system.
    pub kkt_s: f64,
    /// Line-search trials (and Anderson trials): equilibria solved warm-started.
    pub trials: usize,
    /// Seconds spent in those trials.
    pub trials_s: f64,
}

/// Which factorization of the free block of ∂²W/∂x² the adjoint equation uses.
#[derive(Default, Clone, Copy, PartialEq)]
enum HessianFactor {
    /// The model's own solver ([`EquilibriumModel::factorize_hessian`]).
    #[default]
    Model,
    Cholesky,
    Lu,
}

/// Solver of the free block of ∂²W/∂x² for the adjoint equation.
#[derive(Default)]
struct HessianSolver {
    cholesky: CholeskySolver,
    lu: LuSolver,
    factor: HessianFactor,
}

impl HessianSolver {
    fn solve<M: EquilibriumModel>(&self, model: &mut M, rhs: &[f64]) -> Vec<f64> {
        match self.factor {
            HessianFactor::Model => model.solve_hessian(rhs),
            HessianFactor::Cholesky => self.cholesky.solve(rhs),
            HessianFactor::Lu => self.lu.solve(rhs),
        }
    }
}

/// Factorizes the free block of ∂²W/∂x² (+1e-10 on the diagonal). Cholesky first (the
/// model's own, with its symbolic analysis, when it has one); when the
/// equilibrium is not a strict minimum, the model's LDLᵀ of the same exact matrix, then an LU
/// of it (bounded by [`GENERIC_LU_MAX_UNKNOWNS`]), which keeps the
/// gradient exact (the reference switches to a blended or PSD-projected Hessian there, which
/// gives a wrong gradient); the projected matrix only if even the LU fails.
fn factorize_hessian<M: EquilibriumModel>(
    model: &mut M,
    free: &FreeDofs,
    hxx_free: &SparseMatrix,
    x: &[f64],
    theta: &[f64],
    solver: &mut HessianSolver,
) -> Result<()> {
    solver.factor = HessianFactor::Model;
    if model.factorize_hessian(x, theta) || model.factorize_hessian_indefinite(x, theta) {
        return Ok(());
    }
    let shifted = |m: &SparseMatrix| {
        let mut e: Vec<(usize, usize, f64)> = numerics::entries(m).collect();
        e.extend((0..m.nrows()).map(|i| (i, i, 1e-10)));
        numerics::from_triplets(m.nrows(), m.ncols(), &e)
    };
    let exact = shifted(hxx_free);
    solver.factor = HessianFactor::Cholesky;
    if solver.cholesky.factorize(&exact) {
        return Ok(());
    }
    solver.factor = HessianFactor::Lu;
    if exact.nrows() <= GENERIC_LU_MAX_UNKNOWNS && solver.lu.factorize(&exact) {
        return Ok(());
    }
    let projected = shifted(&free.restrict(&model.projected_hessian(x, theta)?, true));
    solver.factor = HessianFactor::Cholesky;
    if solver.cholesky.factorize(&projected) {
        return Ok(());
    }
    Err(Error::computation(
        "inverse design",
        "the equilibrium Hessian could not be factorized",
    ))
}

/// Gradient dE/dθ at an equilibrium x(θ) by the adjoint method, with the pieces the
/// Gauss-Newton step reuses.
pub fn adjoint_gradient<M: EquilibriumModel>(
    model: &mut M,
    objective: &Objective,
    x: &[f64],
    theta: &[f64],
) -> Result<Vec<f64>> {
    let free = FreeDofs::all_but(model.position_count(), &model.fixed_coordinates());
    let (hxx_free, hxt_free) = model.free_second_derivatives(x, theta)?;
    let mut solver = HessianSolver::default();
    factorize_hessian(model, &free, &hxx_free, x, theta, &mut solver)?;
    Ok(gradient_with(
        objective, &free, &solver, model, &hxt_free, x, theta,
    ))
}

fn gradient_with<M: EquilibriumModel>(
    objective: &Objective,
    free: &FreeDofs,
    hessian: &HessianSolver,
    model: &mut M,
    hxt_free: &SparseMatrix,
    x: &[f64],
    theta: &[f64],
) -> Vec<f64> {
    // dx/dθ = −Hxx⁻¹ Hxθ, so dE/dθ = ∇R − 2 Hxθᵀ Hxx⁻¹ M (x − x_T).
    let residual: Vec<f64> = x
        .iter()
        .zip(&objective.target)
        .zip(&objective.position_mass)
        .map(|((xi, ti), mi)| mi * (xi - ti))
        .collect();
    let adjoint = hessian.solve(model, &free.gather(&residual));
    let coupling = numerics::mul_transpose_vec(hxt_free, &adjoint);
    objective
        .regularization_gradient(theta)
        .iter()
        .zip(&coupling)
        .map(|(r, c)| r - 2.0 * c)
        .collect()
}

/// Assembles the Sparse Gauss-Newton KKT matrix over free coordinates.
fn kkt_matrix(
    objective: &Objective,
    theta: &[f64],
    shape_damping: f64,
    free: &FreeDofs,
    hxx_free: &SparseMatrix,
    hxt_free: &SparseMatrix,
) -> SparseMatrix {
    let nf = free.count();
    let m = hxt_free.ncols();
    let (theta0, mu0) = (nf, nf + m);
    let mut e: Vec<(usize, usize, f64)> =
        Vec::with_capacity(3 * hxx_free.compute_nnz() + 3 * hxt_free.compute_nnz());
    let mass_free = free.gather(&objective.position_mass);
    e.extend(
        mass_free
            .iter()
            .enumerate()
            .map(|(i, w)| (i, i, 2.0 * (1.0 + shape_damping) * w)),
    );
    for (r, c, v) in numerics::entries(hxx_free) {
        e.push((r, mu0 + c, v));
        e.push((mu0 + r, c, v));
    }
    for (r, c, v) in numerics::entries(&objective.regularization_matrix(theta)) {
        e.push((theta0 + r, theta0 + c, v));
    }
    for (r, c, v) in numerics::entries(hxt_free) {
        e.push((mu0 + r, theta0 + c, v));
        e.push((theta0 + c, mu0 + r, v));
    }
    numerics::from_triplets(2 * nf + m, 2 * nf + m, &e)
}

/// One Sparse Gauss-Newton step at an equilibrium (x, θ): the objective's gradient, the
/// step Δθ on the parameters and the first-order change Δx = (dx/dθ)·Δθ of the equilibrium.
#[derive(Debug, Clone)]
pub struct GaussNewtonStep {
    /// dE/dθ (adjoint method).
    pub gradient: Vec<f64>,
    /// Parameter step.
    pub dtheta: Vec<f64>,
    /// Position change predicted by the linearized equilibrium (zero on fixed coordinates).
    pub dx: Vec<f64>,
    /// gᵀΔθ (negative for a descent step).
    pub slope: f64,
    /// True when the KKT step was not a descent direction and −g was used instead.
    pub steepest_descent: bool,
}

/// Factorizations reused from one Gauss-Newton step to the next (same sparsity patterns).
#[derive(Default)]
pub struct StepSolvers {
    hessian: HessianSolver,
    kkt: kkt::KktSolver,
    kkt_lu: LuSolver,
    /// Seconds spent on the KKT system so far.
    kkt_seconds: f64,
}

/// Computes the Sparse Gauss-Newton step at the equilibrium `x` of `theta`.
pub fn gauss_newton_step<M: EquilibriumModel>(
    model: &mut M,
    objective: &Objective,
    x: &[f64],
    theta: &[f64],
    solvers: &mut StepSolvers,
) -> Result<GaussNewtonStep> {
    damped_gauss_newton_step(model, objective, x, theta, 0.0, solvers)
}

/// [`gauss_newton_step`] with Levenberg–Marquardt damping of the shape: the distance term's
/// block 2M of the KKT system weighted by 1 + ρ (ρ = `shape_damping`), so the step pays for
/// the shape change it predicts, ρ·ΔxᵀMΔx. Damping θ instead (2μ·Mθ, tried first) shortens
/// every direction alike. The linearized equilibrium is least trusted where a small Δθ moves
/// the shape far (a soft mode, the hat's brim): there the shape damping cuts the step most.
/// `shape_damping` ≥ 0 (0: the plain step). Errors: the model's derivatives, or no
/// factorization of the equilibrium Hessian or of the KKT system.
pub fn damped_gauss_newton_step<M: EquilibriumModel>(
    model: &mut M,
    objective: &Objective,
    x: &[f64],
    theta: &[f64],
    shape_damping: f64,
    solvers: &mut StepSolvers,
) -> Result<GaussNewtonStep> {
    let n = model.position_count();
    let free = FreeDofs::all_but(n, &model.fixed_coordinates());
    let (hxx_free, hxt_free) = model.free_second_derivatives(x, theta)?;
    factorize_hessian(model, &free, &hxx_free, x, theta, &mut solvers.hessian)?;
    let g = gradient_with(
        objective,
        &free,
        &solvers.hessian,
        model,
        &hxt_free,
        x,
        theta,
    );

    let two_mass: Vec<f64> = free
        .gather(&objective.position_mass)
        .iter()
        .map(|w| 2.0 * (1.0 + shape_damping) * w)
        .collect();
    let kkt_started = Instant::now();
    let (dx, dtheta) = match solvers.kkt.factorize(
        &two_mass,
        &objective.regularization_matrix(theta),
        &hxx_free,
        &hxt_free,
    ) {
        Ok(()) => {
            let solution = solvers.kkt.solve(&g);
            (free.scatter(&solution.dx_free), solution.dtheta)
        }
        Err(_) if 2 * free.count() + theta.len() > GENERIC_LU_MAX_UNKNOWNS => {
            // Too large for a general LU: the steepest-descent fallback below.
            (vec![0.0; n], vec![f64::NAN; theta.len()])
        }
        Err(_) => {
            // Singular equilibrium Hessian: the reduced system is not quasi-definite; a
            // general LU of the full KKT matrix still solves it when it is nonsingular.
            let kkt = kkt_matrix(objective, theta, shape_damping, &free, &hxx_free, &hxt_free);
            if !solvers.kkt_lu.factorize(&kkt) {
                return Err(Error::computation(
                    "inverse design",
                    "the Gauss-Newton system is singular",
                ));
            }
            let mut rhs = vec![0.0; kkt.nrows()];
            for (i, gi) in g.iter().enumerate() {
                rhs[free.count() + i] = -gi;
            }
            let step = solvers.kkt_lu.solve(&rhs);
            let m = theta.len();
            (
                free.scatter(&step[..free.count()]),
                step[free.count()..free.count() + m].to_vec(),
            )
        }
    };
    solvers.kkt_seconds += kkt_started.elapsed().as_secs_f64();
    // A NaN slope (no step was computed) also takes the steepest-descent fallback.
    let slope = numerics::dot(&g, &dtheta);
    if !slope.is_finite() || slope >= 0.0 {
        // Not a descent direction (indefinite model): fall back to steepest descent.
        let slope = -numerics::dot(&g, &g);
        return Ok(GaussNewtonStep {
            dtheta: g.iter().map(|v| -v).collect(),
            dx: vec![0.0; n],
            gradient: g,
            slope,
            steepest_descent: true,
        });
    }
    Ok(GaussNewtonStep {
        gradient: g,
        dtheta,
        dx,
        slope,
        steepest_descent: false,
    })
}

/// Anderson acceleration (type II) of the fixed-point map θ ↦ θ + Δθ(θ) of the Gauss-Newton
/// iteration, with residual Δθ measured in the θ mass norm. Each entry is an iterate with its
/// step and the equilibrium's first-order change, so the extrapolated point also gets an
/// extrapolated warm start.
struct GaussNewtonAnderson {
    memory: usize,
    entries: std::collections::VecDeque<AndersonEntry>,
}

struct AndersonEntry {
    theta: Vec<f64>,
    dtheta: Vec<f64>,
    x: Vec<f64>,
    dx: Vec<f64>,
}

impl GaussNewtonAnderson {
    fn new(memory: usize) -> Self {
        GaussNewtonAnderson {
            memory,
            entries: Default::default(),
        }
    }

    fn clear(&mut self) {
        self.entries.clear();
    }

    /// Forgets all but the latest iterate (its step is still a true Gauss-Newton step).
    fn keep_last(&mut self) {
        while self.entries.len() > 1 {
            self.entries.pop_front();
        }
    }

    /// Records the step at an iterate and, when `extrapolate`, returns the extrapolated
    /// (θ, warm start), once there is at least one earlier iterate.
    fn push_and_extrapolate(
        &mut self,
        entry: AndersonEntry,
        theta_mass: &[f64],
        extrapolate: bool,
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        if self.memory == 0 {
            return None;
        }
        self.entries.push_back(entry);
        while self.entries.len() > self.memory + 1 {
            self.entries.pop_front();
        }
        let k = self.entries.len() - 1;
        if k == 0 || !extrapolate {
            return None;
        }
        let last = &self.entries[k];
        let diff =
            |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x - y).collect() };
        // Columns: differences of consecutive residuals.
        let columns: Vec<Vec<f64>> = (0..k)
            .map(|i| diff(&self.entries[i + 1].dtheta, &self.entries[i].dtheta))
            .collect();
        let differences: Vec<&[f64]> = columns.iter().map(Vec::as_slice).collect();
        let gamma = numerics::anderson_coefficients(&differences, &last.dtheta, Some(theta_mass))?;
        // θ_acc = θ_k + Δθ_k − Σ γ_i ((θ_{i+1} + Δθ_{i+1}) − (θ_i + Δθ_i)), same for x.
        let sum =
            |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(p, q)| p + q).collect() };
        let mut theta = sum(&last.theta, &last.dtheta);
        let mut x = sum(&last.x, &last.dx);
        for (i, g) in gamma.iter().enumerate() {
            let (lo, hi) = (&self.entries[i], &self.entries[i + 1]);
            for (j, t) in theta.iter_mut().enumerate() {
                *t -= g * ((hi.theta[j] + hi.dtheta[j]) - (lo.theta[j] + lo.dtheta[j]));
            }
            for (j, xi) in x.iter_mut().enumerate() {
                *xi -= g * ((hi.x[j] + hi.dx[j]) - (lo.x[j] + lo.dx[j]));
            }
        }
        Some((theta, x))
    }
}

/// A design θ with one of its equilibria and the objective there.
#[derive(Debug, Clone)]
struct Plate {
    theta: Vec<f64>,
    positions: Vec<f64>,
    objective: f64,
}

/// Solves from the target at most this many plates along a chain, looking for the last one
/// the solve from the target agrees with.
const CHAIN_SEARCH_SOLVES: usize = 4;

/// When the solve from the target, at the end of a warm-started chain, lands on another
/// equilibrium than the chain's (a multistable plate), the last plate along the chain that the
/// solve from the target still agrees with: a bisection over the chain's path, its steps
/// joined by straight segments in θ, whose start is known to agree (θ2 = 0 or a previous solve
/// from the target). Returns the plate at that θ with its equilibrium from the target, or
/// `None` when the chain has fewer than two points or no probed point agrees; at most
/// [`CHAIN_SEARCH_SOLVES`] equilibria are solved.
fn last_verified_on_chain<M: EquilibriumModel>(
    model: &mut M,
    objective: &Objective,
    chain: &[(Vec<f64>, f64)],
) -> Result<Option<Plate>> {
    // Point s ∈ [0, steps] of the path: θ and the chain's objective, interpolated.
    let at = |s: f64| {
        let i = (s.floor() as usize).min(chain.len() - 2);
        let t = s - i as f64;
        let ((a, fa), (b, fb)) = (&chain[i], &chain[i + 1]);
        let theta: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect();
        (theta, fa + t * (fb - fa))
    };
    if chain.len() < 2 {
        return Ok(None);
    }
    let (mut agrees, mut disagrees) = (0.0, (chain.len() - 1) as f64);
    let mut best = None;
    for _ in 0..CHAIN_SEARCH_SOLVES {
        let mid = 0.5 * (agrees + disagrees);
        let (theta, chain_f) = at(mid);
        let landed = model
            .equilibrium(&theta, &objective.target)
            .ok()
            .map(|x| (objective.value(&x, &theta), x));
        match landed {
            Some((f, x)) if f <= chain_f * (1.0 + TARGET_RESTART_TOLERANCE) => {
                agrees = mid;
                best = Some(Plate {
                    theta,
                    positions: x,
                    objective: f,
                });
            }
            _ => disagrees = mid,
        }
    }
    Ok(best)
}

/// vᵀ diag(mass) v.
fn mass_norm_squared(v: &[f64], mass: &[f64]) -> f64 {
    v.iter().zip(mass).map(|(a, m)| a * a * m).sum()
}

/// Curvature of the undamped Gauss-Newton model along a step, per unit of θ mass:
/// (ΔxᵀMΔx + wM·ΔθᵀMθΔθ + wL·ΔθᵀLΔθ) / ΔθᵀMθΔθ, with Δx = (dx/dθ)Δθ.
fn model_curvature(objective: &Objective, dx: &[f64], dtheta: &[f64]) -> f64 {
    let theta_mass = mass_norm_squared(dtheta, &objective.parameter_mass);
    if theta_mass.is_nan() || theta_mass <= 0.0 {
        return objective.w_mass;
    }
    let laplacian = numerics::dot(dtheta, &numerics::mul_vec(&objective.laplacian, dtheta));
    (mass_norm_squared(dx, &objective.position_mass)
        + objective.w_mass * theta_mass
        + objective.w_laplacian * laplacian)
        / theta_mass
}

/// Shape change per unit of θ change along a step, ΔxᵀMΔx / ΔθᵀMθΔθ: the curvature that
/// the shape damping ρ multiplies.
fn shape_curvature(objective: &Objective, dx: &[f64], dtheta: &[f64]) -> f64 {
    let shape = mass_norm_squared(dx, &objective.position_mass)
        / mass_norm_squared(dtheta, &objective.parameter_mass);
    if shape.is_finite() {
        shape
    } else {
        0.0
    }
}

/// Shape damping ρ that adds `damping` (per unit of θ mass) to the curvature along a step
/// whose [`shape_curvature`] is `shape_curvature`; none along a step that does not move
/// the shape (a steepest-descent fallback), which no shape damping could shorten.
fn shape_damping_for(damping: f64, shape_curvature: f64) -> f64 {
    if shape_curvature > 0.0 {
        damping / shape_curvature
    } else {
        0.0
    }
}

/// Damping that shortens the last step by `factor`: along the step the model's curvature
/// was `curvature` (undamped part plus `damping`, per unit of θ mass), so the step scales by
/// curvature / (curvature − damping + new damping). The damping was previously measured
/// in units of wM alone, which at wM = 0.001 is a thousand times weaker than the data term
/// on the hat: it hardly shortened the steps, and line searches kept halving to 1/16.
fn damping_for_step_factor(curvature: f64, damping: f64, factor: f64) -> f64 {
    (curvature / factor - (curvature - damping)).max(0.0)
}

/// Largest predicted shape change of a line search's first trial, as a fraction of the
/// current distance to the target (both in the M norm).
const SHAPE_TRUST: f64 = 0.5;

/// Length of a line search's first trial along a step whose linearized shape change is
/// `dx`: 1, or shorter when the step predicts a shape change beyond [`SHAPE_TRUST`] times
/// the distance `x` still is from the target. An undamped Gauss-Newton step predicts
/// removing nearly all of that distance (0.86–0.99 of it on the first steps of the saddle,
/// hat, top, face and beetle), and those first steps were accepted only at 1/8 to 1/2 of
/// their length: each longer trial was an equilibrium solve thrown away (on the hat, two of
/// 2 s each). Later steps, shortened by the shape damping, predict 0.5 of it or less, and
/// start at full length; so only the first step of a run is shortened.
fn first_trial_length(objective: &Objective, x: &[f64], dx: &[f64]) -> f64 {
    let residual: Vec<f64> = x
        .iter()
        .zip(&objective.target)
        .map(|(a, b)| a - b)
        .collect();
    let distance = mass_norm_squared(&residual, &objective.position_mass).sqrt();
    let change = mass_norm_squared(dx, &objective.position_mass).sqrt();
    if change > SHAPE_TRUST * distance && change.is_finite() {
        SHAPE_TRUST * distance / change
    } else {
        1.0
    }
}

/// The stall fraction that applies at positions `x`: [`InverseOptions::stall_fraction`]
/// within [`InverseOptions::far_distance`] of the target, [`InverseOptions::far_stall_fraction`]
/// beyond twice that, and between them geometrically in the distance's excess over
/// `far_distance`. A plate just beyond the goal is treated almost like one just within it:
/// it is as near its attainable optimum, and a jump there made such plates creep for many
/// steps (docs/method.md, "Stopping by an accuracy goal").
fn stall_fraction_at(options: &InverseOptions, objective: &Objective, x: &[f64]) -> f64 {
    let excess = objective.average_vertex_distance(x) / options.far_distance - 1.0;
    // A zero far distance (every plate is far) makes the ratio infinite or NaN.
    let t = if excess.is_nan() {
        1.0
    } else {
        excess.clamp(0.0, 1.0)
    };
    options.stall_fraction.powf(1.0 - t) * options.far_stall_fraction.powf(t)
}

/// What [`optimize`] tells its caller after each accepted Gauss-Newton step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Steps accepted so far, this one included (from 1).
    pub step: usize,
    /// Objective E after the step.
    pub objective: f64,
    /// Gauss-Newton decrement ½|gᵀΔθ| of the step, before it was taken.
    pub decrement: f64,
    /// Length s ∈ (0, 1] of the accepted step along Δθ (line search or Anderson trial).
    pub step_length: f64,
}

/// The Gauss-Newton iteration of [`optimize`]: the current plate and what the steps adapt.
struct GaussNewton<'a, M: EquilibriumModel> {
    model: &'a mut M,
    objective: &'a Objective,
    options: &'a InverseOptions,
    theta: Vec<f64>,
    x: Vec<f64>,
    f: f64,
    /// Objective after each accepted step, starting with the initial value.
    history: Vec<f64>,
    solvers: StepSolvers,
    decrement: f64,
    iterations: usize,
    /// Shape damping ρ: the distance term's curvature is weighted by 1 + ρ in the step.
    shape_damping: f64,
    /// Scale below which a relaxed damping is dropped.
    damping_unit: f64,
    failed_searches: usize,
    anderson: GaussNewtonAnderson,
    previous_decrement: f64,
    timings: InverseTimings,
}

/// The model's curvature along a step (per unit of θ mass): the shape part that the damping
/// multiplies, what the damping adds, and the total.
struct StepCurvature {
    shape: f64,
    damping: f64,
    total: f64,
}

impl StepCurvature {
    fn along(objective: &Objective, step: &GaussNewtonStep, shape_damping: f64) -> Self {
        let shape = shape_curvature(objective, &step.dx, &step.dtheta);
        let damping = shape_damping * shape;
        StepCurvature {
            shape,
            damping,
            total: model_curvature(objective, &step.dx, &step.dtheta) + damping,
        }
    }
}

/// A trial point that passed its line-search test.
struct AcceptedTrial {
    theta: Vec<f64>,
    x: Vec<f64>,
    f: f64,
    /// Step length s along (Δθ, Δx).
    length: f64,
}

impl<'a, M: EquilibriumModel> GaussNewton<'a, M> {
    fn new(
        model: &'a mut M,
        objective: &'a Objective,
        theta_start: &[f64],
        x_start: &[f64],
        options: &'a InverseOptions,
    ) -> Result<Self> {
        let theta = theta_start.to_vec();
        let x = model.equilibrium(&theta, x_start)?;
        let f = objective.value(&x, &theta);
        Ok(GaussNewton {
            model,
            objective,
            options,
            theta,
            x,
            f,
            history: vec![f],
            solvers: StepSolvers::default(),
            decrement: f64::INFINITY,
            iterations: 0,
            shape_damping: 0.0,
            damping_unit: objective.w_mass.max(1e-12),
            failed_searches: 0,
            anderson: GaussNewtonAnderson::new(options.anderson_memory),
            previous_decrement: f64::INFINITY,
            timings: InverseTimings::default(),
        })
    }

    fn plate(&self) -> Plate {
        Plate {
            theta: self.theta.clone(),
            positions: self.x.clone(),
            objective: self.f,
        }
    }

    /// Steps from the current plate until convergence (true), a stall, a line search that
    /// fails for good or the step cap. Every accepted plate is reported to `on_step` and
    /// appended to `chain` as (θ, E).
    fn run_chain(
        &mut self,
        chain: &mut Vec<(Vec<f64>, f64)>,
        on_step: &mut impl FnMut(StepReport),
    ) -> Result<bool> {
        self.anderson.clear();
        // Objectives since the last (re)start, for the stall test.
        let mut recent = vec![self.f];
        while self.iterations < self.options.max_iterations {
            let step = self.step()?;
            self.decrement = 0.5 * step.slope.abs();
            if self.decrement < self.options.decrement_tolerance {
                if self.shape_damping > 0.0 {
                    // A damped step is short by construction: confirm with the true one.
                    self.shape_damping = 0.0;
                    continue;
                }
                return Ok(true);
            }
            let curvature = StepCurvature::along(self.objective, &step, self.shape_damping);
            // Only the first step has no damping learnt from earlier steps to shorten it.
            let first_length = if self.iterations == 0 {
                first_trial_length(self.objective, &self.x, &step.dx)
            } else {
                1.0
            };
            let searched =
                if !step.steepest_descent && self.decrement > IMPOSSIBLE_DECREASE * self.f {
                    // Fails as its search would, without the trials: retried damped, or the end.
                    self.previous_decrement = self.decrement;
                    None
                } else {
                    self.line_search(&step, curvature.damping, first_length)
                };
            let Some(accepted) = searched else {
                if self.options.adaptive_damping && self.failed_searches < 3 {
                    // Retry from here with a much shorter, more gradient-like step.
                    self.failed_searches += 1;
                    let shorter =
                        damping_for_step_factor(curvature.total, curvature.damping, 1.0 / 1024.0);
                    self.shape_damping = shape_damping_for(shorter, curvature.shape);
                    continue;
                }
                break;
            };
            let length = accepted.length;
            self.accept(&step, &curvature, first_length, accepted);
            on_step(StepReport {
                step: self.iterations,
                objective: self.f,
                decrement: self.decrement,
                step_length: length,
            });
            recent.push(self.f);
            chain.push((self.theta.clone(), self.f));
            if self.stalled(&recent) {
                break;
            }
        }
        Ok(false)
    }

    /// The damped Gauss-Newton step at the current plate, timed.
    fn step(&mut self) -> Result<GaussNewtonStep> {
        let started = Instant::now();
        let step = damped_gauss_newton_step(
            self.model,
            self.objective,
            &self.x,
            &self.theta,
            self.shape_damping,
            &mut self.solvers,
        );
        self.timings.steps_s += started.elapsed().as_secs_f64();
        step
    }

    /// The Anderson extrapolation first (while steps are full and undamped), then the
    /// backtracking search from `first_length` along the step; None when every trial failed.
    fn line_search(
        &mut self,
        step: &GaussNewtonStep,
        damping: f64,
        first_length: f64,
    ) -> Option<AcceptedTrial> {
        // Where Gauss-Newton converges fast (a reachable target: quadratically), mixing in
        // older steps only slows it; extrapolate only once the decrement falls slowly.
        let converging_linearly = self.decrement > 0.1 * self.previous_decrement;
        self.previous_decrement = self.decrement;
        let extrapolated = if damping == 0.0 && self.options.anderson_memory > 0 {
            let entry = AndersonEntry {
                theta: self.theta.clone(),
                dtheta: step.dtheta.clone(),
                x: self.x.clone(),
                dx: step.dx.clone(),
            };
            let mass = &self.objective.parameter_mass;
            self.anderson
                .push_and_extrapolate(entry, mass, converging_linearly)
        } else {
            self.anderson.clear();
            None
        };
        if let Some((theta, warm)) = extrapolated {
            // At least the decrease the plain step's Armijo test asks for.
            let bound = self.f + 1e-4 * step.slope;
            if let Some((x, f)) = self.trial(&theta, &warm, bound) {
                return Some(AcceptedTrial {
                    theta,
                    x,
                    f,
                    length: first_length,
                });
            }
            self.anderson.keep_last();
        }
        let mut s = first_length;
        for _ in 0..self.options.max_line_search_steps {
            let theta: Vec<f64> = self
                .theta
                .iter()
                .zip(&step.dtheta)
                .map(|(t, d)| t + s * d)
                .collect();
            let warm: Vec<f64> = self
                .x
                .iter()
                .zip(&step.dx)
                .map(|(xi, d)| xi + s * d)
                .collect();
            let bound = self.f + 1e-4 * s * step.slope;
            if let Some((x, f)) = self.trial(&theta, &warm, bound) {
                return Some(AcceptedTrial {
                    theta,
                    x,
                    f,
                    length: s,
                });
            }
            s *= 0.5;
        }
        None
    }

    /// A line-search (or Anderson) trial: the equilibrium of `theta` warm-started at `warm`,
    /// with its objective, when that objective is at most `bound`; timed.
    fn trial(&mut self, theta: &[f64], warm: &[f64], bound: f64) -> Option<(Vec<f64>, f64)> {
        let started = Instant::now();
        let objective = self.objective;
        // Refused unless at most the bound (so also when the objective is NaN).
        let refuse = |x: &[f64]| {
            let value = objective.value(x, theta);
            !matches!(
                value.partial_cmp(&bound),
                Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
            )
        };
        let trials = self.options.trial_iterations;
        let solved = self.model.trial_equilibrium(theta, warm, trials, &refuse);
        self.timings.trials += 1;
        self.timings.trials_s += started.elapsed().as_secs_f64();
        let x = solved.ok()?;
        let f = objective.value(&x, theta);
        (f.is_finite() && f <= bound).then_some((x, f))
    }

    /// Moves to the accepted trial and adapts the shape damping to its step length.
    fn accept(
        &mut self,
        step: &GaussNewtonStep,
        curvature: &StepCurvature,
        first_length: f64,
        accepted: AcceptedTrial,
    ) {
        self.failed_searches = 0;
        let s = accepted.length;
        if s < 1.0 {
            self.anderson.clear();
        }
        if self.options.adaptive_damping {
            // A first trial shortened by the shape trust and accepted where the model
            // predicted its decrease well says nothing against the model: no damping.
            let trusted_first = s < 1.0 && s == first_length && {
                let theta_mass = mass_norm_squared(&step.dtheta, &self.objective.parameter_mass);
                let model_decrease =
                    -(s * step.slope + s * s * (curvature.total - curvature.damping) * theta_mass);
                self.f - accepted.f >= 0.75 * model_decrease
            };
            let damping = if s == 1.0 || trusted_first {
                let relaxed = curvature.damping / 4.0;
                if relaxed < 1e-3 * curvature.total.max(self.damping_unit) {
                    0.0
                } else {
                    relaxed
                }
            } else {
                damping_for_step_factor(curvature.total, curvature.damping, s)
            };
            self.shape_damping = shape_damping_for(damping, curvature.shape);
        }
        self.theta = accepted.theta;
        self.x = accepted.x;
        self.f = accepted.f;
        self.history.push(self.f);
        self.iterations += 1;
    }

    /// Whether the last `stall_window` objectives of `recent` fell by less than the stall
    /// fraction that applies at the current plate.
    fn stalled(&self, recent: &[f64]) -> bool {
        let window = self.options.stall_window;
        recent.len() > window && {
            let before = recent[recent.len() - 1 - window];
            before - self.f
                < stall_fraction_at(self.options, self.objective, &self.x) * self.f.abs()
        }
    }
}

/// Where the plate at the end of a chain lands when solved from the target.
struct Landing {
    positions: Vec<f64>,
    objective: f64,
    /// Whether that is where the chain's warm-started equilibrium is (within
    /// [`TARGET_RESTART_TOLERANCE`]).
    same: bool,
}

impl<M: EquilibriumModel> GaussNewton<'_, M> {
    /// Solves the current plate from the target. When it lands elsewhere, or does not
    /// converge from there (a flat target's plate can curl either way: `None`), the last
    /// plate along `chain` that does land where the chain was replaces `verified` if it
    /// beats it.
    fn check_from_target(
        &mut self,
        chain: &[(Vec<f64>, f64)],
        verified: &mut Option<Plate>,
    ) -> Result<Option<Landing>> {
        let objective = self.objective;
        let landing = self
            .model
            .equilibrium(&self.theta, &objective.target)
            .ok()
            .map(|x| {
                let f = objective.value(&x, &self.theta);
                Landing {
                    same: f <= self.f * (1.0 + TARGET_RESTART_TOLERANCE),
                    positions: x,
                    objective: f,
                }
            });
        if !landing.as_ref().is_some_and(|l| l.same) {
            if let Some(found) = last_verified_on_chain(self.model, objective, chain)? {
                if verified
                    .as_ref()
                    .is_none_or(|v| found.objective < v.objective)
                {
                    *verified = Some(found);
                }
            }
        }
        Ok(landing)
    }
}

/// Optimizes θ from `theta_start`, with the equilibrium first sought from `x_start`.
/// `on_step` is called after every accepted step. Errors: the forward model's (the first
/// equilibrium, or a Gauss-Newton step's derivatives and factorizations).
pub fn optimize<M: EquilibriumModel>(
    model: &mut M,
    objective: &Objective,
    theta_start: &[f64],
    x_start: &[f64],
    options: &InverseOptions,
    mut on_step: impl FnMut(StepReport),
) -> Result<InverseResult> {
    let started = Instant::now();
    let mut gn = GaussNewton::new(model, objective, theta_start, x_start, options)?;
    // Multistable shells: a chain of warm-started equilibria can end on a plate that, solved
    // from the target, does worse than the start. Never return that.
    let start = gn.plate();
    let mut target_restarts = 0;
    // Best plate so far whose equilibrium solved from the target is known.
    let mut verified: Option<Plate> = None;
    let mut converged;
    let mut unverified = false;
    loop {
        // The chain since the last (re)start, (θ, E), for the search back along it when the
        // solve from the target lands elsewhere.
        let mut chain = vec![(gn.theta.clone(), gn.f)];
        converged = gn.run_chain(&mut chain, &mut on_step)?;
        let check = gn.check_from_target(&chain, &mut verified)?;
        let Some(Landing {
            positions,
            objective: check_f,
            same,
        }) = check
        else {
            unverified = true;
            break;
        };
        gn.x = positions;
        gn.f = check_f;
        if same
            || target_restarts == options.target_restarts
            || gn.iterations >= options.max_iterations
        {
            break;
        }
        target_restarts += 1;
    }
    let mut plate = gn.plate();
    if unverified {
        // Unknown from the target: any verified plate, or the start, does better.
        plate.objective = f64::INFINITY;
    }
    if let Some(v) = verified {
        if v.objective < plate.objective {
            plate = v;
            converged = false;
        }
    }
    let kept_start = plate.objective > start.objective;
    if kept_start {
        plate = start;
        converged = false;
    }
    Ok(InverseResult {
        theta: plate.theta,
        positions: plate.positions,
        kept_start,
        iterations: gn.iterations,
        objective_history: gn.history,
        decrement: gn.decrement,
        converged,
        target_restarts,
        seconds: started.elapsed().as_secs_f64(),
        timings: InverseTimings {
            kkt_s: gn.solvers.kkt_seconds,
            ..gn.timings
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// W(x, θ) = Σ ½k_i x_i² + ¼c x_i⁴ − x_i (Bθ)_i: a nonlinear model whose equilibrium is
    /// solved per coordinate and whose derivatives are known in closed form.
    struct ToyModel {
        stiffness: Vec<f64>,
        cubic: f64,
        coupling: SparseMatrix,
        fixed: Vec<usize>,
        /// Solves started here with max |θ| > `far_beyond` end 10 away on every free
        /// coordinate.
        far_branch_from: Option<Vec<f64>>,
        far_beyond: f64,
        /// Equilibria other than those of θ = 0 are reported unstable.
        unstable_unless_zero: bool,
        /// When set, the model's own Hessian solve (the adjoint's) returns this multiple of
        /// the true solution: a gradient inconsistent with the step's linearization, as a
        /// nearly singular Hessian gives.
        adjoint_scale: Option<f64>,
        /// The diagonal Hessian of the last [`EquilibriumModel::factorize_hessian`].
        factorized: Vec<f64>,
    }

    impl ToyModel {
        fn new(n: usize, m: usize) -> Self {
            let mut e = Vec::new();
            for i in 0..n {
                e.push((i, i % m, 1.0 + 0.1 * i as f64));
                e.push((i, (i * 7 + 3) % m, 0.5));
            }
            ToyModel {
                stiffness: (0..n).map(|i| 1.0 + (i % 3) as f64).collect(),
                cubic: 0.3,
                coupling: numerics::from_triplets(n, m, &e),
                fixed: vec![0],
                far_branch_from: None,
                far_beyond: 0.0,
                unstable_unless_zero: false,
                adjoint_scale: None,
                factorized: Vec::new(),
            }
        }
    }

    impl EquilibriumModel for ToyModel {
        fn position_count(&self) -> usize {
            self.stiffness.len()
        }
        fn parameter_count(&self) -> usize {
            self.coupling.ncols()
        }
        fn fixed_coordinates(&self) -> Vec<usize> {
            self.fixed.clone()
        }
        fn equilibrium(&mut self, theta: &[f64], x_start: &[f64]) -> Result<Vec<f64>> {
            let force = numerics::mul_vec(&self.coupling, theta);
            let mut x = x_start.to_vec();
            for i in 0..x.len() {
                if self.fixed.contains(&i) {
                    continue;
                }
                for _ in 0..100 {
                    let r = self.stiffness[i] * x[i] + self.cubic * x[i].powi(3) - force[i];
                    let d = self.stiffness[i] + 3.0 * self.cubic * x[i] * x[i];
                    x[i] -= r / d;
                    if r.abs() < 1e-14 {
                        break;
                    }
                }
            }
            let far = self.far_branch_from.as_deref() == Some(x_start);
            if far && theta.iter().any(|t| t.abs() > self.far_beyond) {
                for (i, xi) in x.iter_mut().enumerate() {
                    if !self.fixed.contains(&i) {
                        *xi += 10.0;
                    }
                }
            }
            Ok(x)
        }
        fn second_derivatives(
            &self,
            x: &[f64],
            _theta: &[f64],
        ) -> Result<(SparseMatrix, SparseMatrix)> {
            let n = x.len();
            let hxx: Vec<_> = (0..n)
                .map(|i| (i, i, self.stiffness[i] + 3.0 * self.cubic * x[i] * x[i]))
                .collect();
            let hxt: Vec<_> = numerics::entries(&self.coupling)
                .map(|(r, c, v)| (r, c, -v))
                .collect();
            Ok((
                numerics::from_triplets(n, n, &hxx),
                numerics::from_triplets(n, self.coupling.ncols(), &hxt),
            ))
        }
        fn is_stable(&mut self, _x: &[f64], theta: &[f64]) -> bool {
            !self.unstable_unless_zero || theta.iter().all(|&t| t == 0.0)
        }
        fn factorize_hessian(&mut self, x: &[f64], _theta: &[f64]) -> bool {
            if self.adjoint_scale.is_none() {
                // The generic factorizations, as for any model without its own solver.
                return false;
            }
            self.factorized = (0..x.len())
                .filter(|i| !self.fixed.contains(i))
                .map(|i| self.stiffness[i] + 3.0 * self.cubic * x[i] * x[i])
                .collect();
            true
        }
        fn solve_hessian(&mut self, rhs: &[f64]) -> Vec<f64> {
            let scale = self.adjoint_scale.unwrap_or(1.0);
            rhs.iter()
                .zip(&self.factorized)
                .map(|(r, d)| scale * r / d)
                .collect()
        }
        fn projected_hessian(&self, x: &[f64], theta: &[f64]) -> Result<SparseMatrix> {
            Ok(self.second_derivatives(x, theta)?.0)
        }
    }

    fn objective_for(model: &mut ToyModel, theta_true: &[f64], w: f64) -> Objective {
        let n = model.position_count();
        let target = model.equilibrium(theta_true, &vec![0.0; n]).unwrap();
        let m = model.parameter_count();
        let mut lap = Vec::new();
        for i in 0..m - 1 {
            lap.extend([
                (i, i, 1.0),
                (i + 1, i + 1, 1.0),
                (i, i + 1, -1.0),
                (i + 1, i, -1.0),
            ]);
        }
        Objective {
            target,
            position_mass: vec![1.0 / n as f64; n],
            parameter_mass: vec![1.0; m],
            laplacian: numerics::from_triplets(m, m, &lap),
            w_mass: w,
            w_laplacian: w,
            theta_limit: f64::INFINITY,
        }
    }

    #[test]
    fn adjoint_gradient_matches_finite_differences_through_the_solve() {
        let mut model = ToyModel::new(12, 4);
        let objective = objective_for(&mut model, &[0.5, -0.3, 0.8, 0.1], 0.01);
        assert_adjoint_gradient_matches_finite_differences(&mut model, &objective);
    }

    #[test]
    fn theta_limit_penalty_has_exact_derivatives_and_only_acts_beyond_the_limit() {
        let mut model = ToyModel::new(12, 4);
        let unlimited = objective_for(&mut model, &[0.5, -0.3, 0.8, 0.1], 0.01);
        // Two of the test point's four parameters (0.2, 0.1, −0.4, 0.3) are beyond 0.25.
        let limited = Objective {
            theta_limit: 0.25,
            ..unlimited.clone()
        };
        assert_adjoint_gradient_matches_finite_differences(&mut model, &limited);
        let theta = [0.2, 0.1, -0.4, 0.3];
        let expected = LIMIT_WEIGHT * (0.15f64.powi(2) + 0.05f64.powi(2));
        let added = limited.regularization(&theta) - unlimited.regularization(&theta);
        assert!((added - expected).abs() < 1e-12, "{added} vs {expected}");
        // Within the limit nothing changes, and the Hessian adds 2·LIMIT_WEIGHT·Mθ only on
        // the parameters beyond it.
        let inside = [0.2, 0.1, -0.24, 0.0];
        assert_eq!(
            limited.regularization(&inside),
            unlimited.regularization(&inside)
        );
        let dense = |m: &SparseMatrix| {
            let mut d = nalgebra::DMatrix::<f64>::zeros(4, 4);
            for (r, c, v) in numerics::entries(m) {
                d[(r, c)] += v;
            }
            d
        };
        let extra = dense(&limited.regularization_matrix(&theta))
            - dense(&unlimited.regularization_matrix(&theta));
        for i in 0..4 {
            for j in 0..4 {
                let want = if i == j && (i == 2 || i == 3) {
                    2.0 * LIMIT_WEIGHT
                } else {
                    0.0
                };
                assert!(
                    (extra[(i, j)] - want).abs() < 1e-12,
                    "({i}, {j}): {}",
                    extra[(i, j)]
                );
            }
        }
    }

    /// The adjoint gradient of `objective` at a fixed test point against central differences
    /// of the objective through the equilibrium solve.
    fn assert_adjoint_gradient_matches_finite_differences(
        model: &mut ToyModel,
        objective: &Objective,
    ) {
        let theta = vec![0.2, 0.1, -0.4, 0.3];
        let x0 = vec![0.0; 12];
        let x = model.equilibrium(&theta, &x0).unwrap();
        let g = adjoint_gradient(model, objective, &x, &theta).unwrap();
        let h = 1e-6;
        for k in 0..theta.len() {
            let mut tp = theta.clone();
            tp[k] += h;
            let mut tm = theta.clone();
            tm[k] -= h;
            let fp = objective.value(&model.equilibrium(&tp, &x).unwrap(), &tp);
            let fm = objective.value(&model.equilibrium(&tm, &x).unwrap(), &tm);
            let fd = (fp - fm) / (2.0 * h);
            assert!(
                (fd - g[k]).abs() < 1e-7 * (1.0 + fd.abs()),
                "component {k}: fd {fd} vs adjoint {}",
                g[k]
            );
        }
    }

    #[test]
    fn first_trials_are_shortened_only_beyond_the_shape_trust() {
        let mut model = ToyModel::new(8, 3);
        let objective = objective_for(&mut model, &[0.5, -0.3, 0.8], 0.01);
        // x is 0.1 from the target on every coordinate.
        let x: Vec<f64> = objective.target.iter().map(|t| t + 0.1).collect();
        let along = |size: f64| vec![size; 8];
        // Predicting a shape change of 4 times the distance: a quarter of SHAPE_TRUST.
        let s = first_trial_length(&objective, &x, &along(0.4));
        assert!((s - SHAPE_TRUST / 4.0).abs() < 1e-12, "{s}");
        // Within the trust, and a step that does not move the shape: full length.
        assert_eq!(first_trial_length(&objective, &x, &along(0.03)), 1.0);
        assert_eq!(first_trial_length(&objective, &x, &along(0.0)), 1.0);
        assert_eq!(first_trial_length(&objective, &x, &along(f64::NAN)), 1.0);
    }

    #[test]
    fn quasi_definite_kkt_solve_matches_lu_of_the_full_system() {
        let mut model = ToyModel::new(16, 6);
        let objective = objective_for(&mut model, &[0.5, -0.3, 0.8, 0.1, -0.2, 0.4], 0.01);
        let theta = vec![0.2, 0.1, -0.4, 0.3, 0.0, -0.1];
        let x = model.equilibrium(&theta, &[0.0; 16]).unwrap();
        let mut step_norms = Vec::new();
        for damping in [0.0, 0.3] {
            let step = damped_gauss_newton_step(
                &mut model,
                &objective,
                &x,
                &theta,
                damping,
                &mut StepSolvers::default(),
            )
            .unwrap();
            assert!(!step.steepest_descent);
            // Reference: LU of the full KKT matrix.
            let free = FreeDofs::all_but(16, &model.fixed_coordinates());
            let (hxx, hxt) = model.second_derivatives(&x, &theta).unwrap();
            let kkt = kkt_matrix(
                &objective,
                &theta,
                damping,
                &free,
                &free.restrict(&hxx, true),
                &free.restrict(&hxt, false),
            );
            let mut lu = LuSolver::default();
            assert!(lu.factorize(&kkt));
            let mut rhs = vec![0.0; kkt.nrows()];
            for (i, g) in step.gradient.iter().enumerate() {
                rhs[free.count() + i] = -g;
            }
            let reference = lu.solve(&rhs);
            let dx_ref = free.scatter(&reference[..free.count()]);
            for (a, b) in step.dtheta.iter().zip(&reference[free.count()..]) {
                assert!((a - b).abs() < 1e-10 * (1.0 + b.abs()), "Δθ {a} vs {b}");
            }
            for (a, b) in step.dx.iter().zip(&dx_ref) {
                assert!((a - b).abs() < 1e-10 * (1.0 + b.abs()), "Δx {a} vs {b}");
            }
            // Δx is the linearized equilibrium change: H Δx + C Δθ = 0 on free coordinates.
            let h_dx = numerics::mul_vec(&hxx, &step.dx);
            let c_dt = numerics::mul_vec(&hxt, &step.dtheta);
            for i in 1..16 {
                assert!((h_dx[i] + c_dt[i]).abs() < 1e-10, "row {i}");
            }
            step_norms.push(numerics::dot(&step.dtheta, &step.dtheta).sqrt());
        }
        // Damping shortens the step.
        assert!(step_norms[1] < 0.9 * step_norms[0], "{step_norms:?}");
    }

    #[test]
    fn gauss_newton_recovers_reachable_target_and_decreases_monotonically() {
        let mut model = ToyModel::new(20, 5);
        let theta_true = [0.7, -0.4, 0.2, 0.9, -0.6];
        let objective = objective_for(&mut model, &theta_true, 1e-8);
        let result = optimize(
            &mut model,
            &objective,
            &[0.0; 5],
            &[0.0; 20],
            &InverseOptions::default(),
            |_| {},
        )
        .unwrap();
        assert!(result.converged, "decrement {}", result.decrement);
        for w in result.objective_history.windows(2) {
            assert!(
                w[1] <= w[0],
                "objective increased: {:?}",
                result.objective_history
            );
        }
        for (t, w) in result.theta.iter().zip(theta_true) {
            assert!((t - w).abs() < 1e-3, "theta {:?}", result.theta);
        }
        assert!(
            objective.distance_term(&result.positions) < 1e-8,
            "{} {:?} {}",
            objective.distance_term(&result.positions),
            result.objective_history,
            result.decrement
        );
    }

    #[test]
    fn a_plate_worse_than_the_start_from_the_target_is_not_returned() {
        let mut toy = ToyModel::new(20, 5);
        let objective = objective_for(&mut toy, &[0.7, -0.4, 0.2, 0.9, -0.6], 1e-6);
        // Solving from the target with θ away from the start lands on a far branch, as a
        // multistable shell can.
        let mut model = ToyModel {
            far_branch_from: Some(objective.target.clone()),
            ..toy
        };
        let start_x = model.equilibrium(&[0.0; 5], &[0.0; 20]).unwrap();
        let from_start = |model: &mut ToyModel| {
            optimize(
                model,
                &objective,
                &[0.0; 5],
                &start_x,
                &InverseOptions::default(),
                |_| {},
            )
            .unwrap()
        };
        let result = from_start(&mut model);
        assert!(result.kept_start);
        assert!(!result.converged);
        assert_eq!(result.theta, vec![0.0; 5]);
        assert_eq!(result.positions, start_x);
        // Without the far branch the same run improves on the start and keeps its result.
        let result = from_start(&mut ToyModel::new(20, 5));
        assert!(!result.kept_start);
        assert!(result.theta.iter().any(|t| t.abs() > 0.1));
    }

    /// A multistable toy: from the target, plates with some |θ| beyond 0.45 land on a far
    /// branch, and the chain (warm-started) walks past that on its way to the true θ.
    /// Optimized from θ = 0 with `options`: the result, the model and the objective, and
    /// the objective at θ = 0.
    fn multistable_run(options: &InverseOptions) -> (InverseResult, ToyModel, Objective, f64) {
        let mut toy = ToyModel::new(20, 5);
        let objective = objective_for(&mut toy, &[0.7, -0.4, 0.2, 0.9, -0.6], 1e-6);
        let mut model = ToyModel {
            far_branch_from: Some(objective.target.clone()),
            far_beyond: 0.45,
            ..toy
        };
        let start_x = model.equilibrium(&[0.0; 5], &[0.0; 20]).unwrap();
        let start_f = objective.value(&start_x, &[0.0; 5]);
        let result =
            optimize(&mut model, &objective, &[0.0; 5], &start_x, options, |_| {}).unwrap();
        (result, model, objective, start_f)
    }

    #[test]
    fn a_chain_that_ends_on_a_multistable_plate_falls_back_to_its_last_verified_plate() {
        let (result, mut model, objective, start_f) = multistable_run(&InverseOptions::default());
        assert!(!result.kept_start);
        let largest = result.theta.iter().fold(0.0f64, |m, t| m.max(t.abs()));
        assert!(largest > 0.0 && largest <= 0.45, "θ {:?}", result.theta);
        // The positions are the plate's equilibrium from the target, and better than θ = 0.
        let from_target = model.equilibrium(&result.theta, &objective.target).unwrap();
        assert_eq!(result.positions, from_target);
        let f = objective.value(&result.positions, &result.theta);
        assert!(f < 0.5 * start_f, "objective {f}, start {start_f}");
    }

    /// Without restarts the plate is still checked from the target: the chain's last
    /// verified plate comes back, never the warm-started chain's end.
    #[test]
    fn without_restarts_the_plate_is_still_the_one_solved_from_the_target() {
        let options = InverseOptions {
            target_restarts: 0,
            ..InverseOptions::default()
        };
        let (result, mut model, objective, _) = multistable_run(&options);
        assert_eq!(result.target_restarts, 0);
        let largest = result.theta.iter().fold(0.0f64, |m, t| m.max(t.abs()));
        assert!(largest <= 0.45, "θ {:?}", result.theta);
        let from_target = model.equilibrium(&result.theta, &objective.target).unwrap();
        assert_eq!(result.positions, from_target);
    }

    /// A stiff toy with `n` coordinates whose target is moved off the reachable set by up to
    /// `offset` per coordinate.
    fn unreachable_problem(n: usize, offset: f64) -> (ToyModel, Objective) {
        let mut model = ToyModel {
            cubic: 2.0,
            ..ToyModel::new(n, 5)
        };
        let mut objective = objective_for(&mut model, &[0.7, -0.4, 0.2, 0.9, -0.6], 1e-4);
        for (i, t) in objective.target.iter_mut().enumerate().skip(1) {
            *t += offset * (1.3 * i as f64).sin();
        }
        (model, objective)
    }

    #[test]
    fn the_gauss_newton_model_never_predicts_a_decrease_beyond_the_objective() {
        // The bound behind IMPOSSIBLE_DECREASE: the model is a sum of squares, so its full
        // step lowers it by at most the objective, near and far from the optimum, with the
        // target reachable or not.
        for offset in [0.0, 1.0] {
            let (mut model, objective) = unreachable_problem(21, offset);
            let mut solvers = StepSolvers::default();
            for k in 0..6 {
                let theta: Vec<f64> = (0..5).map(|i| 0.3 * k as f64 * (i as f64).cos()).collect();
                let x = model.equilibrium(&theta, &[0.0; 21]).unwrap();
                let f = objective.value(&x, &theta);
                let step =
                    gauss_newton_step(&mut model, &objective, &x, &theta, &mut solvers).unwrap();
                assert!(!step.steepest_descent);
                let decrement = 0.5 * step.slope.abs();
                assert!(decrement <= f * (1.0 + 1e-9), "{decrement} > {f}");
            }
        }
    }

    #[test]
    fn steps_that_predict_more_than_the_objective_are_not_searched() {
        // An adjoint a million times too large: every step predicts far more decrease than
        // the objective holds, and no trial is solved along any of them.
        let (mut model, objective) = unreachable_problem(21, 1.0);
        model.adjoint_scale = Some(1e6);
        let result = optimize(
            &mut model,
            &objective,
            &[0.0; 5],
            &[0.0; 21],
            &InverseOptions::default(),
            |_| panic!("no step is accepted"),
        )
        .unwrap();
        assert_eq!(result.timings.trials, 0);
        assert_eq!(result.iterations, 0);
        assert_eq!(result.theta, vec![0.0; 5]);
    }

    #[test]
    fn anderson_acceleration_reaches_the_same_optimum_of_an_unreachable_target_sooner() {
        // A large-residual problem, where Gauss-Newton is linear.
        let (mut model, objective) = unreachable_problem(20, 4.0);
        let run = |model: &mut ToyModel, anderson_memory: usize| {
            let options = InverseOptions {
                anderson_memory,
                stall_fraction: 0.0,
                decrement_tolerance: 1e-12,
                ..InverseOptions::default()
            };
            optimize(model, &objective, &[0.0; 5], &[0.0; 20], &options, |_| {}).unwrap()
        };
        let plain = run(&mut model, 0);
        let accelerated = run(&mut model, 4);
        assert!(plain.converged && accelerated.converged);
        let (fp, fa) = (
            *plain.objective_history.last().unwrap(),
            *accelerated.objective_history.last().unwrap(),
        );
        eprintln!(
            "plain {} steps, accelerated {} steps, objective {fp} / {fa}",
            plain.iterations, accelerated.iterations
        );
        assert!((fp - fa).abs() < 1e-9 * fp, "{fp} vs {fa}");
        assert!(
            accelerated.iterations < plain.iterations,
            "{} vs {}",
            accelerated.iterations,
            plain.iterations
        );
    }

    /// 7 "vertices" of 3 coordinates, an unreachable target, optimized with the default
    /// options: METHOD.md's least squares leaves one vertex farther than the others.
    fn optimized_unreachable() -> (ToyModel, Objective, InverseResult) {
        let (mut model, objective) = unreachable_problem(21, 1.0);
        let options = InverseOptions::default();
        let optimized = optimize(
            &mut model,
            &objective,
            &[0.0; 5],
            &[0.0; 21],
            &options,
            |_| {},
        )
        .unwrap();
        (model, objective, optimized)
    }

    #[test]
    fn worst_vertex_passes_lower_the_largest_distance_and_only_run_beyond_the_goal() {
        let (mut model, objective, optimized) = optimized_unreachable();
        let options = InverseOptions::default();
        let before = objective.distance_stats(&optimized.positions);
        let (max0, avg0) = (before.max, before.average);

        // Within the goal: nothing runs, the plate is the optimized one.
        let within = worst::reduce_worst_distance(
            &mut model,
            &objective,
            optimized.clone(),
            1.01 * max0,
            &options,
            |_| panic!("no step within the goal"),
            |_| panic!("no pass within the goal"),
        )
        .unwrap();
        assert_eq!(within.passes, 0);
        assert_eq!(within.result.theta, optimized.theta);
        assert_eq!(within.result.iterations, optimized.iterations);

        // Beyond it: passes run and keep the plate with the smallest maximum.
        let mut reported = Vec::new();
        let mut steps_reported = 0;
        let passes = worst::reduce_worst_distance(
            &mut model,
            &objective,
            optimized.clone(),
            0.5 * max0,
            &options,
            |_| steps_reported += 1,
            |pass| reported.push(pass),
        )
        .unwrap();
        // The goal is out of reach: every pass runs.
        assert_eq!(passes.passes, worst::MAX_PASSES);
        assert_eq!(reported.len(), passes.passes);
        assert_eq!((passes.max_before, passes.average_before), (max0, avg0));
        let after = objective.distance_stats(&passes.result.positions);
        let (max1, avg1) = (after.max, after.average);
        let best_kept = reported
            .iter()
            .filter(|r| r.kept)
            .map(|r| r.max)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(max1, best_kept);
        assert!(max1 < 0.95 * max0, "largest distance {max0} → {max1}");
        assert!(avg1 <= worst::AVERAGE_GROWTH_LIMIT * avg0);
        // The plate returned is in equilibrium for its θ, and counts every pass's steps.
        let x = model
            .equilibrium(&passes.result.theta, &passes.result.positions)
            .unwrap();
        let moved = x
            .iter()
            .zip(&passes.result.positions)
            .fold(0.0, |m: f64, (a, b)| m.max((a - b).abs()));
        assert!(moved < 1e-10, "{moved}");
        assert!(passes.result.iterations > optimized.iterations);
        // Every pass's steps reach the caller's step callback.
        assert_eq!(
            steps_reported,
            passes.result.iterations - optimized.iterations
        );
        eprintln!("max {max0:.4} → {max1:.4}, average {avg0:.4} → {avg1:.4}, {reported:?}");

        // Plates that would not stay in their shape are never kept: the optimized one stands.
        model.unstable_unless_zero = true;
        let unstable = worst::reduce_worst_distance(
            &mut model,
            &objective,
            optimized.clone(),
            0.5 * max0,
            &options,
            |_| {},
            |pass| assert!(!pass.kept),
        )
        .unwrap();
        assert_eq!(unstable.passes, worst::MAX_PASSES);
        assert_eq!(unstable.result.theta, optimized.theta);
        assert_eq!(unstable.result.positions, optimized.positions);
    }

    #[test]
    fn a_kept_pass_that_barely_nears_the_goal_ends_the_passes() {
        let (mut model, objective, optimized) = optimized_unreachable();
        let options = InverseOptions::default();
        let max0 = objective.distance_stats(&optimized.positions).max;
        // A goal far out of reach: the first pass is kept but brings the maximum less than
        // a tenth of the way to it.
        let goal = 0.05 * max0;
        let mut reported = Vec::new();
        let passes = worst::reduce_worst_distance(
            &mut model,
            &objective,
            optimized,
            goal,
            &options,
            |_| {},
            |pass| reported.push(pass),
        )
        .unwrap();
        assert_eq!(passes.passes, 1, "{reported:?}");
        assert!(reported[0].kept);
        assert!(max0 - reported[0].max < worst::MIN_PASS_GAIN * (max0 - goal));
        assert_eq!(
            objective.distance_stats(&passes.result.positions).max,
            reported[0].max
        );
    }

    #[test]
    fn a_plate_far_from_the_target_stops_only_on_the_far_stall_rule() {
        // 7 "vertices" of 3 coordinates, an unreachable target.
        let (mut model, objective) = unreachable_problem(21, 1.0);
        let options = |far_distance: f64| InverseOptions {
            stall_fraction: 0.5,
            stall_window: 1,
            far_stall_fraction: 0.0,
            far_distance,
            decrement_tolerance: 1e-12,
            anderson_memory: 0,
            ..InverseOptions::default()
        };
        // The rule itself: the near fraction within the far distance, the far one beyond
        // twice it, geometrically between.
        let x = model.equilibrium(&[0.0; 5], &[0.0; 21]).unwrap();
        let d = objective.average_vertex_distance(&x);
        assert!(d > 0.1);
        let blend = |far_distance: f64| InverseOptions {
            stall_fraction: 1e-2,
            far_stall_fraction: 1e-4,
            far_distance,
            ..InverseOptions::default()
        };
        let at = |far_distance: f64| stall_fraction_at(&blend(far_distance), &objective, &x);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b;
        assert!(close(at(1.01 * d), 1e-2));
        assert!(close(at(f64::INFINITY), 1e-2));
        assert!(close(at(d / 1.5), 1e-3), "{}", at(d / 1.5));
        assert!(close(at(d / 2.0), 1e-4));
        assert!(close(at(d / 3.0), 1e-4));
        assert!(close(at(0.0), 1e-4));
        assert_eq!(stall_fraction_at(&options(0.99 * d), &objective, &x), 0.0);
        assert_eq!(stall_fraction_at(&options(1.01 * d), &objective, &x), 0.5);

        let run = |model: &mut ToyModel, far_distance: f64| {
            let zero = [0.0; 21];
            let o = options(far_distance);
            optimize(model, &objective, &[0.0; 5], &zero, &o, |_| {}).unwrap()
        };
        let value = |r: &InverseResult| objective.value(&r.positions, &r.theta);
        let lenient = run(&mut model, f64::INFINITY);
        let strict = run(&mut model, 0.0);
        assert!(strict.converged && !lenient.converged);
        assert!(lenient.iterations < strict.iterations);
        assert!(
            value(&strict) < value(&lenient),
            "{} vs {}",
            value(&strict),
            value(&lenient)
        );
    }

    #[test]
    fn damping_update_shortens_a_step_by_the_line_search_factor() {
        // Along a direction the damped model's step is g/(curvature), so a step cut to s by
        // the line search must come out s times as long with the new damping.
        let mut model = ToyModel::new(12, 4);
        let objective = objective_for(&mut model, &[0.5, -0.3, 0.8, 0.1], 1e-3);
        let (dx, dtheta) = (vec![0.3; 12], vec![0.2, -0.1, 0.4, 0.05]);
        let undamped = model_curvature(&objective, &dx, &dtheta);
        assert!(undamped > objective.w_mass);
        for (damping, s) in [(0.0, 0.25), (0.7, 0.5), (2.0, 1.0 / 1024.0)] {
            let curvature = undamped + damping;
            let new_damping = damping_for_step_factor(curvature, damping, s);
            let ratio = curvature / (undamped + new_damping);
            assert!((ratio - s).abs() < 1e-12 * s, "{damping} {s}: {ratio}");
        }
    }

    #[test]
    fn regularization_shrinks_theta() {
        let mut model = ToyModel::new(20, 5);
        let theta_true = [0.7, -0.4, 0.2, 0.9, -0.6];
        let weak = objective_for(&mut model, &theta_true, 1e-6);
        let strong = objective_for(&mut model, &theta_true, 1.0);
        let opts = InverseOptions::default();
        let a = optimize(&mut model, &weak, &[0.0; 5], &[0.0; 20], &opts, |_| {}).unwrap();
        let b = optimize(&mut model, &strong, &[0.0; 5], &[0.0; 20], &opts, |_| {}).unwrap();
        let norm = |t: &[f64]| t.iter().map(|v| v * v).sum::<f64>();
        assert!(norm(&b.theta) < 0.8 * norm(&a.theta));
        assert!(b.converged && a.converged);
    }
}
