//! Projected Newton over the free unknowns of an energy: one driver loop
//! ([`newton_minimize`]) for every stage that minimizes one (flattening's smoothing, the
//! simulation's equilibrium).
//!
//! Per iteration: gradient and exact Hessian from the [`NewtonEnergy`], a Newton matrix
//! made definite by the run's [`Regularization`] and factorized into a [`NewtonMatrix`]
//! (symbolic analysis reused), the direction d = −M⁻¹g and the decrement −gᵀd/2, then Armijo
//! backtracking along d through trials the energy admits. The strategies differ in how they
//! make the matrix definite, not in the loop:
//! - [`Regularization::Ladder`] (simulation): the exact Hessian, else the exact Hessian with
//!   the smallest shift 10ᵏ that makes it definite, else 0.9·H + 0.1·H_psd, else H_psd;
//! - [`Regularization::Blend`] (flattening): (1 − β)·H + β·H_psd with β adapted between
//!   iterations from how the steps went, and a diagonal shift raised once β = 1.

use std::time::Instant;

use faer::Par;

use super::factor::SymmetricFactor;
use super::pattern::SymmetricPattern;

/// An energy [`newton_minimize`] can drive: values at points, derivatives over the free unknowns
/// assembled into one [`SymmetricPattern`]'s lower-triangle values, and steps.
pub trait NewtonEnergy {
    /// All positions of a configuration, free and fixed unknowns alike.
    type Point: Clone;

    /// Energy at `x` (not finite when `x` degenerates).
    fn energy(&self, x: &Self::Point) -> f64;

    /// Whether a trial point may be taken at all (a flattening admits no face turned over);
    /// the energy of a trial that is not admitted is not evaluated.
    fn admissible(&self, x: &Self::Point) -> bool;

    /// The gradient over the free unknowns at `x` into `out.gradient`; by default the full
    /// [`Self::derivatives`].
    fn gradient(&self, x: &Self::Point, out: &mut Derivatives) {
        self.derivatives(x, out);
    }

    /// Gradient and exact Hessian at `x` into `out.gradient` and `out.exact`. An energy
    /// whose projected Hessian comes out of the same pass fills `out.projected` too.
    fn derivatives(&self, x: &Self::Point, out: &mut Derivatives);

    /// The projected (positive semi-definite) Hessian at `x` into `out.projected`, called
    /// after [`Self::derivatives`] at the same `x`: nothing to do for an energy whose
    /// derivatives filled it.
    fn projected_hessian(&self, x: &Self::Point, out: &mut Derivatives);

    /// Writes `x` + `t`·`direction` (over the free unknowns) into `trial`. `trial` holds an
    /// earlier iterate: the unknowns that are not free are the same in every iterate.
    fn step(&self, x: &Self::Point, direction: &[f64], t: f64, trial: &mut Self::Point);
}

/// Gradient (over the free unknowns) and Hessians (lower-triangle values of the pattern) at
/// one point.
#[derive(Debug, Clone)]
pub struct Derivatives {
    /// ∂E/∂x over the free unknowns.
    pub gradient: Vec<f64>,
    /// Exact Hessian.
    pub exact: Vec<f64>,
    /// Sum of the element Hessians' positive semi-definite parts.
    pub projected: Vec<f64>,
}

impl Derivatives {
    /// Zeros of `pattern`'s sizes.
    pub fn zeros(pattern: &SymmetricPattern) -> Self {
        Derivatives {
            gradient: vec![0.0; pattern.dimension()],
            exact: pattern.zero_values(),
            projected: pattern.zero_values(),
        }
    }
}

/// The Newton matrix handed to the factorization (its lower-triangle values, diagonal shift
/// included) and its factorization, buffers reused from one iteration and one run to the
/// next.
#[derive(Debug)]
pub struct NewtonMatrix {
    factor: SymmetricFactor,
    values: Vec<f64>,
    shift: f64,
}

impl NewtonMatrix {
    /// Buffers for matrices of `pattern`, factorized with `factor` (analysed for `pattern`).
    pub fn new(factor: SymmetricFactor, pattern: &SymmetricPattern) -> Self {
        NewtonMatrix {
            factor,
            values: pattern.zero_values(),
            shift: 0.0,
        }
    }

    /// Loads `values` plus `shift` on the diagonal as the matrix the next factorization reads.
    pub fn load(&mut self, pattern: &SymmetricPattern, values: &[f64], shift: f64) {
        self.shift = shift;
        self.values.copy_from_slice(values);
        pattern.shift_diagonal(&mut self.values, shift);
    }

