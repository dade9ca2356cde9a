//! Smoothed parameterization (paper eq. 12, METHOD.md §2 "optional smoothing"): Newton's
//! method on
//! E(P) = Σ_f A_f/A · ((σ_big − 1/λ1)² + (σ_small − 1/λ2)²) + wD · Σ_e w_e sin²(α_f − α_g)
//! over the plate positions P, with exact gradients and Hessians derived by hand in the
//! conformal invariants `[E, H, F, G]` of each face's Jacobian (see [`super::geometry`]).
//!
//! In those coordinates σ_big = Q + R and σ_small = Q − R (Q = |(E, H)|, R = |(F, G)|), so
//! the distortion is 2(Q² + R²) − 2(s₁ + s₂)Q − 2(s₁ − s₂)R + const: a quadratic minus two
//! cones, whose Hessians project onto the PSD cone in closed form. The smoothness term is
//! (1 − cos Φ)/2 with Φ = 2α_f − 2α_g = β_f + γ_f − β_g − γ_g, β = atan2(H, E),
//! γ = atan2(G, F): doubled angles, so α and α + π are the same line everywhere.
//! The Newton matrix is (1 − β)·exact Hessian + β·(sum of per-element PSD parts), with β
//! adapted between iterations (and a growing diagonal shift once β = 1); steps are
//! backtracked until the energy decreases (Armijo) and no face turns over. Translation and
//! rotation are pinned (the loop is the shared driver [`crate::numerics::newton_minimize`]
//! with its [`Regularization::Blend`]). With wD = 0 the same code finishes the anisotropic
//! local/global (the distortion term is the energy local/global decreases).
//!
//! Cost per iteration, for speed: the sparsity pattern, symbolic Cholesky and factor buffers
//! are built once per run; the assembly is one pass that computes the exact and projected
//! matrices together, per face in its invariants (an edge term's coupling between its two
//! faces is rank one, the PSD parts of the angle Hessians are closed-form); the last factor
//! is reused to test convergence after a full step and, once β sits at its floor where
//! convergence is linear anyway, for chord steps that need only the gradient.

use nalgebra::{Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};
use rayon::prelude::*;

use super::geometry::{singular_values, SurfaceFrames};
use crate::numerics::{
    newton_minimize, parallelism_for, CholeskyVariant, Derivatives, FactorError, FactorParams,
    FreeDofs, NewtonEnergy, NewtonError, NewtonMatrix, NewtonProblem, NewtonSettings, NewtonStart,
    Regularization, Storage, SymmetricFactor, SymmetricPattern, Tolerance,
};
use std::time::Instant;

/// Maps a face's six plate coordinates (x0, y0, x1, y1, x2, y2) to `[E, H, F, G]`.
type InvariantMap = SMatrix<f64, 4, 6>;

/// Per-element value, gradient and Hessian in the element's local variables.
#[derive(Debug, Clone, PartialEq)]
pub struct ElementDerivatives<const N: usize> {
    /// Energy of the element.
    pub value: f64,
    /// Gradient.
    pub gradient: SVector<f64, N>,
    /// Hessian: exact, or its PSD part when projection was asked for.
    pub hessian: SMatrix<f64, N, N>,
}

/// The smoothed-parameterization energy of one surface.
#[derive(Debug, Clone)]
pub struct SmoothingEnergy<'a> {
    frames: &'a SurfaceFrames,
    maps: Vec<InvariantMap>,
    /// Weight A_f / A of each face's distortion.
    face_weights: Vec<f64>,
    /// Interior edges as (face f, face g, wD · w_e).
    edge_terms: Vec<(usize, usize, f64)>,
    /// Per face (CSR with `face_edge_offsets`), its edge terms and its sign in Φ.
    face_edge_terms: Vec<(usize, f64)>,
    face_edge_offsets: Vec<usize>,
    target_big: f64,
    target_small: f64,
}

/// What a Newton run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonReport {
    /// Newton iterations performed.
    pub iterations: usize,
    /// Energy at the start.
    pub initial_energy: f64,
    /// Energy at the end.
    pub final_energy: f64,
    /// Last Newton decrement −gᵀd / 2.
    pub decrement: f64,
    /// True when the decrement fell below the tolerance.
    pub converged: bool,
    /// True when Newton stopped because the energy no longer decreased (to round-off, or
    /// because every further step would turn a face over) before meeting the tolerance.
    pub stalled: bool,
}

