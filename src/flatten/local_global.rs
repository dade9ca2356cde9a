//! Local/global parameterization (Liu et al. 2008) with prescribed singular values
//! (METHOD.md §2, ARAP and anisotropic bullets). The local step replaces, per face and in
//! parallel, the Jacobian's singular values by the targets (closed-form 2×2 SVD through the
//! conformal invariants of [`super::geometry`]); the global step is one cotangent-Laplacian
//! solve for both plate coordinates, with the Laplacian factorized once at construction.

use faer::Mat;
use nalgebra::Vector2;
use rayon::prelude::*;

use super::geometry::{injective_step, invariants_to_jacobian, SurfaceFrames};
use crate::numerics::{
    parallelism_for, CholeskyVariant, FactorError, FactorParams, FreeDofs, Storage,
    SymmetricFactor, SymmetricPattern,
};
use faer::Par;

/// A local/global solver bound to one surface, its Laplacian factorized once.
#[derive(Debug)]
pub struct LocalGlobalSolver<'a> {
    frames: &'a SurfaceFrames,
    factor: SymmetricFactor,
    /// Parallelism of the factorization and its solves.
    par: Par,
    free: FreeDofs,
    pinned_vertex: usize,
    /// L[free, pinned] column: moves the pinned vertex's contribution to the right side.
    pinned_coupling: Vec<f64>,
    /// Anderson acceleration memory (0: off).
    anderson_memory: usize,
}

/// Why the cotangent Laplacian of a [`LocalGlobalSolver`] could not be factorized.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LaplacianError {
    /// The surface has no face to pin the translation at.
    #[error("the mesh has no faces")]
    NoFaces,
    /// The symbolic analysis of the Laplacian's pattern failed.
    #[error(transparent)]
    Analysis(FactorError),
    /// The Laplacian is singular: a vertex without faces, or a second component.
    #[error("{0} (is the mesh one connected piece?)")]
    Singular(FactorError),
}

/// What a local/global run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalGlobalReport {
    /// Local/global iterations performed.
    pub iterations: usize,
    /// Largest per-face change of a singular value in the last iteration.
    pub last_change: f64,
    /// True when `last_change` fell below the tolerance.
    pub converged: bool,
}

/// One iterate of [`LocalGlobalSolver::solve`] being advanced by a global step.
struct Iterate<'p> {
    /// The plate, moved in place.
    plate: &'p mut [Vector2<f64>],
    /// The global step's solution for the free vertices (free unknowns × 2).
    rhs: &'p Mat<f64>,
    /// Whether no face may turn over.
    injective: bool,
}

impl<'a> LocalGlobalSolver<'a> {
    /// Assembles and factorizes the cotangent Laplacian of `frames` over `vertex_count`
    /// vertices, with one vertex pinned to remove the translation.
    pub fn new(frames: &'a SurfaceFrames, vertex_count: usize) -> Result<Self, LaplacianError> {
        let pinned_vertex = frames.faces.first().ok_or(LaplacianError::NoFaces)?[0];
        let free = FreeDofs::new(vertex_count, |v| v != pinned_vertex);
        let elements: Vec<_> = frames.faces.iter().map(|f| free.of_element(f)).collect();
        let pattern = SymmetricPattern::new(free.count(), &elements, Storage::Lower);
        let mut values = pattern.zero_values();
        let mut pinned_coupling = vec![0.0; free.count()];
        for (f, face) in frames.faces.iter().enumerate() {
            let block = frames.laplacian_block(f);
            pattern.add_element(&mut values, f, &block);
            for i in 0..3 {
                for j in 0..3 {
                    if let (Some(r), true) = (free.get(face[i]), face[j] == pinned_vertex) {
                        pinned_coupling[r] += block[3 * i + j];
                    }
                }
            }
        }
        // A vertex without faces or a second component makes this singular: say so.
        let par = parallelism_for(free.count());
        let params = FactorParams {
            variant: CholeskyVariant::Simplicial,
            rhs_columns: 2,
            max_parallelism: par,
        };
        let mut factor =
            SymmetricFactor::new(&pattern, &params).map_err(LaplacianError::Analysis)?;
        factor.llt(&values, par).map_err(LaplacianError::Singular)?;
        Ok(LocalGlobalSolver {
            frames,
            factor,
            par,
            free,
            pinned_vertex,
            pinned_coupling,
            anderson_memory: 0,
        })
    }

    /// Sets the memory of the Anderson acceleration of [`Self::solve`] (0, the default:
    /// plain iterations). Local/global is a fixed-point iteration x ← G(x) that converges
    /// linearly; the accelerated iterate combines the last `memory` + 1 images G(x) with
    /// the weights that minimize the combined residual G(x) − x. It is kept only if the
    /// local/global energy Σ A_f ((σ_big − s_big)² + (σ_small − s_small)²) did not grow;
    /// otherwise the plain image is taken and the history restarts, so the energy decreases
    /// as without it.
    pub fn set_anderson_memory(&mut self, memory: usize) {
        self.anderson_memory = memory;
    }