    /// Loads `values` plus `shift` on the diagonal and factorizes it as LLᵀ; false when it
    /// is not positive definite.
    pub fn factorize(
        &mut self,
        pattern: &SymmetricPattern,
        values: &[f64],
        shift: f64,
        par: Par,
    ) -> bool {
        self.load(pattern, values, shift);
        self.factor.llt(&self.values, par).is_ok()
    }

    /// Factorizes the loaded matrix as LDLᵀ without pivoting (faer's default dynamic
    /// regularization); false when a pivot vanishes.
    pub fn factorize_ldlt(&mut self, par: Par) -> bool {
        self.factor
            .ldlt(&self.values, Default::default(), par)
            .is_ok()
    }

    /// The loaded matrix's lower-triangle values, shift included.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The diagonal shift included in [`Self::values`].
    pub fn shift(&self) -> f64 {
        self.shift
    }

    /// The factorization of the loaded matrix (valid after a successful factorization).
    pub fn factor(&mut self) -> &mut SymmetricFactor {
        &mut self.factor
    }
}

/// When [`newton_minimize`] has converged.
#[derive(Debug, Clone, Copy)]
pub enum Tolerance {
    /// The decrement is below this.
    Absolute(f64),
    /// The decrement is below this times |energy|: for energies whose scale depends on the
    /// problem's weights.
    RelativeToEnergy(f64),
}

impl Tolerance {
    /// The tolerance and the scale it multiplies at `energy`.
    fn parts(self, energy: f64) -> (f64, f64) {
        match self {
            Tolerance::Absolute(tolerance) => (tolerance, 1.0),
            Tolerance::RelativeToEnergy(tolerance) => {
                (tolerance, energy.abs().max(f64::MIN_POSITIVE))
            }
        }
    }
}

/// How [`newton_minimize`] makes its Newton matrix definite.
#[derive(Debug, Clone, Copy)]
pub enum Regularization {
    /// Exact Hessian plus `shift` on the diagonal; else the exact Hessian with the smallest
    /// shift τ = 10ᵏ·τ_last/10 (at least 1e-9 and at most 1e-4 of the largest diagonal
    /// entry) that makes it definite; else 0.9·H + 0.1·H_psd; else H_psd, its shift raised
    /// until it factorizes. Each iteration starts from the exact Hessian.
    Ladder {
        /// Diagonal shift added to every matrix.
        shift: f64,
    },
    /// (1 − β)·H + β·H_psd plus a shift relative to the mean diagonal, β adapted across
    /// iterations: raised when the matrix does not factorize or the step had to be cut (at
    /// the first iteration straight to 1), lowered after full steps; at β = 1 the shift is
    /// raised instead. Once the exact Hessian's step had to be cut, β keeps a floor, where
    /// convergence is linear: there [`NewtonSettings::reuse_factor`] takes chord steps.
    Blend,
}

/// A caller's test of nearly converged points: [`newton_minimize`] stops (`gave_up`) after
/// a full step from a decrement below `below_decrement` when `refuse` says so of the new
/// point.
pub struct RefusalTest<'a, P> {
    /// Decrement below which full steps are offered to the test.
    pub below_decrement: f64,
    /// True when the caller will discard the point.
    pub refuse: &'a dyn Fn(&P) -> bool,
}

/// Settings of a [`newton_minimize`] run.
pub struct NewtonSettings<'a, P> {
    /// Convergence test on the Newton decrement −gᵀd/2.
    pub tolerance: Tolerance,
    /// Iteration cap.
    pub max_iterations: usize,
    /// How the Newton matrix is made definite.
    pub regularization: Regularization,
    /// Parallelism of the factorizations and solves.
    pub par: Par,
    /// Most halvings of the step length in one line search (from length 1).
    pub max_halvings: usize,
    /// After a full step, keep the last factor: near the tolerance it tests convergence at
    /// the new point first (saving the factorization that would only confirm it), and where
    /// the regularization says convergence is linear anyway it gives the next step too (a
    /// chord step: gradient only) for as long as those steps are taken in full.
    pub reuse_factor: bool,
    /// Stop (stalled) after this many consecutive freshly factorized steps that each
    /// decrease the energy by at most 1e-9 of it.
    pub stall_after: Option<usize>,
    /// Stop (unconverged) when the run is snapping to another branch rather than settling
    /// near its start: the decrement, once below 1e-3, grows tenfold, or a second iteration
    /// could not use the exact Hessian.
    pub stop_when_snapping: bool,
    /// Wall-time bound (s): the run stops at the first iteration that starts after it.
    pub time_limit_s: f64,
    /// The caller's refusal of nearly converged points, if any.
    pub refusal: Option<RefusalTest<'a, P>>,
}

