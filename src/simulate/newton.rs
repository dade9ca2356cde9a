//! Projected Newton for the equilibrium ∂W/∂x = 0 (METHOD.md §3, "Solve by projected
//! Newton"): exact Hessian first, then the exact Hessian with a small diagonal shift, then
//! 0.9·H + 0.1·H_psd, then H_psd; backtracking line search; stop when the Newton decrement
//! drops below the tolerance. The three vertices of the central face are removed from the
//! system (not penalized) to take out rigid motions.
//!
//! The shifted stage is ours, not METHOD.md's. Near an equilibrium of a nearly isometric mode
//! (the hat's brim), the exact Hessian has an eigenvalue a little below zero. The blended and
//! projected Hessians stiffen that mode a lot, so those steps crawl (dozens of iterations at a
//! decrement ratio near 1 on the hat) towards what may be a saddle of the energy.
//! A shift of 1e-9 to 1e-4 of the largest diagonal entry keeps the exact curvature everywhere
//! else: such a solve converges in a few steps, or leaves the saddle.
//!
//! The loop is the shared driver [`crate::numerics::newton_minimize`] with its
//! [`Regularization::Ladder`]; this module supplies the shell energy over the free unknowns.
//! [`EquilibriumSolver`] keeps the sparsity pattern and the symbolic Cholesky factorization,
//! so repeated solves on one model (the inverse design stage) pay for them once.

use super::element::project_psd;
use super::model::ShellModel;
use super::pattern::MixedPattern;
use crate::numerics::{
    newton_minimize, Derivatives, FactorError, FactorKind, FactorParams, FreeDofs, NewtonEnergy,
    NewtonError, NewtonMatrix, NewtonProblem, NewtonRun, NewtonSettings, NewtonStart, RefusalTest,
    Regularization, Storage, SymmetricExpansion, SymmetricFactor, SymmetricPattern, Tolerance,
};
use crate::{Error, Result};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::Par;
use nalgebra::Vector3;
use std::time::Instant;

/// Settings of the Newton solve.
#[derive(Debug, Clone)]
pub struct NewtonOptions {
    /// Stop when the Newton decrement ½·(−gᵀd) falls below this (reference: 1e-6).
    pub tolerance: f64,
    /// Iteration cap (reference: 1000).
    pub max_iterations: usize,
    /// Shift added to the Hessian's diagonal before factorizing (reference: 1e-10).
    pub regularization: f64,
    /// Run the numeric Cholesky factorization on several threads. Off by default: for plates
    /// of a few thousand vertices the sequential factorization is as fast and uses less CPU;
    /// element assembly is parallel either way.
    pub parallel_factorization: bool,
    /// Give up (unconverged) when the solve is snapping to another branch rather than
    /// settling near its start: the decrement, once below 1e-3, grows tenfold (the start was
    /// next to an unstable equilibrium, and the solve is leaving it), or a second iteration
    /// needs the projected Hessian (no small shift makes the exact one definite). For
    /// line-search trials, which such a snap fails anyway: it saves the many iterations a
    /// solve spends leaving an unstable equilibrium.
    pub stop_when_snapping: bool,
    /// Wall-time bound (seconds): the solve stops unconverged at the first iteration that
    /// starts after it. Infinite by default.
    pub time_limit_s: f64,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tolerance: 1e-6,
            max_iterations: 1000,
            regularization: 1e-10,
            parallel_factorization: false,
            stop_when_snapping: false,
            time_limit_s: f64::INFINITY,
        }
    }
}