    /// Runs local/global iterations on `plate` towards singular values (`target_big`,
    /// `target_small`) until no face's singular values change by more than `tolerance`
    /// between iterations, or `max_iterations` is reached.
    pub fn solve(
        &mut self,
        plate: &mut [Vector2<f64>],
        target_big: f64,
        target_small: f64,
        tolerance: f64,
        max_iterations: usize,
    ) -> LocalGlobalReport {
        let memory = self.anderson_memory;
        let frames = self.frames;
        let n_free = self.pinned_coupling.len();
        let half_sum = 0.5 * (target_big + target_small);
        let half_diff = 0.5 * (target_big - target_small);
        let mut previous: Option<Vec<(f64, f64)>> = None;
        let mut report = LocalGlobalReport {
            iterations: 0,
            last_change: f64::INFINITY,
            converged: false,
        };
        let mut rhs = Mat::<f64>::zeros(n_free, 2);
        let mut anderson = Anderson::new(memory, 2 * plate.len());
        // The plain image G(x) of the previous iterate and that iterate's energy, for the
        // safeguard.
        let mut plain_image: Vec<Vector2<f64>> = Vec::new();
        let mut accepted_energy = f64::INFINITY;
        let mut accelerated = false;
        // From a plate without turned-over faces every step keeps it so (Tutte's start is one).
        let injective = frames
            .faces
            .iter()
            .all(|f| super::geometry::signed_area_2d(plate, f) > 0.0);
        loop {
            let local = self.local_step(plate, half_sum, half_diff);
            if memory > 0 {
                let energy: f64 = local
                    .iter()
                    .zip(&frames.areas)
                    .map(|(((big, small), _), area)| {
                        area * ((big - target_big).powi(2) + (small - target_small).powi(2))
                    })
                    .sum();
                if accelerated && (energy > accepted_energy || energy.is_nan()) {
                    // The extrapolation overshot: fall back to the plain image.
                    plate.copy_from_slice(&plain_image);
                    anderson.reset();
                    accelerated = false;
                    continue;
                }
                accepted_energy = energy;
            }
            let current: Vec<(f64, f64)> = local.iter().map(|l| l.0).collect();
            if let Some(previous) = &previous {
                report.last_change = current
                    .iter()
                    .zip(previous)
                    .map(|(c, p)| (c.0 - p.0).abs().max((c.1 - p.1).abs()))
                    .fold(0.0, f64::max);
                if report.last_change < tolerance {
                    report.converged = true;
                    break;
                }
            }
            if report.iterations >= max_iterations {
                break;
            }
            previous = Some(current);
            self.global_step(plate, &local, &mut rhs);
            report.iterations += 1;
            accelerated = self.advance(
                Iterate {
                    plate: &mut *plate,
                    rhs: &rhs,
                    injective,
                },
                &mut anderson,
                &mut plain_image,
            );
        }
        report
    }

    /// Moves `it.plate` to the global step's solution in `it.rhs`, Anderson-extrapolated when
    /// the memory allows (`plain_image` receives the plain solution); returns whether the new
    /// iterate is an extrapolation. With `it.injective`, a step that would turn a face over
    /// falls back from the extrapolation to the plain solution, and then stops short of the
    /// first face that would degenerate ([`injective_step`]): the energy still decreases,
    /// since the global step's quadratic decreases all along the way to its minimum.
    fn advance(
        &self,
        it: Iterate<'_>,
        anderson: &mut Anderson,
        plain_image: &mut Vec<Vector2<f64>>,
    ) -> bool {
        let Iterate {
            plate,
            rhs,
            injective,
        } = it;
        let start = if injective {
            plate.to_vec()
        } else {
            Vec::new()
        };
        plain_image.clear();
        plain_image.extend(
            plate
                .iter()
                .enumerate()
                .map(|(v, p)| match self.free.get(v) {
                    Some(r) => Vector2::new(rhs[(r, 0)], rhs[(r, 1)]),
                    None => *p,
                }),
        );
        let mut accelerated = self.anderson_memory > 0 && anderson.extrapolate(plate, plain_image);
        if !accelerated {
            plate.copy_from_slice(plain_image);
        }
        if !injective {
            return accelerated;
        }
        let faces = &self.frames.faces;
        let mut t = injective_step(&start, plate, faces);
        if t < 1.0 && accelerated {
            plate.copy_from_slice(plain_image);
            anderson.reset();
            accelerated = false;
            t = injective_step(&start, plate, faces);
        }
        if t < 1.0 {
            for (p, s) in plate.iter_mut().zip(&start) {
                *p = s + (*p - s) * t;
            }
        }
        accelerated
    }