/// Why [`newton_minimize`] failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NewtonError {
    /// The Newton decrement is not finite (the derivatives or the factor overflowed).
    #[error("Newton direction is not finite")]
    NotFinite,
    /// Not even the most regularized Newton matrix could be factorized.
    #[error("the Newton matrix cannot be factorized")]
    Unfactorizable,
}

/// Wall time of a [`newton_minimize`] run by kind of work (s).
#[derive(Debug, Clone, Copy, Default)]
pub struct NewtonTimings {
    /// Gradients and Hessians.
    pub derivatives: f64,
    /// Numeric factorizations and solves.
    pub factorization: f64,
    /// Line searches.
    pub line_search: f64,
}

/// One accepted step of a [`newton_minimize`] run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonStep {
    /// Newton decrement at the step's start.
    pub decrement: f64,
    /// Accepted step length.
    pub length: f64,
    /// The Newton matrix was the exact Hessian (shifted or not).
    pub exact: bool,
}

/// What a [`newton_minimize`] run did.
#[derive(Debug, Clone)]
pub struct NewtonRun<P> {
    /// The last accepted point.
    pub point: P,
    /// Energy at `point`.
    pub energy: f64,
    /// Iterations that tried a step.
    pub iterations: usize,
    /// Last Newton decrement.
    pub decrement: f64,
    /// The decrement fell below the tolerance.
    pub converged: bool,
    /// The energy stopped decreasing: no admissible step decreases it enough, or
    /// [`NewtonSettings::stall_after`] steps barely did.
    pub stalled: bool,
    /// The caller's [`RefusalTest`] refused `point`.
    pub gave_up: bool,
    /// The last factorization was of the exact Hessian (with only the base shift) at
    /// `point`.
    pub exact_at_point: bool,
    /// Iterations whose matrix was not the exact Hessian.
    pub projected_iterations: usize,
    /// Iterations whose matrix was the exact Hessian with a larger shift.
    pub shifted_iterations: usize,
    /// Where the time went.
    pub timings: NewtonTimings,
    /// The accepted steps in order.
    pub history: Vec<NewtonStep>,
}

/// The start of a [`newton_minimize`] run.
pub struct NewtonStart<P> {
    /// Starting point.
    pub point: P,
    /// Energy at `point` (finite).
    pub energy: f64,
    /// When the caller's solve started: [`NewtonSettings::time_limit_s`] counts from there.
    pub started: Instant,
}

/// The problem of a [`newton_minimize`] run: the energy, its Hessians' pattern, and the
/// Newton matrix buffers (left holding the last factorization).
pub struct NewtonProblem<'a, E> {
    /// The energy.
    pub energy: &'a E,
    /// Pattern of the Hessians over the free unknowns.
    pub pattern: &'a SymmetricPattern,
    /// Newton matrix and factorization buffers of `pattern`.
    pub matrix: &'a mut NewtonMatrix,
}

/// Minimizes `problem`'s energy from `start` by projected Newton (see the module doc).
/// Non-convergence within the settings' bounds is reported in the result, not as an error.
pub fn newton_minimize<E: NewtonEnergy>(
    problem: NewtonProblem<'_, E>,
    start: NewtonStart<E::Point>,
    settings: &NewtonSettings<'_, E::Point>,
) -> Result<NewtonRun<E::Point>, NewtonError> {
    let started = start.started;
    Driver::new(problem, start, settings).run(started)
}

/// How the Newton matrix of one iteration came out.
#[derive(Clone, Copy)]
struct Outcome {
    /// The exact Hessian with only the base shift.
    exact: bool,
    /// The exact Hessian with a larger shift.
    shifted: bool,
    /// A factorization failed on the way.
    failed: bool,
}

/// A direction the driver will search along.
struct Direction {
    /// gᵀd.
    slope: f64,
    /// From a factorization at this iteration's point (not a chord step).
    fresh: bool,
    outcome: Outcome,
}

/// The state of one [`newton_minimize`] run.
struct Driver<'a, 's, E: NewtonEnergy> {
    energy_fn: &'a E,
    pattern: &'a SymmetricPattern,
    matrix: &'a mut NewtonMatrix,
    settings: &'s NewtonSettings<'s, E::Point>,
    strategy: Strategy,
    derivatives: Derivatives,
    direction: Vec<f64>,
    trial: E::Point,
    run: NewtonRun<E::Point>,
    /// The last factor may serve the current point ([`NewtonSettings::reuse_factor`]).
    stale_usable: bool,
    /// Outcome of the last factorization.
    last_outcome: Outcome,
    smallest_decrement: f64,
    previous_energy: f64,
    stagnant_steps: usize,
}