/// Result of an equilibrium solve.
#[derive(Debug, Clone)]
pub struct Equilibrium {
    /// Equilibrium positions (mm), same vertex order as the plate.
    pub positions: Vec<Vector3<f64>>,
    /// Newton iterations taken.
    pub iterations: usize,
    /// Last Newton decrement ½·(−gᵀd).
    pub decrement: f64,
    /// Energy at `positions`.
    pub energy: f64,
    /// Wall time of the solve (s).
    pub seconds: f64,
    /// True when the decrement fell below the tolerance.
    pub converged: bool,
    /// Iterations that could not use the exact Hessian (blended or projected instead).
    pub projected_iterations: usize,
    /// Iterations that used the exact Hessian with a diagonal shift (it was indefinite).
    pub shifted_iterations: usize,
    /// The exact Hessian at `positions` is positive definite: a stable equilibrium (a strict
    /// local minimum of the energy), not a saddle that no real plate would stay in.
    pub stable: bool,
    /// Wall time spent on gradients and Hessians (s).
    pub seconds_derivatives: f64,
    /// Wall time spent on numeric factorizations and solves (s).
    pub seconds_factorization: f64,
    /// Wall time spent in line searches (s).
    pub seconds_line_search: f64,
    /// Per iteration: Newton decrement, accepted step length, and whether the exact Hessian
    /// was used (with or without a shift).
    pub history: Vec<(f64, f64, bool)>,
    /// The solve stopped early because its caller's test refused the nearly converged
    /// positions ([`EquilibriumSolver::solve_unless`]); `converged` is false.
    pub gave_up: bool,
}

/// Reusable Newton solver state for one plate mesh (any model of it, whatever its rest
/// forms): free-unknown numbering, the lower-triangular sparsity pattern of the reduced
/// Hessian and its symbolic Cholesky factorization.
pub struct EquilibriumSolver {
    /// Reduced index of each of the 3n unknowns (`None` for fixed vertices).
    free: FreeDofs,
    pattern: SymmetricPattern,
    /// The (shifted) Hessian last handed to the factorization and its LLᵀ (or, for an
    /// indefinite Hessian, LDLᵀ), buffers reused.
    matrix: NewtonMatrix,
    /// Both triangles of the reduced Hessian's pattern, built on first use.
    expansion: Option<SymmetricExpansion>,
    /// Pattern of the mixed Hessian over the free unknowns, built on first use.
    mixed: Option<MixedPattern>,
    vertex_count: usize,
}

/// The energy of one model at one θ2 over the solver's free unknowns, as the Newton driver
/// sees it.
struct ShellEnergy<'a> {
    model: &'a ShellModel,
    theta2: &'a [f64],
    pattern: &'a SymmetricPattern,
    free: &'a FreeDofs,
}

impl NewtonEnergy for ShellEnergy<'_> {
    type Point = Vec<Vector3<f64>>;

    fn energy(&self, x: &Self::Point) -> f64 {
        self.model.energy_unchecked(x, self.theta2)
    }

    /// Every trial is admitted: a degenerate one has a non-finite energy.
    fn admissible(&self, _: &Self::Point) -> bool {
        true
    }

    fn derivatives(&self, x: &Self::Point, out: &mut Derivatives) {
        let (full_gradient, exact) = self
            .model
            .assemble(self.pattern, x, self.theta2, |h| h, true);
        out.gradient = self.free.gather(&full_gradient);
        out.exact = exact;
    }

    fn projected_hessian(&self, x: &Self::Point, out: &mut Derivatives) {
        out.projected = self
            .model
            .assemble_hessian(self.pattern, x, self.theta2, |h| project_psd(&h));
    }

    fn step(&self, x: &Self::Point, direction: &[f64], t: f64, trial: &mut Self::Point) {
        for (i, r) in self.free.iter() {
            trial[i / 3][i % 3] = x[i / 3][i % 3] + t * direction[r];
        }
    }
}

/// A caller's test of nearly converged positions: true when it will discard them.
pub type Refusal<'a> = dyn Fn(&[Vector3<f64>]) -> bool + 'a;

/// Decrement below which a full Newton step lands where [`EquilibriumSolver::solve_unless`]
/// may offer the positions for refusal: near convergence the decrement after a full step is
/// about 0.01 of the square of the one before, so from 1e-2 the next iteration mostly only
/// confirms convergence and barely moves the plate.
pub const REFUSAL_DECREMENT: f64 = 1e-2;

/// Iterative refinement steps of solves with an unpivoted LDLᵀ of an indefinite Hessian.
const LDLT_REFINEMENT_STEPS: usize = 3;

