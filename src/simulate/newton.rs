//! Projected Newton for the equilibrium ∂W/∂x = 0 (METHOD.md §3, "Solve by projected
//! Newton"): exact Hessian first, then the exact Hessian with a small diagonal shift, then
//! 0.9·H + 0.1·H_psd, then H_psd; backtracking line search; stop when the Newton decrement
//! drops below the tolerance. The three vertices of the central face are removed from the
//! system (not penalized) to take out rigid motions.
//!
//! The shifted stage is ours, not METHOD.md's. Near an equilibrium of a nearly isometric mode
//! (the hat's brim), the exact Hessian has an eigenvalue a little below zero. The blended and
//! projected Hessians stiffen that mode a lot, so those steps crawl (measured on the hat:
//! 60 iterations at a decrement ratio of 0.95) towards what may be a saddle of the energy.
//! A shift of 1e-9 to 1e-4 of the largest diagonal entry keeps the exact curvature everywhere
//! else: such a solve converges in a few steps, or leaves the saddle.
//!
//! [`EquilibriumSolver`] keeps the sparsity pattern and the symbolic Cholesky factorization,
//! so repeated solves on one model (the inverse design stage) pay for them once.

use super::element::project_psd;
use super::model::ShellModel;
use super::pattern::MixedPattern;
use crate::numerics::{
    FactorError, FactorKind, FactorParams, FreeDofs, Storage, SymmetricExpansion, SymmetricFactor,
    SymmetricPattern,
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
    /// LLᵀ (or, for an indefinite Hessian, LDLᵀ) of `shifted`, buffers reused.
    factor: SymmetricFactor,
    /// Shifted copy of the Hessian values handed to the factorization, reused.
    shifted: Vec<f64>,
    /// Diagonal shift included in `shifted`.
    loaded_shift: f64,
    /// Both triangles of the reduced Hessian's pattern, built on first use.
    expansion: Option<SymmetricExpansion>,
    /// Pattern of the mixed Hessian over the free unknowns, built on first use.
    mixed: Option<MixedPattern>,
    vertex_count: usize,
}

/// Counters and timings of one equilibrium solve, and the state its Hessian ladder keeps
/// between iterations.
#[derive(Default)]
struct SolveStats {
    projected_iterations: usize,
    shifted_iterations: usize,
    /// Last shift that made the exact Hessian definite: the next try starts just below it.
    shift_memory: f64,
    /// Whether the last factorization, at the current positions, was of the unshifted exact
    /// Hessian.
    exact_at_x: bool,
    seconds_derivatives: f64,
    seconds_factorization: f64,
    seconds_line_search: f64,
}

/// How the Newton matrices of a solve are factorized.
#[derive(Clone, Copy)]
struct MatrixSettings {
    /// Diagonal shift added to every matrix.
    shift: f64,
    /// Parallelism of the factorizations and solves.
    par: Par,
}