impl<'a, 's, E: NewtonEnergy> Driver<'a, 's, E> {
    fn new(
        problem: NewtonProblem<'a, E>,
        start: NewtonStart<E::Point>,
        settings: &'s NewtonSettings<'s, E::Point>,
    ) -> Self {
        let strategy = match settings.regularization {
            Regularization::Ladder { shift } => Strategy::Ladder(Ladder {
                shift,
                last_shift: 0.0,
            }),
            Regularization::Blend => Strategy::Blend(Blend::exact()),
        };
        let dimension = problem.pattern.dimension();
        Driver {
            energy_fn: problem.energy,
            pattern: problem.pattern,
            matrix: problem.matrix,
            settings,
            strategy,
            derivatives: Derivatives::zeros(problem.pattern),
            direction: vec![0.0; dimension],
            trial: start.point.clone(),
            run: NewtonRun {
                point: start.point,
                energy: start.energy,
                iterations: 0,
                decrement: f64::INFINITY,
                converged: false,
                stalled: false,
                gave_up: false,
                exact_at_point: false,
                projected_iterations: 0,
                shifted_iterations: 0,
                timings: NewtonTimings::default(),
                history: Vec::new(),
            },
            stale_usable: false,
            last_outcome: Outcome {
                exact: false,
                shifted: false,
                failed: false,
            },
            smallest_decrement: f64::INFINITY,
            previous_energy: start.energy,
            stagnant_steps: 0,
        }
    }

    fn run(mut self, started: Instant) -> Result<NewtonRun<E::Point>, NewtonError> {
        while self.run.iterations < self.settings.max_iterations {
            if started.elapsed().as_secs_f64() > self.settings.time_limit_s {
                break;
            }
            let Some(direction) = self.direction()? else {
                self.run.converged = true;
                break;
            };
            if self.snapping() {
                break;
            }
            self.run.iterations += 1;
            let clock = Instant::now();
            let accepted = self.line_search(direction.slope);
            self.run.timings.line_search += clock.elapsed().as_secs_f64();
            self.stale_usable = self.settings.reuse_factor && accepted.is_some_and(|a| a.0 == 1.0);
            let stop = match accepted {
                Some((length, energy)) => self.accept(length, energy, &direction),
                // No step taken: along a fresh direction the regularization moves on (the
                // run has stalled when it cannot); after a chord step the next iteration
                // refactorizes, the regularization left as it was (it was not what failed).
                None => direction.fresh && !self.strategy.after_rejected_step(),
            };
            if stop {
                self.run.stalled |= !self.run.gave_up;
                break;
            }
        }
        Ok(self.run)
    }

    /// The direction at the current point into `self.direction`, or None when the point
    /// has converged. With a usable stale factor, near the tolerance or where chord steps
    /// are allowed, the gradient alone is tried with it first.
    fn direction(&mut self) -> Result<Option<Direction>, NewtonError> {
        let (tolerance, scale) = self.settings.tolerance.parts(self.run.energy);
        if self.stale_usable {
            let chord = self.strategy.chord_steps();
            let near_tolerance = self.run.decrement < 1e3 * tolerance * scale;
            if chord || near_tolerance {
                let clock = Instant::now();
                self.energy_fn
                    .gradient(&self.run.point, &mut self.derivatives);
                self.run.timings.derivatives += clock.elapsed().as_secs_f64();
                let slope = self.solve()?;
                let decrement = -0.5 * slope;
                if decrement < tolerance * scale || chord {
                    self.run.decrement = decrement;
                    return Ok((decrement >= tolerance * scale).then_some(Direction {
                        slope,
                        fresh: false,
                        outcome: self.last_outcome,
                    }));
                }
            }
        }
        let clock = Instant::now();
        self.energy_fn
            .derivatives(&self.run.point, &mut self.derivatives);
        self.run.timings.derivatives += clock.elapsed().as_secs_f64();
        let outcome = self.factorize()?;
        let slope = self.solve()?;
        self.run.decrement = -0.5 * slope;
        if self.run.decrement < tolerance * scale {
            return Ok(None);
        }
        Ok(Some(Direction {
            slope,
            fresh: true,
            outcome,
        }))
    }