/// Most halvings of the step length in one line search.
const LINE_SEARCH_HALVINGS: usize = 60;

impl EquilibriumSolver {
    /// Prepares the solver for `model`: numbering, pattern, symbolic factorization.
    pub fn new(model: &ShellModel) -> Result<Self> {
        let n = model.vertex_count();
        let fixed = model.fixed_vertices();
        let free = FreeDofs::new(3 * n, |i| !fixed.contains(&(i / 3)));
        let dofs = model.stencil_dofs(|i| free.get(i));
        let pattern = SymmetricPattern::new(free.count(), &dofs, Storage::Lower);
        let params = FactorParams {
            // Scratch for the largest parallelism the solver may use.
            max_parallelism: Par::rayon(0),
            ..Default::default()
        };
        let factor = SymmetricFactor::new(&pattern, &params).map_err(|e| {
            let message = match e {
                FactorError::Symbolic(m) => format!("symbolic factorization failed: {m}"),
                FactorError::OutOfMemory => "out of memory for the factorization".into(),
                e => e.to_string(),
            };
            Error::computation("simulate", message)
        })?;
        let matrix = NewtonMatrix::new(factor, &pattern);
        Ok(EquilibriumSolver {
            free,
            pattern,
            matrix,
            expansion: None,
            mixed: None,
            vertex_count: n,
        })
    }

    /// Numerically factorizes the reduced Hessian `values` plus `shift` on the diagonal into
    /// the solver's factor buffer; false when it is not positive definite.
    fn factorize(&mut self, values: &[f64], shift: f64, par: Par) -> bool {
        self.matrix.factorize(&self.pattern, values, shift, par)
    }

    /// y = H·v with H the last factorized matrix (stored as its lower triangle).
    fn multiply_factorized(&self, v: &[f64]) -> Vec<f64> {
        let p = &self.pattern;
        crate::numerics::mul_symmetric_lower(p.col_ptr(), p.row_idx(), self.matrix.values(), v)
    }

    /// The matrix the last factorization read, without its diagonal shift, over the free
    /// unknowns (increasing coordinate order) in full symmetric storage. It is the exact
    /// Hessian at the point of that factorization when the factorization was of the exact
    /// Hessian: after [`EquilibriumSolver::factorize_hessian_at`], or after a solve that
    /// ended [`Equilibrium::stable`].
    pub fn last_factorized_hessian(&mut self) -> SparseColMat<usize, f64> {
        let mut lower = self.matrix.values().to_vec();
        for &d in self.pattern.diagonal() {
            lower[d] -= self.matrix.shift();
        }
        self.symmetric(&lower)
    }

    /// The exact reduced Hessian of `model` at `x` over the free unknowns, in full symmetric
    /// storage, without factorizing it.
    pub fn free_hessian_at(
        &mut self,
        model: &ShellModel,
        x: &[Vector3<f64>],
        theta2: &[f64],
    ) -> SparseColMat<usize, f64> {
        let lower = model.assemble_hessian(&self.pattern, x, theta2, |h| h);
        self.symmetric(&lower)
    }

    fn symmetric(&mut self, lower: &[f64]) -> SparseColMat<usize, f64> {
        let expansion = self
            .expansion
            .get_or_insert_with(|| SymmetricExpansion::of_lower(&self.pattern));
        let dim = self.pattern.dimension();
        SparseColMat::new(
            SymbolicSparseColMat::new_checked(
                dim,
                dim,
                expansion.col_ptr.clone(),
                None,
                expansion.row_idx.clone(),
            ),
            expansion.values(lower),
        )
    }

    /// ∂²W/∂x∂θ2 of `model` at `(x, θ2)` with rows the free unknowns (increasing coordinate
    /// order) and columns the vertices' θ2.
    pub fn free_mixed_hessian_at(
        &mut self,
        model: &ShellModel,
        x: &[Vector3<f64>],
        theta2: &[f64],
    ) -> SparseColMat<usize, f64> {
        let free = &self.free;
        let pattern = self
            .mixed
            .get_or_insert_with(|| model.mixed_pattern(self.pattern.dimension(), |i| free.get(i)));
        let values = model.assemble_mixed(pattern, x, theta2);
        SparseColMat::new(
            SymbolicSparseColMat::new_checked(
                pattern.rows,
                pattern.cols,
                pattern.col_ptr.clone(),
                None,
                pattern.row_idx.clone(),
            ),
            values,
        )
    }