/// A step the line search accepted.
struct AcceptedStep {
    positions: Vec<Vector3<f64>>,
    energy: f64,
    /// Step length along the Newton direction.
    length: f64,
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
        let shifted = pattern.zero_values();
        Ok(EquilibriumSolver {
            free,
            pattern,
            factor,
            shifted,
            loaded_shift: 0.0,
            expansion: None,
            mixed: None,
            vertex_count: n,
        })
    }

    /// Numerically factorizes the reduced Hessian `values` plus `shift` on the diagonal into
    /// the solver's factor buffer; false when it is not positive definite.
    fn factorize(&mut self, values: &[f64], shift: f64, par: Par) -> bool {
        self.load_shifted(values, shift);
        self.factor.llt(&self.shifted, par).is_ok()
    }

    /// Copies the reduced Hessian `values` plus `shift` on the diagonal into `shifted`, the
    /// matrix the next factorization reads.
    fn load_shifted(&mut self, values: &[f64], shift: f64) {
        self.loaded_shift = shift;
        self.shifted.copy_from_slice(values);
        self.pattern.shift_diagonal(&mut self.shifted, shift);
    }

    /// Solves `H d = rhs` in place with the last successful factorization.
    fn solve_factored(&mut self, rhs: &mut faer::Mat<f64>, par: Par) {
        self.factor.solve_in_place(rhs.as_mut(), par);
    }

    /// y = H·v with H the last factorized matrix (`shifted`, stored as its lower triangle).
    fn multiply_factorized(&self, v: &[f64]) -> Vec<f64> {
        let p = &self.pattern;
        crate::numerics::mul_symmetric_lower(p.col_ptr(), p.row_idx(), &self.shifted, v)
    }

    /// The matrix the last factorization read, without its diagonal shift, over the free
    /// unknowns (increasing coordinate order) in full symmetric storage. It is the exact
    /// Hessian at the point of that factorization when the factorization was of the exact
    /// Hessian: after [`EquilibriumSolver::factorize_hessian_at`], or after a solve that
    /// ended [`Equilibrium::stable`].
    pub fn last_factorized_hessian(&mut self) -> SparseColMat<usize, f64> {
        let mut lower = self.shifted.clone();
        for &d in self.pattern.diagonal() {
            lower[d] -= self.loaded_shift;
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
        self.load_shifted(&exact, shift);
        let factorized = self
            .factor
            .ldlt(&self.shifted, Default::default(), Par::Seq)
            .is_ok();
        if !factorized || !self.factor.is_finite() {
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
            solver.solve_factored(&mut m, Par::Seq);
            (0..b.len()).map(|i| m[(i, 0)]).collect::<Vec<f64>>()
        };
        let mut d = solve(self, rhs);
        if self.factor.kind() == Some(FactorKind::Ldlt) {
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
        let start = Instant::now();
        if model.vertex_count() != self.vertex_count {
            return Err(Error::computation(
                "simulate",
                "the solver was prepared for another model",
            ));
        }
        let mut energy = model.energy(x0, theta2)?;
        if !energy.is_finite() {
            return Err(Error::computation(
                "simulate",
                "the starting shape has a degenerate triangle (energy is not finite)",
            ));
        }
        let mut x = x0.to_vec();
        let mut decrement = f64::INFINITY;
        let mut iterations = 0;
        let par = if options.parallel_factorization {
            Par::rayon(0)
        } else {
            Par::Seq
        };
        let mut stats = SolveStats::default();
        let mut history = Vec::new();
        let mut smallest_decrement = f64::INFINITY;
        let mut gave_up = false;
        while iterations < options.max_iterations {
            if start.elapsed().as_secs_f64() > options.time_limit_s {
                break;
            }
            let settings = MatrixSettings {
                shift: options.regularization,
                par,
            };
            let (step, slope, used_exact) =
                self.newton_direction(model, &x, theta2, settings, &mut stats)?;
            decrement = 0.5 * (-slope);
            if !decrement.is_finite() {
                return Err(Error::computation(
                    "simulate",
                    "the Newton step is not finite",
                ));
            }
            if decrement < options.tolerance {
                break;
            }
            smallest_decrement = smallest_decrement.min(decrement);
            if options.stop_when_snapping
                && ((smallest_decrement < 1e-3 && decrement > 10.0 * smallest_decrement)
                    || stats.projected_iterations >= 2)
            {
                break;
            }
            iterations += 1;
            let clock = Instant::now();
            let accepted = self.line_search(model, theta2, &x, &step, energy, slope);
            stats.seconds_line_search += clock.elapsed().as_secs_f64();
            // None: no decrease is measurable any more, the energy is at rounding level.
            let Some(accepted) = accepted else { break };
            energy = accepted.energy;
            history.push((decrement, accepted.length, used_exact));
            x = accepted.positions;
            stats.exact_at_x = false;
            if let Some(refuse) = refuse {
                if accepted.length == 1.0 && decrement < REFUSAL_DECREMENT && refuse(&x) {
                    gave_up = true;
                    break;
                }
            }
        }
        Ok(Equilibrium {
            positions: x,
            iterations,
            decrement,
            energy,
            seconds: start.elapsed().as_secs_f64(),
            converged: !gave_up && decrement < options.tolerance,
            projected_iterations: stats.projected_iterations,
            shifted_iterations: stats.shifted_iterations,
            stable: stats.exact_at_x,
            seconds_derivatives: stats.seconds_derivatives,
            seconds_factorization: stats.seconds_factorization,
            seconds_line_search: stats.seconds_line_search,
            history,
            gave_up,
        })
    }

    /// The Newton direction at `x` over the free unknowns, with gᵀd and whether the exact
    /// Hessian (shifted or not) gave it; see [`Self::factorize_newton_matrix`].
    fn newton_direction(
        &mut self,
        model: &ShellModel,
        x: &[Vector3<f64>],
        theta2: &[f64],
        settings: MatrixSettings,
        stats: &mut SolveStats,
    ) -> Result<(Vec<f64>, f64, bool)> {
        let clock = Instant::now();
        let (full_gradient, exact) = model.assemble(&self.pattern, x, theta2, |h| h, true);
        let g = self.free.gather(&full_gradient);
        stats.seconds_derivatives += clock.elapsed().as_secs_f64();
        let used_exact = self.factorize_newton_matrix(model, x, theta2, &exact, settings, stats)?;
        let par = settings.par;
        let clock = Instant::now();
        let dim = self.pattern.dimension();
        let mut rhs = faer::Mat::<f64>::from_fn(dim, 1, |i, _| -g[i]);
        self.solve_factored(&mut rhs, par);
        let step: Vec<f64> = (0..dim).map(|i| rhs[(i, 0)]).collect();
        let slope: f64 = g.iter().zip(&step).map(|(a, b)| a * b).sum();
        stats.seconds_factorization += clock.elapsed().as_secs_f64();
        Ok((step, slope, used_exact))
    }

    /// Factorizes the Newton matrix at `x`, whose exact reduced Hessian is `exact`: that
    /// Hessian plus the settings' shift, else with the smallest small shift that makes it definite
    /// ([`Self::factorize_shifted`]), else 0.9·H + 0.1·H_psd, else H_psd. True when the
    /// exact Hessian was used; an error when even H_psd cannot be factorized.
    fn factorize_newton_matrix(
        &mut self,
        model: &ShellModel,
        x: &[Vector3<f64>],
        theta2: &[f64],
        exact: &[f64],
        settings: MatrixSettings,
        stats: &mut SolveStats,
    ) -> Result<bool> {
        let MatrixSettings { shift, par } = settings;
        let clock = Instant::now();
        let mut used_exact = self.factorize(exact, shift, par);
        stats.exact_at_x = used_exact;
        if !used_exact {
            if let Some(tau) = self.factorize_shifted(exact, stats.shift_memory / 10.0, par) {
                stats.shift_memory = tau;
                stats.shifted_iterations += 1;
                used_exact = true;
            }
        }
        stats.seconds_factorization += clock.elapsed().as_secs_f64();
        if used_exact {
            return Ok(true);
        }
        stats.projected_iterations += 1;
        // The projection pass is derivative work; keep the timings honest.
        let clock = Instant::now();
        let psd = model.assemble_hessian(&self.pattern, x, theta2, |h| project_psd(&h));
        stats.seconds_derivatives += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let blended: Vec<f64> = exact
            .iter()
            .zip(&psd)
            .map(|(h, p)| 0.9 * h + 0.1 * p)
            .collect();
        if !self.factorize(&blended, shift, par) {
            self.factorize_projected(&psd, shift, par)?;
        }
        stats.seconds_factorization += clock.elapsed().as_secs_f64();
        Ok(false)
    }

    /// Backtracking (Armijo) line search on the energy from `x` (energy `energy`) along the
    /// free-unknown `step` with directional derivative `slope` < 0: at most 60 halvings from
    /// length 1. None when none decreases the energy enough.
    fn line_search(
        &self,
        model: &ShellModel,
        theta2: &[f64],
        x: &[Vector3<f64>],
        step: &[f64],
        energy: f64,
        slope: f64,
    ) -> Option<AcceptedStep> {
        let mut t = 1.0;
        let mut trial = x.to_vec();
        for _ in 0..60 {
            for (i, r) in self.free.iter() {
                trial[i / 3][i % 3] = x[i / 3][i % 3] + t * step[r];
            }
            let e = model.energy_unchecked(&trial, theta2);
            if e.is_finite() && e <= energy + 1e-4 * t * slope {
                return Some(AcceptedStep {
                    positions: trial,
                    energy: e,
                    length: t,
                });
            }
            t *= 0.5;
        }
        None
    }

    /// Factorizes the exact Hessian `values` plus the smallest shift τ = 10ᵏ·`from` (at least
    /// 1e-9 of the largest diagonal entry, at most 1e-4 of it) that makes it positive
    /// definite; the shift used, or `None` when even the largest fails (then the mode is
    /// not merely soft and the projected Hessians take over).
    fn factorize_shifted(&mut self, values: &[f64], from: f64, par: Par) -> Option<f64> {
        let scale = self.pattern.largest_diagonal(values);
        let mut tau = from.max(1e-9 * scale);
        while tau <= 1e-4 * scale {
            if self.factorize(values, tau, par) {
                return Some(tau);
            }
            tau *= 10.0;
        }
        None
    }

    /// Factorizes the projected Hessian, raising the shift when it is only semi-definite.
    fn factorize_projected(&mut self, psd: &[f64], shift: f64, par: Par) -> Result<()> {
        let scale = self.pattern.largest_diagonal(psd).max(f64::MIN_POSITIVE);
        let mut s = shift;
        for _ in 0..12 {
            if self.factorize(psd, s, par) {
                return Ok(());
            }
            s = (s * 10.0).max(1e-12 * scale);
        }
        Err(Error::computation(
            "simulate",
            "the projected Hessian could not be factorized (degenerate plate?)",
        ))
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