    /// Makes and factorizes this iteration's Newton matrix with the run's strategy.
    fn factorize(&mut self) -> Result<Outcome, NewtonError> {
        let first = self.run.iterations == 0;
        let work = MatrixWork {
            energy: self.energy_fn,
            x: &self.run.point,
            derivatives: &mut self.derivatives,
            pattern: self.pattern,
            matrix: &mut *self.matrix,
            par: self.settings.par,
            timings: &mut self.run.timings,
        };
        let outcome = match &mut self.strategy {
            Strategy::Ladder(ladder) => ladder.factorize(work)?,
            Strategy::Blend(blend) => blend.factorize(work, first)?,
        };
        self.run.exact_at_point = outcome.exact;
        self.run.shifted_iterations += usize::from(outcome.shifted);
        self.run.projected_iterations += usize::from(!outcome.exact && !outcome.shifted);
        self.last_outcome = outcome;
        Ok(outcome)
    }

    /// Solves M·d = −g with the last factor into `self.direction`; returns gᵀd.
    fn solve(&mut self) -> Result<f64, NewtonError> {
        let clock = Instant::now();
        let gradient = &self.derivatives.gradient;
        for (d, g) in self.direction.iter_mut().zip(gradient) {
            *d = -g;
        }
        let par = self.settings.par;
        self.matrix
            .factor
            .solve_slice_in_place(&mut self.direction, par);
        let slope: f64 = gradient
            .iter()
            .zip(&self.direction)
            .map(|(g, d)| g * d)
            .sum();
        self.run.timings.factorization += clock.elapsed().as_secs_f64();
        if (-0.5 * slope).is_finite() {
            Ok(slope)
        } else {
            Err(NewtonError::NotFinite)
        }
    }

    /// [`NewtonSettings::stop_when_snapping`]'s test, after this iteration's direction.
    fn snapping(&mut self) -> bool {
        self.smallest_decrement = self.smallest_decrement.min(self.run.decrement);
        let smallest = self.smallest_decrement;
        self.settings.stop_when_snapping
            && ((smallest < 1e-3 && self.run.decrement > 10.0 * smallest)
                || self.run.projected_iterations >= 2)
    }

    /// Backtracking (Armijo) from the current point along `self.direction`, whose slope is
    /// `slope` < 0: the first admitted trial with sufficient decrease, halving the length
    /// from 1. Leaves it in `self.trial` and returns its (length, energy); None when none
    /// passes.
    fn line_search(&mut self, slope: f64) -> Option<(f64, f64)> {
        let mut t = 1.0;
        for _ in 0..self.settings.max_halvings {
            let x = &self.run.point;
            self.energy_fn.step(x, &self.direction, t, &mut self.trial);
            if self.energy_fn.admissible(&self.trial) {
                let e = self.energy_fn.energy(&self.trial);
                if e.is_finite() && e <= self.run.energy + 1e-4 * t * slope {
                    return Some((t, e));
                }
            }
            t *= 0.5;
        }
        None
    }

    /// Takes the trial accepted at `length` with energy `energy`; true when the run stops
    /// there (refused, or stalled).
    fn accept(&mut self, length: f64, energy: f64, direction: &Direction) -> bool {
        self.run.energy = energy;
        let outcome = direction.outcome;
        self.run.history.push(NewtonStep {
            decrement: self.run.decrement,
            length,
            exact: outcome.exact || outcome.shifted,
        });
        std::mem::swap(&mut self.run.point, &mut self.trial);
        self.run.exact_at_point = false;
        if let Some(refusal) = &self.settings.refusal {
            if length == 1.0
                && self.run.decrement < refusal.below_decrement
                && (refusal.refuse)(&self.run.point)
            {
                self.run.gave_up = true;
                return true;
            }
        }
        if !direction.fresh {
            return false;
        }
        if let Some(limit) = self.settings.stall_after {
            if self.previous_energy - energy <= 1e-9 * self.previous_energy.abs() {
                self.stagnant_steps += 1;
                if self.stagnant_steps >= limit {
                    return true;
                }
            } else {
                self.stagnant_steps = 0;
            }
            self.previous_energy = energy;
        }
        self.strategy.after_step(length, outcome.failed);
        false
    }
}

/// What a strategy needs to make one iteration's Newton matrix.
struct MatrixWork<'w, E: NewtonEnergy> {
    energy: &'w E,
    x: &'w E::Point,
    derivatives: &'w mut Derivatives,
    pattern: &'w SymmetricPattern,
    matrix: &'w mut NewtonMatrix,
    par: Par,
    timings: &'w mut NewtonTimings,
}

impl<E: NewtonEnergy> MatrixWork<'_, E> {
    /// The projected Hessian at the point, timed as the derivative work it is.
    fn project(&mut self) {
        let clock = Instant::now();
        self.energy.projected_hessian(self.x, self.derivatives);
        self.timings.derivatives += clock.elapsed().as_secs_f64();
    }
}

/// The state of a run's [`Regularization`].
enum Strategy {
    Ladder(Ladder),
    Blend(Blend),
}