/// Why [`SmoothingEnergy::minimize`] failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SmoothingError {
    /// The surface has no face to pin the plate's translation at.
    #[error("the mesh has no faces")]
    NoFaces,
    /// The symbolic analysis of the Newton matrix's pattern failed.
    #[error(transparent)]
    Factor(#[from] FactorError),
    /// The Newton run failed (a non-finite direction, or no factorizable Newton matrix).
    #[error(transparent)]
    Newton(#[from] NewtonError),
}

impl<'a> SmoothingEnergy<'a> {
    /// Sets up the energy. `edge_faces` and `dual_weights` are per mesh edge (boundary edges
    /// are skipped); `wd` is the smoothing weight wD; the targets are 1/λ1 and 1/λ2.
    pub fn new(
        frames: &'a SurfaceFrames,
        edge_faces: &[[Option<usize>; 2]],
        dual_weights: &[f64],
        wd: f64,
        target_big: f64,
        target_small: f64,
    ) -> Self {
        let total_area = frames.total_area();
        let maps = (0..frames.face_count())
            .map(|f| invariant_map(&frames.grads[f]))
            .collect();
        let face_weights = frames.areas.iter().map(|a| a / total_area).collect();
        let edge_terms = if wd > 0.0 {
            edge_faces
                .iter()
                .zip(dual_weights)
                .filter_map(|(ef, &w)| match ef {
                    [Some(f), Some(g)] if w > 0.0 => Some((*f, *g, wd * w)),
                    _ => None,
                })
                .collect()
        } else {
            Vec::new()
        };
        let mut per_face: Vec<Vec<(usize, f64)>> = vec![Vec::new(); frames.face_count()];
        for (e, &(f, g, _)) in edge_terms.iter().enumerate() {
            per_face[f].push((e, 1.0));
            per_face[g].push((e, -1.0));
        }
        let mut face_edge_offsets = vec![0];
        let mut face_edge_terms = Vec::new();
        for list in per_face {
            face_edge_terms.extend(list);
            face_edge_offsets.push(face_edge_terms.len());
        }
        SmoothingEnergy {
            frames,
            maps,
            face_weights,
            edge_terms,
            face_edge_terms,
            face_edge_offsets,
            target_big,
            target_small,
        }
    }

    fn face_variables(&self, f: usize, plate: &[Vector2<f64>]) -> SVector<f64, 6> {
        let [a, b, c] = self.frames.faces[f].map(|v| plate[v]);
        SVector::<f64, 6>::from([a.x, a.y, b.x, b.y, c.x, c.y])
    }

    fn invariants(&self, f: usize, plate: &[Vector2<f64>]) -> Vector4<f64> {
        self.maps[f] * self.face_variables(f, plate)
    }

    /// Distortion term of face `f` in its six plate coordinates (the reference the batched
    /// assembly is tested against).
    #[cfg(test)]
    pub fn face_element(
        &self,
        f: usize,
        plate: &[Vector2<f64>],
        project: bool,
    ) -> ElementDerivatives<6> {
        let inv = self.invariants(f, plate);
        let d = distortion_in_invariants(
            inv,
            self.face_weights[f],
            self.target_big,
            self.target_small,
            project,
        );
        let map = &self.maps[f];
        ElementDerivatives {
            value: d.value,
            gradient: map.transpose() * d.gradient,
            hessian: map.transpose() * d.hessian * map,
        }
    }

    /// Smoothness term of interior edge term `e` in the twelve coordinates of its two faces
    /// (face f's corners, then face g's; shared vertices appear twice).
    #[cfg(test)]
    pub fn edge_element(
        &self,
        e: usize,
        plate: &[Vector2<f64>],
        project: bool,
    ) -> ElementDerivatives<12> {
        let (f, g, weight) = self.edge_terms[e];
        let d = alignment_in_invariants(
            self.invariants(f, plate),
            self.invariants(g, plate),
            weight,
            project,
        );
        let mut map = SMatrix::<f64, 8, 12>::zeros();
        map.fixed_view_mut::<4, 6>(0, 0).copy_from(&self.maps[f]);
        map.fixed_view_mut::<4, 6>(4, 6).copy_from(&self.maps[g]);
        ElementDerivatives {
            value: d.value,
            gradient: map.transpose() * d.gradient,
            hessian: map.transpose() * d.hessian * map,
        }
    }

    /// Number of interior-edge smoothness terms.
    #[cfg(test)]
    pub fn edge_term_count(&self) -> usize {
        self.edge_terms.len()
    }

    /// Total energy at `plate`.
    pub fn energy(&self, plate: &[Vector2<f64>]) -> f64 {
        // Per face once: distortion and the unit complex number e^{2iα}.
        let per_face: Vec<(f64, Vector2<f64>)> = (0..self.frames.face_count())
            .into_par_iter()
            .with_min_len(512)
            .map(|f| {
                let inv = self.invariants(f, plate);
                let (big, small) = singular_values(inv.into());
                let distortion = self.face_weights[f]
                    * ((big - self.target_big).powi(2) + (small - self.target_small).powi(2));
                (distortion, doubled_direction(inv))
            })
            .collect();
        let faces: f64 = per_face.iter().map(|p| p.0).sum();
        let edges: f64 = self
            .edge_terms
            .par_iter()
            .with_min_len(512)
            .map(|&(f, g, w)| 0.5 * w * (1.0 - per_face[f].1.dot(&per_face[g].1)))
            .sum();
        faces + edges
    }

    /// Per-face terms of the assembly: every face's distortion and the parts of its edge
    /// terms that involve only this face, in its six plate coordinates; with
    /// `angle_gradient` (the plate-coordinate gradient of the face's doubled angle β + γ)
    /// the coupling between two faces of an edge term is rank one.
    fn face_terms(
        &self,
        plate: &[Vector2<f64>],
        with_hessians: bool,
    ) -> (Vec<FaceTerms>, Vec<(f64, f64)>) {
        let n_faces = self.frames.face_count();
        let (target_big, target_small) = (self.target_big, self.target_small);
        let locals: Vec<FaceLocal> = (0..n_faces)
            .into_par_iter()
            .with_min_len(256)
            .map(|f| {
                let inv = self.invariants(f, plate);
                let weight = self.face_weights[f];
                let exact = distortion_in_invariants(inv, weight, target_big, target_small, false);
                let projected =
                    distortion_in_invariants(inv, weight, target_big, target_small, true);
                let (grad_beta, hess_beta) = angle_derivatives(inv[0], inv[1]);
                let (grad_gamma, hess_gamma) = angle_derivatives(inv[2], inv[3]);
                let curvature = |x: f64, y: f64| 1.0 / (x * x + y * y + 1e-300);
                FaceLocal {
                    direction: doubled_direction(inv),
                    angle_gradient: Vector4::new(
                        grad_beta.x,
                        grad_beta.y,
                        grad_gamma.x,
                        grad_gamma.y,
                    ),
                    angle_hessians: [hess_beta, hess_gamma],
                    angle_curvatures: [curvature(inv[0], inv[1]), curvature(inv[2], inv[3])],
                    distortion_gradient: exact.gradient,
                    distortion_exact: exact.hessian,
                    distortion_projected: projected.hessian,
                }
            })
            .collect();
        // Per edge term: (w/2)·cos Φ and (w/2)·sin Φ.
        let edge_values: Vec<(f64, f64)> = self
            .edge_terms
            .par_iter()
            .with_min_len(512)
            .map(|&(f, g, w)| {
                let (uf, ug) = (locals[f].direction, locals[g].direction);
                let half_w = 0.5 * w;
                (half_w * uf.dot(&ug), half_w * (uf.y * ug.x - uf.x * ug.y))
            })
            .collect();
        let terms = (0..n_faces)
            .into_par_iter()
            .with_min_len(256)
            .map(|f| {
                let local = &locals[f];
                // Sums over the face's edge terms: cos weights (exact, clamped at 0), signed
                // sin weights (Φ = 2α_f − 2α_g, so the face's sign is ±1) and |sin| weights.
                let (mut cos_exact, mut cos_projected, mut sin_signed, mut sin_abs) =
                    (0.0, 0.0, 0.0, 0.0);
                for &(e, sign) in
                    &self.face_edge_terms[self.face_edge_offsets[f]..self.face_edge_offsets[f + 1]]
                {
                    let (c, s) = edge_values[e];
                    cos_exact += c;
                    cos_projected += c.max(0.0);
                    sin_signed += sign * s;
                    sin_abs += s.abs();
                }
                let g = local.angle_gradient;
                let map = &self.maps[f];
                let map_t = map.transpose();
                let gradient = map_t * (local.distortion_gradient + sin_signed * g);
                let angle_gradient = map_t * g;
                if !with_hessians {
                    return FaceTerms {
                        gradient,
                        exact: SMatrix::zeros(),
                        projected: SMatrix::zeros(),
                        angle_gradient,
                    };
                }
                let rank_one = g * g.transpose();
                let mut exact = local.distortion_exact + cos_exact * rank_one;
                let mut projected = local.distortion_projected + cos_projected * rank_one;
                for (k, (hessian, curvature)) in local
                    .angle_hessians
                    .iter()
                    .zip(local.angle_curvatures)
                    .enumerate()
                {
                    // sin·∇²(angle): its PSD part summed over edges is
                    // Σ (|τ|·λ·I + τ·∇²)/2, since ∇² of atan2 has eigenvalues ±λ = ±1/r².
                    let exact_block = sin_signed * hessian;
                    let projected_block =
                        0.5 * (sin_abs * curvature * Matrix2::identity() + exact_block);
                    let mut view = exact.fixed_view_mut::<2, 2>(2 * k, 2 * k);
                    view += exact_block;
                    let mut view = projected.fixed_view_mut::<2, 2>(2 * k, 2 * k);
                    view += projected_block;
                }
                FaceTerms {
                    gradient,
                    exact: map_t * exact * map,
                    projected: map_t * projected * map,
                    angle_gradient,
                }
            })
            .collect();
        (terms, edge_values)
    }

    /// Assembles the gradient and (with `with_hessians`) the exact and projected Newton
    /// matrices at `plate` into `out`, in `system`'s pattern (elements: the faces, then the
    /// edge terms).
    fn assemble(
        &self,
        plate: &[Vector2<f64>],
        system: &NewtonSystem,
        out: &mut Derivatives,
        with_hessians: bool,
    ) {
        let (terms, edge_values) = self.face_terms(plate, with_hessians);
        out.gradient.iter_mut().for_each(|g| *g = 0.0);
        for (f, term) in terms.iter().enumerate() {
            for (&u, &g) in system.face_unknowns[f].iter().zip(term.gradient.iter()) {
                if let Some(r) = system.free.get(u) {
                    out.gradient[r] += g;
                }
            }
        }
        if !with_hessians {
            return;
        }
        out.exact.iter_mut().for_each(|v| *v = 0.0);
        out.projected.iter_mut().for_each(|v| *v = 0.0);
        let pattern = &system.pattern;
        for (f, term) in terms.iter().enumerate() {
            // nalgebra is column-major; the matrices are symmetric, so row-major is equal.
            pattern.add_element(&mut out.exact, f, term.exact.as_slice());
            pattern.add_element(&mut out.projected, f, term.projected.as_slice());
        }
        let n_faces = terms.len();
        for (e, (&(f, g, _), &(cos, _))) in self.edge_terms.iter().zip(&edge_values).enumerate() {
            // Cross block (face f's rows, face g's columns) of (w/2)·cos Φ·∇Φ∇Φᵀ: −c·p_f p_gᵀ.
            let slots = pattern.element_slots(n_faces + e);
            let (pf, pg) = (&terms[f].angle_gradient, &terms[g].angle_gradient);
            let (exact_c, projected_c) = (-cos, -cos.max(0.0));
            for i in 0..6 {
                for j in 0..6 {
                    let product = pf[i] * pg[j];
                    for slot in [slots[i * 12 + 6 + j], slots[(6 + j) * 12 + i]] {
                        if slot != u32::MAX {
                            out.exact[slot as usize] += exact_c * product;
                            out.projected[slot as usize] += projected_c * product;
                        }
                    }
                }
            }
        }
    }

    /// The Newton system over `plate`'s vertices: the first face's first vertex is pinned
    /// (translation) and so is the y coordinate of the vertex farthest from it in x
    /// (rotation: the energy is invariant under rotations of the plate, which otherwise
    /// leave a null direction in the Hessian).
    fn newton_system(&self, plate: &[Vector2<f64>]) -> Result<NewtonSystem, SmoothingError> {
        let frames = self.frames;
        let n_vertices = plate.len();
        let pinned = frames.faces.first().ok_or(SmoothingError::NoFaces)?[0];
        let far = (0..n_vertices)
            .max_by(|&a, &b| {
                (plate[a].x - plate[pinned].x)
                    .abs()
                    .total_cmp(&(plate[b].x - plate[pinned].x).abs())
            })
            .unwrap_or(pinned);
        let pin_rotation = far != pinned && plate[far].x != plate[pinned].x;
        let free = FreeDofs::new(2 * n_vertices, |u| {
            u / 2 != pinned && !(pin_rotation && u == 2 * far + 1)
        });
        let face_unknowns: Vec<[usize; 6]> = frames
            .faces
            .iter()
            .map(|face| {
                let [a, b, c] = *face;
                [2 * a, 2 * a + 1, 2 * b, 2 * b + 1, 2 * c, 2 * c + 1]
            })
            .collect();
        let mut elements: Vec<_> = face_unknowns.iter().map(|u| free.of_element(u)).collect();
        for &(f, g, _) in &self.edge_terms {
            let mut unknowns = face_unknowns[f].to_vec();
            unknowns.extend(face_unknowns[g]);
            elements.push(free.of_element(&unknowns));
        }
        let pattern = SymmetricPattern::new(free.count(), &elements, Storage::Lower);
        Ok(NewtonSystem {
            pattern,
            free,
            face_unknowns,
        })
    }

    /// Newton's method from `plate` (modified in place) until the Newton decrement −gᵀd/2 is
    /// below `tolerance` times the energy, the energy stalls, or `max_iterations` steps were
    /// taken. Translation and rotation are pinned (see [`Self::newton_system`]). The Newton
    /// matrix is the adaptive blend of the exact and projected Hessians
    /// ([`Regularization::Blend`]); after a full step the last factor is reused (to test
    /// convergence, and for chord steps once the blend sits at its floor).
    pub fn minimize(
        &self,
        plate: &mut [Vector2<f64>],
        tolerance: f64,
        max_iterations: usize,
    ) -> Result<NewtonReport, SmoothingError> {
        let system = self.newton_system(plate)?;
        let par = parallelism_for(system.free.count());
        let params = FactorParams {
            variant: CholeskyVariant::Supernodal,
            rhs_columns: 2,
            max_parallelism: par,
        };
        let factor = SymmetricFactor::new(&system.pattern, &params)?;
        let mut matrix = NewtonMatrix::new(factor, &system.pattern);
        let initial_energy = self.energy(plate);
        let settings = NewtonSettings {
            // Convergence is relative to the energy: its scale depends on wD and on how far
            // the target is from developable.
            tolerance: Tolerance::RelativeToEnergy(tolerance),
            max_iterations,
            regularization: Regularization::Blend,
            par,
            max_halvings: 50,
            reuse_factor: true,
            stall_after: Some(3),
            stop_when_snapping: false,
            time_limit_s: f64::INFINITY,
            refusal: None,
        };
        let problem = NewtonProblem {
            energy: &PlateEnergy {
                energy: self,
                system: &system,
            },
            pattern: &system.pattern,
            matrix: &mut matrix,
        };
        let start = NewtonStart {
            point: plate.to_vec(),
            energy: initial_energy,
            started: Instant::now(),
        };
        let run = newton_minimize(problem, start, &settings)?;
        plate.copy_from_slice(&run.point);
        Ok(NewtonReport {
            iterations: run.iterations,
            initial_energy,
            final_energy: run.energy,
            decrement: run.decrement,
            converged: run.converged,
            stalled: run.stalled,
        })
    }

    /// Whether no face of `plate` is turned over (or degenerate).
    fn no_face_flipped(&self, plate: &[Vector2<f64>]) -> bool {
        (0..self.frames.face_count())
            .into_par_iter()
            .with_min_len(512)
            .all(|f| singular_values(self.invariants(f, plate).into()).1 > 0.0)
    }
}

/// The smoothing energy over one Newton system's free unknowns, as the Newton driver sees
/// it.
struct PlateEnergy<'a, 'f> {
    energy: &'a SmoothingEnergy<'f>,
    system: &'a NewtonSystem,
}

impl NewtonEnergy for PlateEnergy<'_, '_> {
    type Point = Vec<Vector2<f64>>;

    fn energy(&self, plate: &Self::Point) -> f64 {
        self.energy.energy(plate)
    }

    fn admissible(&self, plate: &Self::Point) -> bool {
        self.energy.no_face_flipped(plate)
    }

    fn gradient(&self, plate: &Self::Point, out: &mut Derivatives) {
        self.energy.assemble(plate, self.system, out, false);
    }

    fn derivatives(&self, plate: &Self::Point, out: &mut Derivatives) {
        self.energy.assemble(plate, self.system, out, true);
    }

    /// Nothing to do: [`Self::derivatives`] assembles the projected Hessian in its pass.
    fn projected_hessian(&self, _: &Self::Point, _: &mut Derivatives) {}

    fn step(&self, plate: &Self::Point, direction: &[f64], t: f64, trial: &mut Self::Point) {
        let free = &self.system.free;
        for (v, p) in trial.iter_mut().enumerate() {
            let dx = free.get(2 * v).map_or(0.0, |r| direction[r]);
            let dy = free.get(2 * v + 1).map_or(0.0, |r| direction[r]);
            *p = plate[v] + t * Vector2::new(dx, dy);
        }
    }
}

/// The sparsity pattern and unknown numbering of a Newton run.
struct NewtonSystem {
    pattern: SymmetricPattern,
    free: FreeDofs,
    face_unknowns: Vec<[usize; 6]>,
}

/// Per-face derivatives in the invariants, shared by the face's distortion and edge terms.
struct FaceLocal {
    direction: Vector2<f64>,
    /// ∇(β + γ) in `[E, H, F, G]`.
    angle_gradient: Vector4<f64>,
    /// ∇²β in (E, H) and ∇²γ in (F, G).
    angle_hessians: [Matrix2<f64>; 2],
    /// Eigenvalue magnitudes of those Hessians (1/Q², 1/R²).
    angle_curvatures: [f64; 2],
    distortion_gradient: Vector4<f64>,
    distortion_exact: Matrix4<f64>,
    distortion_projected: Matrix4<f64>,
}

/// One face's assembled terms in its six plate coordinates.
struct FaceTerms {
    gradient: SVector<f64, 6>,
    exact: SMatrix<f64, 6, 6>,
    projected: SMatrix<f64, 6, 6>,
    /// Plate-coordinate gradient of the doubled angle β + γ.
    angle_gradient: SVector<f64, 6>,
}

/// The 4×6 linear map from a face's plate coordinates to its `[E, H, F, G]`, given the
/// face's hat-function gradients (a = Σ x_k gx_k, b = Σ x_k gy_k, c = Σ y_k gx_k, …).
fn invariant_map(grads: &[Vector2<f64>; 3]) -> InvariantMap {
    let mut m = InvariantMap::zeros();
    for (k, g) in grads.iter().enumerate() {
        let (x, y) = (2 * k, 2 * k + 1);
        m[(0, x)] = 0.5 * g.x; // E = (a + d)/2
        m[(0, y)] = 0.5 * g.y;
        m[(1, x)] = -0.5 * g.y; // H = (c − b)/2
        m[(1, y)] = 0.5 * g.x;
        m[(2, x)] = 0.5 * g.x; // F = (a − d)/2
        m[(2, y)] = -0.5 * g.y;
        m[(3, x)] = 0.5 * g.y; // G = (b + c)/2
        m[(3, y)] = 0.5 * g.x;
    }
    m
}

/// (cos 2α, sin 2α) of a face from its invariants, without trigonometry:
/// e^{2iα} = e^{iβ}·e^{iγ} = (E + iH)(F + iG)/(QR).
fn doubled_direction(inv: Vector4<f64>) -> Vector2<f64> {
    let (e, h, f, g) = (inv[0], inv[1], inv[2], inv[3]);
    let v = Vector2::new(e * f - h * g, e * g + h * f);
    v / v.norm().max(f64::MIN_POSITIVE)
}

/// Norm of a 2-vector kept away from zero so that derivatives stay finite at isotropy.
fn safe_norm(x: f64, y: f64) -> f64 {
    (x * x + y * y + 1e-300).sqrt()
}

/// weight · ((σ_big − s_big)² + (σ_small − s_small)²) in `[E, H, F, G]`.
pub fn distortion_in_invariants(
    inv: Vector4<f64>,
    weight: f64,
    target_big: f64,
    target_small: f64,
    project: bool,
) -> ElementDerivatives<4> {
    let sum = target_big + target_small;
    let diff = target_big - target_small;
    let mut gradient = Vector4::zeros();
    let mut hessian = SMatrix::<f64, 4, 4>::zeros();
    let mut value = target_big * target_big + target_small * target_small;
    // Two independent blocks: (E, H) with the cone weight `sum`, (F, G) with `diff`.
    for (block, cone) in [(0usize, sum), (2usize, diff)] {
        let (x, y) = (inv[block], inv[block + 1]);
        let norm = safe_norm(x, y);
        let n = Vector2::new(x, y) / norm;
        value += 2.0 * norm * norm - 2.0 * cone * norm;
        let g = 4.0 * Vector2::new(x, y) - 2.0 * cone * n;
        let radial = n * n.transpose();
        let tangential = Matrix2::identity() - radial;
        let tangential_curvature = 4.0 - 2.0 * cone / norm;
        let h = if project {
            4.0 * radial + tangential_curvature.max(0.0) * tangential
        } else {
            4.0 * radial + tangential_curvature * tangential
        };
        gradient.fixed_rows_mut::<2>(block).copy_from(&g);
        hessian.fixed_view_mut::<2, 2>(block, block).copy_from(&h);
    }
    ElementDerivatives {
        value: weight * value,
        gradient: weight * gradient,
        hessian: weight * hessian,
    }
}

/// Gradient and Hessian of atan2(y, x).
fn angle_derivatives(x: f64, y: f64) -> (Vector2<f64>, Matrix2<f64>) {
    let r2 = x * x + y * y + 1e-300;
    let g = Vector2::new(-y, x) / r2;
    let r4 = r2 * r2;
    let h = Matrix2::new(2.0 * x * y, y * y - x * x, y * y - x * x, -2.0 * x * y) / r4;
    (g, h)
}

/// PSD part of a symmetric 2×2 matrix (negative eigenvalue clamped to zero).
#[cfg(test)]
fn psd_part_2x2(m: Matrix2<f64>) -> Matrix2<f64> {
    let eig = m.symmetric_eigen();
    let mut out = Matrix2::zeros();
    for k in 0..2 {
        let lambda = eig.eigenvalues[k];
        if lambda > 0.0 {
            let v = eig.eigenvectors.column(k);
            out += lambda * v * v.transpose();
        }
    }
    out
}

/// weight · sin²(α_f − α_g) = weight · (1 − cos(2α_f − 2α_g))/2 in the invariants of the two
/// faces (`[E, H, F, G]_f` then `_g`). The projected Hessian keeps the PSD part of each
/// summand (cos Φ clamped at 0 on the rank-one term, each 2×2 angle block projected).
#[cfg(test)]
pub fn alignment_in_invariants(
    inv_f: Vector4<f64>,
    inv_g: Vector4<f64>,
    weight: f64,
    project: bool,
) -> ElementDerivatives<8> {
    let mut grad_phi = SVector::<f64, 8>::zeros();
    let mut blocks = [Matrix2::zeros(); 4];
    for (slot, (inv, sign)) in [(inv_f, 1.0), (inv_g, -1.0)].into_iter().enumerate() {
        for half in 0..2 {
            let (x, y) = (inv[2 * half], inv[2 * half + 1]);
            let (g, h) = angle_derivatives(x, y);
            let at = 4 * slot + 2 * half;
            grad_phi.fixed_rows_mut::<2>(at).copy_from(&(sign * g));
            blocks[2 * slot + half] = sign * h;
        }
    }
    // cos Φ + i sin Φ = e^{2iα_f} · conj(e^{2iα_g}).
    let (uf, ug) = (doubled_direction(inv_f), doubled_direction(inv_g));
    let cos = uf.dot(&ug);
    let sin = uf.y * ug.x - uf.x * ug.y;
    let half_w = 0.5 * weight;
    let mut hessian = (if project { cos.max(0.0) } else { cos }) * grad_phi * grad_phi.transpose();
    for (k, block) in blocks.iter().enumerate() {
        let b = sin * block;
        let part = if project { psd_part_2x2(b) } else { b };
        let mut view = hessian.fixed_view_mut::<2, 2>(2 * k, 2 * k);
        view += part;
    }
    ElementDerivatives {
        value: half_w * (1.0 - cos),
        gradient: half_w * sin * grad_phi,
        hessian: half_w * hessian,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flatten::geometry::{dual_cotan_weights, SurfaceFrames};
    use nalgebra::Vector3;

    /// Finite-difference check of an element's gradient and exact Hessian.
    fn check_derivatives<const N: usize>(
        x0: SVector<f64, N>,
        eval: impl Fn(SVector<f64, N>) -> ElementDerivatives<N>,
    ) {
        let base = eval(x0);
        let h = 1e-6;
        for i in 0..N {
            let mut xp = x0;
            let mut xm = x0;
            xp[i] += h;
            xm[i] -= h;
            let (p, m) = (eval(xp), eval(xm));
            let fd_grad = (p.value - m.value) / (2.0 * h);
            let scale = 1.0 + base.gradient.abs().max();
            assert!(
                (fd_grad - base.gradient[i]).abs() < 1e-6 * scale,
                "gradient {i}: fd {fd_grad} vs {}",
                base.gradient[i]
            );
            let fd_hess = (p.gradient - m.gradient) / (2.0 * h);
            let hscale = 1.0 + base.hessian.abs().max();
            for j in 0..N {
                assert!(
                    (fd_hess[j] - base.hessian[(j, i)]).abs() < 1e-5 * hscale,
                    "hessian ({j},{i}): fd {} vs {}",
                    fd_hess[j],
                    base.hessian[(j, i)]
                );
            }
        }
    }

    #[test]
    fn distortion_derivatives_match_finite_differences() {
        let x0 = Vector4::new(1.2, 0.3, -0.35, 0.2);
        check_derivatives(x0, |x| distortion_in_invariants(x, 0.7, 1.72, 0.93, false));
    }

    #[test]
    fn alignment_derivatives_match_finite_differences() {
        let x0 = SVector::<f64, 8>::from([1.2, 0.3, -0.35, 0.2, 1.1, -0.2, 0.4, 0.25]);
        check_derivatives(x0, |x| {
            alignment_in_invariants(
                x.fixed_rows::<4>(0).into(),
                x.fixed_rows::<4>(4).into(),
                0.8,
                false,
            )
        });
    }

    type Setup = (Vec<Vector3<f64>>, Vec<[usize; 3]>, Vec<Vector2<f64>>);

    fn two_face_setup() -> Setup {
        let pos = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.1, 0.2),
            Vector3::new(0.4, 0.9, -0.1),
            Vector3::new(0.8, -0.8, 0.3),
        ];
        let faces = vec![[0, 1, 2], [1, 0, 3]];
        let plate = vec![
            Vector2::new(0.1, 0.0),
            Vector2::new(1.6, 0.2),
            Vector2::new(0.5, 1.0),
            Vector2::new(1.3, -0.7),
        ];
        (pos, faces, plate)
    }

    #[test]
    fn element_derivatives_in_plate_coordinates_match_finite_differences() {
        let (pos, faces, plate) = two_face_setup();
        let frames = SurfaceFrames::new(&pos, &faces).unwrap();
        let edges = vec![[0, 1]];
        let ef = vec![[Some(0), Some(1)]];
        let w = dual_cotan_weights(&pos, &faces, &edges, &ef);
        assert!(w[0] > 0.0);
        let energy = SmoothingEnergy::new(&frames, &ef, &w, 0.3, 1.72, 0.93);
        assert_eq!(energy.edge_term_count(), 1);
        // Face element: its six coordinates are the corners of face 0.
        let x0 = SVector::<f64, 6>::from_iterator(
            faces[0].iter().flat_map(|&v| [plate[v].x, plate[v].y]),
        );
        check_derivatives(x0, |x| {
            let mut p = plate.clone();
            for (k, &v) in faces[0].iter().enumerate() {
                p[v] = Vector2::new(x[2 * k], x[2 * k + 1]);
            }
            energy.face_element(0, &p, false)
        });
        // Edge element: vary one shared vertex through both copies at once.
        let base = energy.edge_element(0, &plate, false);
        let h = 1e-6;
        for c in 0..2 {
            let mut pp = plate.clone();
            let mut pm = plate.clone();
            pp[0][c] += h;
            pm[0][c] -= h;
            let fd = (energy.edge_element(0, &pp, false).value
                - energy.edge_element(0, &pm, false).value)
                / (2.0 * h);
            // Vertex 0 is corner 0 of face 0 (local 0/1) and corner 1 of face 1 (8/9).
            let analytic = base.gradient[c] + base.gradient[8 + c];
            assert!((fd - analytic).abs() < 1e-7 * (1.0 + analytic.abs()));
        }
        // Total energy equals the sum of the elements.
        let total = energy.face_element(0, &plate, false).value
            + energy.face_element(1, &plate, false).value
            + base.value;
        assert!((energy.energy(&plate) - total).abs() < 1e-12);
    }

    /// A 4 × 4-vertex grid patch on a curved surface (18 faces, interior edges in both
    /// diagonal and axis directions) with a perturbed, anisotropically stretched plate.
    fn grid_setup() -> Setup {
        let n = 4;
        let mut pos = Vec::new();
        let mut plate = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f64, j as f64);
                pos.push(Vector3::new(
                    x,
                    y,
                    0.15 * x * x - 0.1 * y * y + 0.05 * x * y,
                ));
                let wobble = (1.7 * x + 2.3 * y).sin() * 0.12;
                plate.push(Vector2::new(
                    1.6 * x + wobble,
                    0.9 * y - 0.2 * x + wobble * 0.5,
                ));
            }
        }
        let mut faces = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let v = j * n + i;
                faces.push([v, v + 1, v + n + 1]);
                faces.push([v, v + n + 1, v + n]);
            }
        }
        (pos, faces, plate)
    }

    #[test]
    fn fast_assembly_equals_the_sum_of_element_derivatives() {
        let (pos, faces, plate) = grid_setup();
        let frames = SurfaceFrames::new(&pos, &faces).unwrap();
        let topology = crate::mesh::Topology::build(pos.len(), &faces).unwrap();
        let w = dual_cotan_weights(&pos, &faces, &topology.edges, &topology.edge_faces);
        let energy = SmoothingEnergy::new(&frames, &topology.edge_faces, &w, 0.3, 1.72, 0.93);
        assert!(energy.edge_term_count() > 10);
        let system = energy.newton_system(&plate).unwrap();
        let mut fast = Derivatives::zeros(&system.pattern);
        energy.assemble(&plate, &system, &mut fast, true);
        for project in [false, true] {
            let mut gradient = vec![0.0; system.free.count()];
            let mut values = system.pattern.zero_values();
            let mut scatter = |element: usize, unknowns: &[usize], g: &[f64], h: &[f64]| {
                for (&u, &gu) in unknowns.iter().zip(g) {
                    if let Some(r) = system.free.get(u) {
                        gradient[r] += gu;
                    }
                }
                system.pattern.add_element(&mut values, element, h);
            };
            for f in 0..faces.len() {
                let part = energy.face_element(f, &plate, project);
                let unknowns = system.face_unknowns[f];
                scatter(
                    f,
                    &unknowns,
                    part.gradient.as_slice(),
                    part.hessian.as_slice(),
                );
            }
            for e in 0..energy.edge_term_count() {
                let (f, g, _) = energy.edge_terms[e];
                let mut unknowns = system.face_unknowns[f].to_vec();
                unknowns.extend(system.face_unknowns[g]);
                let part = energy.edge_element(e, &plate, project);
                scatter(
                    faces.len() + e,
                    &unknowns,
                    part.gradient.as_slice(),
                    part.hessian.as_slice(),
                );
            }
            let matrix = if project {
                &fast.projected
            } else {
                &fast.exact
            };
            let scale = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (a, b) in matrix.iter().zip(&values) {
                assert!(
                    (a - b).abs() < 1e-10 * scale,
                    "project {project}: {a} vs {b}"
                );
            }
            for (a, b) in fast.gradient.iter().zip(&gradient) {
                assert!(
                    (a - b).abs() < 1e-12 * (1.0 + b.abs()),
                    "gradient {a} vs {b}"
                );
            }
        }
        // The rotation gauge is pinned: one vertex fully, one more coordinate.
        assert_eq!(system.free.count(), 2 * pos.len() - 3);
    }

    #[test]
    fn newton_reaches_a_stationary_point_on_the_grid() {
        let (pos, faces, mut plate) = grid_setup();
        let frames = SurfaceFrames::new(&pos, &faces).unwrap();
        let topology = crate::mesh::Topology::build(pos.len(), &faces).unwrap();
        let w = dual_cotan_weights(&pos, &faces, &topology.edges, &topology.edge_faces);
        let energy = SmoothingEnergy::new(&frames, &topology.edge_faces, &w, 0.05, 1.72, 0.93);
        let before = energy.energy(&plate);
        let report = energy.minimize(&mut plate, 1e-10, 200).unwrap();
        assert!(report.converged, "{report:?}");
        assert!(report.final_energy < before);
        assert!((energy.energy(&plate) - report.final_energy).abs() < 1e-12);
    }

    #[test]
    fn projected_hessians_are_positive_semidefinite() {
        let inv_f = Vector4::new(0.5, 0.3, -0.35, 0.2);
        let inv_g = Vector4::new(-0.4, 0.6, 0.4, -0.25);
        let d = distortion_in_invariants(inv_f, 1.0, 1.72, 0.93, true);
        assert!(d.hessian.symmetric_eigen().eigenvalues.min() > -1e-12);
        let exact = distortion_in_invariants(inv_f, 1.0, 1.72, 0.93, false);
        assert!(exact.hessian.symmetric_eigen().eigenvalues.min() < 0.0);
        let a = alignment_in_invariants(inv_f, inv_g, 1.0, true);
        assert!(a.hessian.symmetric_eigen().eigenvalues.min() > -1e-12);
    }

    #[test]
    fn alignment_is_a_line_field_term() {
        // Rotating face g's path direction by π (β → β + 2π is the identity; γ → γ + 2π as
        // well), or by π/2, must give identical or maximal energy respectively.
        let inv_f = Vector4::new(1.2, 0.3, -0.35, 0.2);
        let aligned = alignment_in_invariants(inv_f, inv_f, 1.0, false);
        assert!(aligned.value.abs() < 1e-15);
        // Quarter turn of the anti-similarity axis γ by π: α turns by π/2.
        let turned = Vector4::new(1.2, 0.3, 0.35, -0.2);
        let crossed = alignment_in_invariants(inv_f, turned, 1.0, false);
        assert!((crossed.value - 1.0).abs() < 1e-12);
    }
}