    /// Local step: per face, the nearest matrix with the singular values (`half_sum` ±
    /// `half_diff`), same singular vectors (and the orientation-preserving one when the face
    /// is flipped), with the face's current singular values (big, small), from one pass.
    fn local_step(
        &self,
        plate: &[Vector2<f64>],
        half_sum: f64,
        half_diff: f64,
    ) -> Vec<((f64, f64), [f64; 4])> {
        let frames = self.frames;
        (0..frames.face_count())
            .into_par_iter()
            .with_min_len(256)
            .map(|f| {
                let [e, h, ff, g] = frames.invariants(f, plate);
                let q = (e * e + h * h).sqrt();
                let r = (ff * ff + g * g).sqrt();
                let (ce, ch) = if q > 0.0 { (e / q, h / q) } else { (1.0, 0.0) };
                let (cf, cg) = if r > 0.0 { (ff / r, g / r) } else { (1.0, 0.0) };
                let target = invariants_to_jacobian([
                    half_sum * ce,
                    half_sum * ch,
                    half_diff * cf,
                    half_diff * cg,
                ]);
                ((q + r, q - r), target)
            })
            .collect()
    }

    /// Global step: solves L x = Σ_f A_f ∇φ_i · T_f row for the local step's targets, per
    /// coordinate, into `rhs` (free unknowns × 2).
    fn global_step(
        &mut self,
        plate: &[Vector2<f64>],
        local: &[((f64, f64), [f64; 4])],
        rhs: &mut Mat<f64>,
    ) {
        let frames = self.frames;
        let pinned = plate[self.pinned_vertex];
        for r in 0..self.pinned_coupling.len() {
            rhs[(r, 0)] = -self.pinned_coupling[r] * pinned.x;
            rhs[(r, 1)] = -self.pinned_coupling[r] * pinned.y;
        }
        for (f, face) in frames.faces.iter().enumerate() {
            let [a, b, c, d] = local[f].1;
            let area = frames.areas[f];
            for (k, &v) in face.iter().enumerate() {
                if let Some(r) = self.free.get(v) {
                    let g = frames.grads[f][k];
                    rhs[(r, 0)] += area * (a * g.x + b * g.y);
                    rhs[(r, 1)] += area * (c * g.x + d * g.y);
                }
            }
        }
        self.factor.solve_in_place(rhs.as_mut(), self.par);
    }
}

/// Anderson acceleration (type II) state for a fixed-point iteration x ← G(x) on plate
/// positions: differences of the last few residuals G(x) − x and images G(x).
#[derive(Debug)]
struct Anderson {
    memory: usize,
    /// Residual and image of the previous iterate.
    last: Option<(Vec<f64>, Vec<f64>)>,
    /// Differences (Δresidual, Δimage) of consecutive iterates, oldest first.
    history: std::collections::VecDeque<(Vec<f64>, Vec<f64>)>,
    residual: Vec<f64>,
    image: Vec<f64>,
}

impl Anderson {
    fn new(memory: usize, len: usize) -> Self {
        Anderson {
            memory,
            last: None,
            history: std::collections::VecDeque::with_capacity(memory + 1),
            residual: vec![0.0; len],
            image: vec![0.0; len],
        }
    }

    fn reset(&mut self) {
        self.last = None;
        self.history.clear();
    }

    /// Given the current iterate `plate` and its image, writes the next iterate into
    /// `plate`; returns true when it is an extrapolation (not the plain image).
    fn extrapolate(&mut self, plate: &mut [Vector2<f64>], image: &[Vector2<f64>]) -> bool {
        for (v, (x, g)) in plate.iter().zip(image).enumerate() {
            self.image[2 * v] = g.x;
            self.image[2 * v + 1] = g.y;
            self.residual[2 * v] = g.x - x.x;
            self.residual[2 * v + 1] = g.y - x.y;
        }
        if let Some((last_residual, last_image)) = self.last.take() {
            let mut delta_residual = last_residual;
            let mut delta_image = last_image;
            for (d, r) in delta_residual.iter_mut().zip(&self.residual) {
                *d = r - *d;
            }
            for (d, g) in delta_image.iter_mut().zip(&self.image) {
                *d = g - *d;
            }
            if self.history.len() == self.memory {
                self.history.pop_front();
            }
            self.history.push_back((delta_residual, delta_image));
        }
        self.last = Some((self.residual.clone(), self.image.clone()));
        plate.copy_from_slice(image);
        let m = self.history.len();
        if m == 0 {
            return false;
        }
        let differences: Vec<&[f64]> = self.history.iter().map(|(d, _)| d.as_slice()).collect();
        let Some(gamma) =
            crate::numerics::anderson_coefficients(&differences, &self.residual, None)
        else {
            return false;
        };
        for (j, (_, delta_image)) in self.history.iter().enumerate() {
            let weight = gamma[j];
            for (v, p) in plate.iter_mut().enumerate() {
                p.x -= weight * delta_image[2 * v];
                p.y -= weight * delta_image[2 * v + 1];
            }
        }
        true
    }
}