impl Strategy {
    /// Whether the next step may reuse the last factor as a chord step.
    fn chord_steps(&self) -> bool {
        match self {
            Strategy::Ladder(_) => false,
            Strategy::Blend(blend) => blend.floor > 0.0 && blend.beta <= blend.floor,
        }
    }

    /// After a freshly factorized step of length `length` was accepted; `failed`: a
    /// factorization failed in that iteration.
    fn after_step(&mut self, length: f64, failed: bool) {
        if let Strategy::Blend(blend) = self {
            blend.after_step(length, failed);
        }
    }

    /// After no step along a fresh direction was accepted: false when there is nothing left
    /// to regularize (the run has stalled).
    fn after_rejected_step(&mut self) -> bool {
        match self {
            Strategy::Ladder(_) => false,
            Strategy::Blend(blend) => blend.after_rejected_step(),
        }
    }
}

/// State of [`Regularization::Ladder`].
struct Ladder {
    shift: f64,
    /// Last shift that made the exact Hessian definite: the next try starts just below it.
    last_shift: f64,
}

impl Ladder {
    fn factorize<E: NewtonEnergy>(
        &mut self,
        mut work: MatrixWork<'_, E>,
    ) -> Result<Outcome, NewtonError> {
        let (pattern, par) = (work.pattern, work.par);
        let shift = self.shift;
        let clock = Instant::now();
        let matrix = &mut *work.matrix;
        let exact = matrix.factorize(pattern, &work.derivatives.exact, shift, par);
        let mut shifted = false;
        if !exact {
            let from = self.last_shift / 10.0;
            let hessian = &work.derivatives.exact;
            if let Some(tau) = factorize_shifted(pattern, matrix, hessian, from, par) {
                self.last_shift = tau;
                shifted = true;
            }
        }
        work.timings.factorization += clock.elapsed().as_secs_f64();
        if exact || shifted {
            return Ok(Outcome {
                exact,
                shifted,
                failed: !exact,
            });
        }
        work.project();
        let clock = Instant::now();
        let derivatives = &*work.derivatives;
        let matrix = &mut *work.matrix;
        let blended: Vec<f64> = derivatives
            .exact
            .iter()
            .zip(&derivatives.projected)
            .map(|(h, p)| 0.9 * h + 0.1 * p)
            .collect();
        if !matrix.factorize(pattern, &blended, shift, par) {
            factorize_projected(pattern, matrix, &derivatives.projected, shift, par)?;
        }
        work.timings.factorization += clock.elapsed().as_secs_f64();
        Ok(Outcome {
            exact: false,
            shifted: false,
            failed: true,
        })
    }
}

/// Factorizes the exact Hessian `values` plus the smallest shift τ = 10ᵏ·`from` (at least
/// 1e-9 of the largest diagonal entry, at most 1e-4 of it) that makes it positive definite;
/// the shift used, or `None` when even the largest fails (then the mode is not merely soft
/// and the projected Hessians take over).
fn factorize_shifted(
    pattern: &SymmetricPattern,
    matrix: &mut NewtonMatrix,
    values: &[f64],
    from: f64,
    par: Par,
) -> Option<f64> {
    let scale = pattern.largest_diagonal(values);
    let mut tau = from.max(1e-9 * scale);
    while tau <= 1e-4 * scale {
        if matrix.factorize(pattern, values, tau, par) {
            return Some(tau);
        }
        tau *= 10.0;
    }
    None
}

/// Factorizes the projected Hessian, raising the shift when it is only semi-definite.
fn factorize_projected(
    pattern: &SymmetricPattern,
    matrix: &mut NewtonMatrix,
    psd: &[f64],
    shift: f64,
    par: Par,
) -> Result<(), NewtonError> {
    let scale = pattern.largest_diagonal(psd).max(f64::MIN_POSITIVE);
    let mut s = shift;
    for _ in 0..12 {
        if matrix.factorize(pattern, psd, s, par) {
            return Ok(());
        }
        s = (s * 10.0).max(1e-12 * scale);
    }
    Err(NewtonError::Unfactorizable)
}

/// State of [`Regularization::Blend`]: the Newton matrix is (1 − β)·exact + β·projected.
struct Blend {
    beta: f64,
    /// Smallest β once the exact Hessian has been found untrustworthy (0 until then).
    floor: f64,
    /// Shift at β = 1, relative to the mean diagonal.
    shift_scale: f64,
}

/// Smallest nonzero projected fraction of the blend (the floor β stays at once the exact
/// Hessian gave a step that had to be cut).
const MIN_BLEND: f64 = 0.01;