    /// Factorizes the exact reduced Hessian of `model` at `x` plus `shift` on the diagonal,
    /// with the solver's symbolic analysis (for adjoint solves at an equilibrium); false when
    /// it is not positive definite.
    pub fn factorize_hessian_at(
        &mut self,
        model: &ShellModel,
        x: &[Vector3<f64>],
        theta2: &[f64],
        shift: f64,
    ) -> bool {
        let exact = model.assemble_hessian(&self.pattern, x, theta2, |h| h);
        self.factorize(&exact, shift, Par::Seq)
    }

    /// Factorizes the exact reduced Hessian of `model` at `x` plus `shift` on the diagonal as
    /// LDLᵀ, without pivoting, with the solver's symbolic analysis: for adjoint solves at an
    /// equilibrium that is not a strict minimum. It needs no more memory than the Cholesky
    /// (a general sparse LU of the hat's Hessian peaked at 4.4 GB and took a minute). False
    /// when a pivot vanishes or the factor is not finite.
    pub fn factorize_hessian_indefinite_at(
        &mut self,
        model: &ShellModel,
        x: &[Vector3<f64>],
        theta2: &[f64],
        shift: f64,
    ) -> bool {
        let exact = model.assemble_hessian(&self.pattern, x, theta2, |h| h);
        self.matrix.load(&self.pattern, &exact, shift);
        let factorized = self.matrix.factorize_ldlt(Par::Seq);
        if !factorized || !self.matrix.factor().is_finite() {
            return false;
        }
        // Without pivoting the factor can be unstable: accept it only if it solves a known
        // system (after refinement) to a small relative error.
        let probe: Vec<f64> = (0..self.pattern.dimension())
            .map(|i| 1.0 + 0.5 * ((i as f64) * 0.618_034).fract())
            .collect();
        let rhs = self.multiply_factorized(&probe);
        let solved = self.solve_free(&rhs);
        let error = solved
            .iter()
            .zip(&probe)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let norm = probe.iter().map(|v| v * v).sum::<f64>().sqrt();
        error <= 1e-6 * norm
    }

    /// Solves H·d = rhs over the free unknowns (numbered in increasing coordinate order) with
    /// the last successful factorization. An indefinite (LDLᵀ) factor, unpivoted, is polished
    /// by iterative refinement against the matrix.
    pub fn solve_free(&mut self, rhs: &[f64]) -> Vec<f64> {
        let solve = |solver: &mut Self, b: &[f64]| {
            let mut m = faer::Mat::<f64>::from_fn(b.len(), 1, |i, _| b[i]);
            solver.matrix.factor().solve_in_place(m.as_mut(), Par::Seq);
            (0..b.len()).map(|i| m[(i, 0)]).collect::<Vec<f64>>()
        };
        let mut d = solve(self, rhs);
        if self.matrix.factor().kind() == Some(FactorKind::Ldlt) {
            for _ in 0..LDLT_REFINEMENT_STEPS {
                let hd = self.multiply_factorized(&d);
                let residual: Vec<f64> = rhs.iter().zip(&hd).map(|(b, y)| b - y).collect();
                let correction = solve(self, &residual);
                for (di, ci) in d.iter_mut().zip(&correction) {
                    *di += ci;
                }
            }
        }
        d
    }

    /// Finds the equilibrium of `model` for `theta2` (per vertex, radians), starting at `x0`.
    /// Non-convergence within the iteration cap is reported in the result, not as an error;
    /// errors are size mismatches and non-finite energies at the start.
    pub fn solve(
        &mut self,
        model: &ShellModel,
        theta2: &[f64],
        x0: &[Vector3<f64>],
        options: &NewtonOptions,
    ) -> Result<Equilibrium> {
        self.solve_unless(model, theta2, x0, options, None)
    }

