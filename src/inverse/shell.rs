//! The shell simulation as an [`EquilibriumModel`] of the θ2 optimizer, and the objective
//! built from the target as METHOD.md §4 defines it.

use super::{EquilibriumModel, Objective};
use crate::mesh::{operators, TriMesh};
use crate::numerics::SparseMatrix;
use crate::simulate::{Equilibrium, EquilibriumSolver, NewtonOptions, Refusal, ShellModel};
use crate::{Error, Result};
use nalgebra::Vector3;

/// Forward model: a [`ShellModel`] with a reusable Newton solver (its symbolic factorization
/// is shared by every equilibrium solve of the optimization).
pub struct ShellEquilibrium<'a> {
    model: &'a ShellModel,
    solver: EquilibriumSolver,
    options: NewtonOptions,
    /// Newton iterations over all equilibrium solves so far.
    pub newton_iterations: usize,
    /// Equilibrium solves so far.
    pub solves: usize,
    /// (x, θ) whose exact Hessian (+1e-10 on the diagonal) the solver holds factorized: the
    /// last solve ended on a stable equilibrium, where Newton's last factorization is the
    /// one the adjoint needs (saves a Hessian assembly and a Cholesky per Gauss-Newton step).
    factorized_at: Option<(Vec<f64>, Vec<f64>)>,
}

/// The diagonal shift of the adjoint's Hessian factorization.
const ADJOINT_SHIFT: f64 = 1e-10;

impl<'a> ShellEquilibrium<'a> {
    /// Prepares the solver for `model`.
    pub fn new(model: &'a ShellModel, options: NewtonOptions) -> Result<Self> {
        Ok(ShellEquilibrium {
            model,
            solver: EquilibriumSolver::new(model)?,
            options,
            newton_iterations: 0,
            solves: 0,
            factorized_at: None,
        })
    }
}