/// Next projected fraction of the blend after a failure: 0 → 1 % → ×4 → 1.
fn raise_blend(beta: f64) -> f64 {
    if beta <= 0.0 {
        MIN_BLEND
    } else {
        (beta * 4.0).min(1.0)
    }
}

impl Blend {
    /// The exact Hessian, no floor, the smallest shift.
    fn exact() -> Self {
        Blend {
            beta: 0.0,
            floor: 0.0,
            shift_scale: 1e-10,
        }
    }

    /// Factorizes the blend plus its shift, raising β (at the `first` iteration straight to
    /// 1) or the shift until it factorizes; an error when even the largest shift fails.
    fn factorize<E: NewtonEnergy>(
        &mut self,
        mut work: MatrixWork<'_, E>,
        first: bool,
    ) -> Result<Outcome, NewtonError> {
        work.project();
        let (pattern, derivatives, matrix) = (work.pattern, &*work.derivatives, &mut *work.matrix);
        let clock = Instant::now();
        let mut failed = false;
        loop {
            let values = &mut matrix.values;
            for ((m, e), p) in values
                .iter_mut()
                .zip(&derivatives.exact)
                .zip(&derivatives.projected)
            {
                *m = e + self.beta * (p - e);
            }
            let scale = pattern.mean_diagonal(values).abs().max(f64::MIN_POSITIVE);
            let relative = if self.beta >= 1.0 {
                self.shift_scale
            } else {
                1e-10
            };
            matrix.shift = relative * scale;
            pattern.shift_diagonal(values, matrix.shift);
            if matrix.factor.llt(&matrix.values, work.par).is_ok() {
                work.timings.factorization += clock.elapsed().as_secs_f64();
                return Ok(Outcome {
                    exact: self.beta == 0.0,
                    shifted: false,
                    failed,
                });
            }
            failed = true;
            self.raise(first)?;
        }
    }

    /// After a failed factorization: β up a rung (at the `first` iteration straight to 1),
    /// or at β = 1 the shift; an error when the shift is already at its largest.
    fn raise(&mut self, first: bool) -> Result<(), NewtonError> {
        if self.beta >= 1.0 {
            if self.shift_scale > 1.0 {
                return Err(NewtonError::Unfactorizable);
            }
            self.shift_scale *= 100.0;
        } else if first {
            // Nothing is known about this energy yet: rather than climbing the blend ladder
            // (a failed factorization per rung), take the projected matrix, which is where
            // the ladder ends on every mesh measured.
            self.beta = 1.0;
        } else {
            self.beta = raise_blend(self.beta);
        }
        Ok(())
    }

    /// After a step of length `step` was accepted: the shift relaxes; a full step brings the
    /// matrix closer to the exact Hessian, a much shortened one moves it away.
    fn after_step(&mut self, step: f64, factorization_failed: bool) {
        self.shift_scale = (self.shift_scale * 0.1).max(1e-10);
        if step == 1.0 && factorization_failed {
            // A smaller blend failed to factorize in this very iteration: retrying it right
            // away would most likely fail again (a wasted factorization).
        } else if step == 1.0 {
            self.beta = if self.beta <= MIN_BLEND {
                self.floor
            } else {
                self.beta / 4.0
            };
        } else if step < 0.25 {
            if self.beta <= 0.0 {
                // The exact Hessian factorized but its step had to be cut: it is not trusted
                // again.
                self.floor = MIN_BLEND;
            }
            self.beta = raise_blend(self.beta);
        }
    }