    /// [`EquilibriumSolver::solve`] for a caller that will discard the equilibrium when
    /// `refuse` says so of its positions (a line-search trial whose objective fails): after
    /// a full Newton step from a decrement below [`REFUSAL_DECREMENT`], where the next
    /// iteration would only confirm convergence (its decrement, quadratically smaller, below
    /// the tolerance) and leave the positions as they are, the positions are offered to
    /// `refuse` first. If it refuses them, the solve stops there (`gave_up`), without the
    /// Hessian assembly and factorization of that last iteration.
    pub fn solve_unless(
        &mut self,
        model: &ShellModel,
        theta2: &[f64],
        x0: &[Vector3<f64>],
        options: &NewtonOptions,
        refuse: Option<&Refusal<'_>>,
    ) -> Result<Equilibrium> {
        let started = Instant::now();
        if model.vertex_count() != self.vertex_count {
            return Err(Error::computation(
                "simulate",
                "the solver was prepared for another model",
            ));
        }
        let energy = model.energy(x0, theta2)?;
        if !energy.is_finite() {
            return Err(Error::computation(
                "simulate",
                "the starting shape has a degenerate triangle (energy is not finite)",
            ));
        }
        let shell = ShellEnergy {
            model,
            theta2,
            pattern: &self.pattern,
            free: &self.free,
        };
        let test = |x: &Vec<Vector3<f64>>| refuse.is_some_and(|refuse| refuse(x));
        let settings = NewtonSettings {
            tolerance: Tolerance::Absolute(options.tolerance),
            max_iterations: options.max_iterations,
            regularization: Regularization::Ladder {
                shift: options.regularization,
            },
            par: if options.parallel_factorization {
                Par::rayon(0)
            } else {
                Par::Seq
            },
            max_halvings: LINE_SEARCH_HALVINGS,
            reuse_factor: false,
            stall_after: None,
            stop_when_snapping: options.stop_when_snapping,
            time_limit_s: options.time_limit_s,
            refusal: refuse.map(|_| RefusalTest {
                below_decrement: REFUSAL_DECREMENT,
                refuse: &test,
            }),
        };
        let problem = NewtonProblem {
            energy: &shell,
            pattern: &self.pattern,
            matrix: &mut self.matrix,
        };
        let start = NewtonStart {
            point: x0.to_vec(),
            energy,
            started,
        };
        let run = newton_minimize(problem, start, &settings).map_err(|e| {
            let message = match e {
                NewtonError::NotFinite => "the Newton step is not finite",
                NewtonError::Unfactorizable => {
                    "the projected Hessian could not be factorized (degenerate plate?)"
                }
            };
            Error::computation("simulate", message)
        })?;
        Ok(equilibrium(run, started))
    }
}

/// The equilibrium a Newton run from `started` reached.
fn equilibrium(run: NewtonRun<Vec<Vector3<f64>>>, started: Instant) -> Equilibrium {
    Equilibrium {
        positions: run.point,
        iterations: run.iterations,
        decrement: run.decrement,
        energy: run.energy,
        seconds: started.elapsed().as_secs_f64(),
        converged: run.converged,
        projected_iterations: run.projected_iterations,
        shifted_iterations: run.shifted_iterations,
        stable: run.exact_at_point,
        seconds_derivatives: run.timings.derivatives,
        seconds_factorization: run.timings.factorization,
        seconds_line_search: run.timings.line_search,
        history: run
            .history
            .iter()
            .map(|step| (step.decrement, step.length, step.exact))
            .collect(),
        gave_up: run.gave_up,
    }
}

/// Solves for the equilibrium of `model` with θ2 `theta2` (per vertex) from `x0`, with a fresh
/// solver state. Repeated solves should reuse an [`EquilibriumSolver`].
pub fn solve_equilibrium(
    model: &ShellModel,
    theta2: &[f64],
    x0: &[Vector3<f64>],
    options: &NewtonOptions,
) -> Result<Equilibrium> {
    EquilibriumSolver::new(model)?.solve(model, theta2, x0, options)
}