/// Flattens per-vertex points into coordinates x0 y0 z0 x1 …
pub fn to_coordinates(points: &[Vector3<f64>]) -> Vec<f64> {
    points.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

/// Groups coordinates back into per-vertex points.
pub fn to_points(x: &[f64]) -> Vec<Vector3<f64>> {
    x.chunks_exact(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect()
}

impl ShellEquilibrium<'_> {
    /// Whether the solver holds the factorized exact Hessian at (x, θ).
    fn factorized_at(&self, x: &[f64], theta: &[f64]) -> bool {
        matches!(&self.factorized_at, Some((fx, ft)) if fx == x && ft == theta)
    }

    /// Solves for the equilibrium of `theta` from `x_start` with `options`; an error when it
    /// does not converge.
    fn converged(
        &mut self,
        theta: &[f64],
        x_start: &[f64],
        options: &NewtonOptions,
        refuse: Option<&Refusal<'_>>,
    ) -> Result<Equilibrium> {
        // Any solve overwrites the solver's factorization.
        self.factorized_at = None;
        let eq =
            self.solver
                .solve_unless(self.model, theta, &to_points(x_start), options, refuse)?;
        self.newton_iterations += eq.iterations;
        self.solves += 1;
        self.factorized_at = (eq.stable && options.regularization == ADJOINT_SHIFT)
            .then(|| (to_coordinates(&eq.positions), theta.to_vec()));
        if eq.gave_up {
            return Err(Error::computation(
                "inverse design",
                "a trial equilibrium was refused before its last iteration",
            ));
        }
        if !eq.converged {
            return Err(Error::computation(
                "inverse design",
                format!(
                    "an equilibrium solve did not converge (decrement {:.2e})",
                    eq.decrement
                ),
            ));
        }
        Ok(eq)
    }
}

impl EquilibriumModel for ShellEquilibrium<'_> {
    fn position_count(&self) -> usize {
        3 * self.model.vertex_count()
    }

    fn parameter_count(&self) -> usize {
        self.model.vertex_count()
    }

    fn fixed_coordinates(&self) -> Vec<usize> {
        let mut fixed: Vec<usize> = self
            .model
            .fixed_vertices()
            .iter()
            .flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2])
            .collect();
        fixed.sort_unstable();
        fixed
    }

    fn equilibrium(&mut self, theta: &[f64], x_start: &[f64]) -> Result<Vec<f64>> {
        let options = self.options.clone();
        Ok(to_coordinates(
            &self.converged(theta, x_start, &options, None)?.positions,
        ))
    }

    fn trial_equilibrium(
        &mut self,
        theta: &[f64],
        x_start: &[f64],
        max_iterations: usize,
        refuse: &dyn Fn(&[f64]) -> bool,
    ) -> Result<Vec<f64>> {
        let options = NewtonOptions {
            max_iterations: self.options.max_iterations.min(max_iterations),
            stop_when_snapping: true,
            ..self.options.clone()
        };
        let refuse_points = |points: &[Vector3<f64>]| refuse(&to_coordinates(points));
        let eq = self.converged(theta, x_start, &options, Some(&refuse_points))?;
        // Warm-started near the last equilibrium, a trial can converge onto the unstable
        // continuation of its branch past a fold (measured on the hat: from step 4 on, every
        // accepted trial needed a shifted Hessian at its solution). No plate stays there, and
        // the solve from the target lands elsewhere: the trial is refused.
        if !eq.stable {
            return Err(Error::computation(
                "inverse design",
                "a trial equilibrium is unstable (a saddle of the energy)",
            ));
        }
        Ok(to_coordinates(&eq.positions))
    }

    fn second_derivatives(&self, x: &[f64], theta: &[f64]) -> Result<(SparseMatrix, SparseMatrix)> {
        let points = to_points(x);
        Ok((
            self.model.hessian_xx(&points, theta)?,
            self.model.hessian_x_theta2(&points, theta)?,
        ))
    }

    fn free_second_derivatives(
        &mut self,
        x: &[f64],
        theta: &[f64],
    ) -> Result<(SparseMatrix, SparseMatrix)> {
        let points = to_points(x);
        self.model.check_sizes(&points, theta)?;
        // At an equilibrium the last solve ended on, the solver's last factorization read
        // the exact Hessian there: no need to assemble it again.
        let hxx = if self.factorized_at(x, theta) {
            self.solver.last_factorized_hessian()
        } else {
            self.solver.free_hessian_at(self.model, &points, theta)
        };
        Ok((
            hxx,
            self.solver
                .free_mixed_hessian_at(self.model, &points, theta),
        ))
    }

    fn factorize_hessian(&mut self, x: &[f64], theta: &[f64]) -> bool {
        if self.factorized_at(x, theta) {
            return true;
        }
        let factorized =
            self.solver
                .factorize_hessian_at(self.model, &to_points(x), theta, ADJOINT_SHIFT);
        self.factorized_at = factorized.then(|| (x.to_vec(), theta.to_vec()));
        factorized
    }

    fn is_stable(&mut self, x: &[f64], theta: &[f64]) -> bool {
        // The Cholesky factorization with the solves' own 1e-10 shift succeeds exactly when
        // the equilibrium is stable (as `Equilibrium::stable` tells after a solve).
        self.factorize_hessian(x, theta)
    }

    fn factorize_hessian_indefinite(&mut self, x: &[f64], theta: &[f64]) -> bool {
        self.factorized_at = None;
        self.solver
            .factorize_hessian_indefinite_at(self.model, &to_points(x), theta, ADJOINT_SHIFT)
    }

    fn solve_hessian(&mut self, rhs: &[f64]) -> Vec<f64> {
        self.solver.solve_free(rhs)
    }

    fn projected_hessian(&self, x: &[f64], theta: &[f64]) -> Result<SparseMatrix> {
        self.model.hessian_xx_projected(&to_points(x), theta)
    }
}

/// The objective of METHOD.md §4 for `target` (same vertices as the plate): M = lumped
/// target vertex areas over the total area (per coordinate), Mθ = lumped vertex areas,
/// L = the target's cotangent Laplacian, |θ| limited to `theta_limit` (radians).
pub fn objective_for_target(
    target: &TriMesh,
    w_mass: f64,
    w_laplacian: f64,
    theta_limit: f64,
) -> Objective {
    let areas = operators::face_areas(&target.positions, &target.faces);
    let total: f64 = areas.iter().sum();
    let vertex_area =
        operators::lumped_mass_from_areas(target.vertex_count(), &target.faces, &areas);
    Objective {
        target: to_coordinates(&target.positions),
        position_mass: vertex_area.iter().flat_map(|a| [a / total; 3]).collect(),
        parameter_mass: vertex_area.clone(),
        laplacian: operators::cotangent_laplacian(&target.positions, &target.faces),
        w_mass,
        w_laplacian,
        theta_limit,
    }
}