    /// After no step was accepted (the local model is poor: a face about to turn over, or
    /// round-off): towards the projected Hessian, then towards gradient descent by raising
    /// the shift. False when there is nothing left to raise.
    fn after_rejected_step(&mut self) -> bool {
        if self.beta < 1.0 {
            self.beta = raise_blend(self.beta);
            return true;
        }
        if self.shift_scale >= 1e2 {
            return false;
        }
        self.shift_scale = (self.shift_scale * 1e3).min(1e2);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::super::free::FreeDofs;
    use super::super::pattern::Storage;
    use super::*;

    /// E(x) = Σᵢ (xᵢ² − 1)² + ½ Σᵢ (xᵢ − xᵢ₊₁)² on a chain, x₀ held at 1: a double well per
    /// unknown whose exact Hessian is indefinite near 0, coupled by springs.
    struct Chain {
        free: FreeDofs,
        /// Elements: one per unknown (its well), then one per spring.
        len: usize,
    }

    impl Chain {
        fn new(len: usize) -> (Self, SymmetricPattern) {
            let free = FreeDofs::new(len, |u| u != 0);
            let mut elements: Vec<Vec<Option<usize>>> =
                (0..len).map(|u| free.of_element(&[u])).collect();
            elements.extend((1..len).map(|u| free.of_element(&[u - 1, u])));
            let pattern = SymmetricPattern::new(free.count(), &elements, Storage::Lower);
            (Chain { free, len }, pattern)
        }

        fn assemble(&self, x: &[f64], out: &mut Derivatives, pattern: &SymmetricPattern) {
            out.gradient.iter_mut().for_each(|g| *g = 0.0);
            out.exact.iter_mut().for_each(|v| *v = 0.0);
            out.projected.iter_mut().for_each(|v| *v = 0.0);
            for (u, &xu) in x.iter().enumerate() {
                let curvature = 12.0 * xu * xu - 4.0;
                pattern.add_element(&mut out.exact, u, &[curvature]);
                pattern.add_element(&mut out.projected, u, &[curvature.max(0.0)]);
                if let Some(r) = self.free.get(u) {
                    out.gradient[r] += 4.0 * xu * (xu * xu - 1.0);
                }
            }
            for u in 1..self.len {
                let spring = [1.0, -1.0, -1.0, 1.0];
                pattern.add_element(&mut out.exact, self.len + u - 1, &spring);
                pattern.add_element(&mut out.projected, self.len + u - 1, &spring);
                let d = x[u] - x[u - 1];
                for (v, sign) in [(u, 1.0), (u - 1, -1.0)] {
                    if let Some(r) = self.free.get(v) {
                        out.gradient[r] += sign * d;
                    }
                }
            }
        }
    }

    /// The chain with its pattern, as a [`NewtonEnergy`].
    struct ChainEnergy {
        chain: Chain,
        pattern: SymmetricPattern,
    }

    impl NewtonEnergy for ChainEnergy {
        type Point = Vec<f64>;

        fn energy(&self, x: &Vec<f64>) -> f64 {
            let wells: f64 = x.iter().map(|v| (v * v - 1.0).powi(2)).sum();
            let springs: f64 = x.windows(2).map(|w| 0.5 * (w[1] - w[0]).powi(2)).sum();
            wells + springs
        }

        fn admissible(&self, _: &Vec<f64>) -> bool {
            true
        }

        fn derivatives(&self, x: &Vec<f64>, out: &mut Derivatives) {
            self.chain.assemble(x, out, &self.pattern);
        }

        fn projected_hessian(&self, _: &Vec<f64>, _: &mut Derivatives) {}

        fn step(&self, x: &Vec<f64>, direction: &[f64], t: f64, trial: &mut Vec<f64>) {
            for (u, r) in self.chain.free.iter() {
                trial[u] = x[u] + t * direction[r];
            }
        }
    }

    fn settings(regularization: Regularization) -> NewtonSettings<'static, Vec<f64>> {
        NewtonSettings {
            tolerance: Tolerance::Absolute(1e-12),
            max_iterations: 100,
            regularization,
            par: Par::Seq,
            max_halvings: 50,
            reuse_factor: matches!(regularization, Regularization::Blend),
            stall_after: Some(3),
            stop_when_snapping: false,
            time_limit_s: f64::INFINITY,
            refusal: None,
        }
    }

    #[test]
    fn both_regularizations_reach_a_minimum_from_an_indefinite_start() {
        for regularization in [
            Regularization::Ladder { shift: 1e-10 },
            Regularization::Blend,
        ] {
            let (chain, pattern) = Chain::new(8);
            let factor = SymmetricFactor::new(&pattern, &Default::default()).unwrap();
            let mut matrix = NewtonMatrix::new(factor, &pattern);
            let energy = ChainEnergy { chain, pattern };
            let point: Vec<f64> = (0..8).map(|u| if u == 0 { 1.0 } else { 0.05 }).collect();
            let start = NewtonStart {
                energy: energy.energy(&point),
                point,
                started: Instant::now(),
            };
            let problem = NewtonProblem {
                energy: &energy,
                pattern: &energy.pattern,
                matrix: &mut matrix,
            };
            let run = newton_minimize(problem, start, &settings(regularization)).unwrap();
            assert!(run.converged, "{regularization:?}: {run:?}");
            assert_eq!(run.point[0], 1.0, "the fixed unknown stays");
            assert!(run.projected_iterations > 0, "the start is indefinite");
            // A minimum: the exact Hessian at the end is definite.
            let mut end = Derivatives::zeros(&energy.pattern);
            energy.derivatives(&run.point, &mut end);
            assert!(matrix.factorize(&energy.pattern, &end.exact, 0.0, Par::Seq));
            assert!(end.gradient.iter().all(|g| g.abs() < 1e-6));
        }
    }
}
