//! The stripe eigenproblem of Knöppel et al. 2015 on a flat plate (METHOD.md §6): the
//! line-field 1-form, the connection-Laplacian energy and its smallest eigenvector against
//! the lumped mass matrix by inverse power iteration.
//!
//! Unknown ψ_i ∈ ℂ per vertex, stored as two reals. For edge (lo, hi) the field directions at
//! the two ends are aligned (a line field has no orientation); if that needs the hi vector
//! reversed (`sign = −1`), ψ_hi is conjugated in the energy:
//! `E = Σ_e w_e |ψ̂_hi − e^{iω_e} ψ_lo|²`, ψ̂ = ψ or ψ̄. `ω_e` integrates the phase gradient
//! ν·X (X the field direction turned by 90°, ν = 2π/spacing) along the edge, with the
//! field angle linear along the edge. The plate is flat, so the transport is trivial.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use std::f64::consts::{FRAC_PI_2, PI};

use crate::field::line_angle_difference;
use crate::mesh::PlateMesh;
use crate::StripeError;

/// The 1-form per edge: the phase increment `omega_rad` from lo to hi in lo's frame, and
/// whether hi's frame is reversed (`sign = −1`).
#[derive(Debug, Clone)]
pub(crate) struct OneForm {
    pub omega_rad: Vec<f64>,
    pub sign: Vec<i8>,
}

/// Builds the 1-form of the line field `angles` (per vertex) for stripes of `spacing_mm`.
pub(crate) fn one_form(mesh: &PlateMesh, angles: &[f64], spacing_mm: f64) -> OneForm {
    let nu = 2.0 * PI / spacing_mm;
    let mut omega_rad = Vec::with_capacity(mesh.edges.len());
    let mut sign = Vec::with_capacity(mesh.edges.len());
    for &[lo, hi] in &mesh.edges {
        let (p, q) = (mesh.positions[lo], mesh.positions[hi]);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let length = dx.hypot(dy);
        let edge_dir = dy.atan2(dx);
        let turn = line_angle_difference(angles[hi], angles[lo]);
        // hi's line, seen from lo, sits at angles[lo] + turn; that is angles[hi] + jπ and j
        // odd means the hi vector is reversed.
        let j = ((angles[lo] + turn - angles[hi]) / PI).round() as i64;
        sign.push(if j.rem_euclid(2) == 0 { 1 } else { -1 });
        // ∫₀¹ ν⟨e, X(t)⟩ dt with X(t) at angle angles[lo] + π/2 + t·turn.
        let start = angles[lo] + FRAC_PI_2 - edge_dir;
        let integral = if turn.abs() < 1e-9 {
            (start + 0.5 * turn).cos()
        } else {
            ((start + turn).sin() - start.sin()) / turn
        };
        omega_rad.push(nu * length * integral);
    }
    OneForm { omega_rad, sign }
}

/// Sparse layout of the real 2n×2n energy matrix (lower triangle, column major), fixed by
/// the mesh; values are refilled per layer and the symbolic Cholesky is reused.
pub(crate) struct StripeSystem {
    vertex_count: usize,
    /// The lower triangle's pattern, column major.
    pattern: SymbolicSparseColMat<usize>,
    /// Value slots of the two diagonal entries of each vertex.
    diag_slot: Vec<[usize; 2]>,
    /// Value slots of the (hi,lo) block per edge: entry (2hi+a, 2lo+b) at `[2a+b]`.
    edge_slot: Vec<[usize; 4]>,
    symbolic: SymbolicCholesky<usize>,
    /// Lumped vertex areas (the mass matrix, per complex unknown).
    pub mass: Vec<f64>,
}

/// The numeric factor and scratch memory of one eigen-solve at a time.
pub(crate) struct Workspace {
    factor: Vec<f64>,
    stack: MemBuffer,
}

/// When inverse iteration stops.
#[derive(Debug, Clone, Copy)]
pub(crate) struct IterationLimits {
    /// Most iterations.
    pub max_iterations: usize,
    /// Relative change of the Rayleigh quotient that counts as converged...
    pub tolerance: f64,
    /// ...plus this absolute change, mm⁻².
    pub absolute_tolerance: f64,
}

/// Outcome of one eigen-solve.
pub(crate) struct EigenSolution {
    /// ψ as (re, im) pairs per vertex, M-normalized.
    pub psi: Vec<f64>,
    /// Rayleigh quotient ψᵀAψ / ψᵀMψ in mm⁻².
    pub eigenvalue: f64,
    /// Inverse iterations done.
    pub iterations: usize,
}

impl StripeSystem {
    /// Sets up the sparsity pattern and symbolic factorization for `mesh`.
    pub fn new(mesh: &PlateMesh) -> Result<Self, StripeError> {
        let n = mesh.positions.len();
        let mut upper_neighbors: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        for (e, &[lo, hi]) in mesh.edges.iter().enumerate() {
            upper_neighbors[lo].push((hi, e));
        }
        let mut col_ptr = Vec::with_capacity(2 * n + 1);
        let mut row_idx = Vec::with_capacity(2 * n + 8 * mesh.edges.len());
        let mut diag_slot = vec![[0usize; 2]; n];
        let mut edge_slot = vec![[0usize; 4]; mesh.edges.len()];
        col_ptr.push(0);
        for (i, neighbors) in upper_neighbors.iter_mut().enumerate() {
            neighbors.sort_unstable();
            for b in 0..2 {
                diag_slot[i][b] = row_idx.len();
                row_idx.push(2 * i + b);
                for &(j, e) in neighbors.iter() {
                    for a in 0..2 {
                        edge_slot[e][2 * a + b] = row_idx.len();
                        row_idx.push(2 * j + a);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let pattern = SymbolicSparseColMat::new_checked(2 * n, 2 * n, col_ptr, None, row_idx);
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| StripeError::SymbolicFactorization(format!("{e:?}")))?;
        Ok(StripeSystem {
            vertex_count: n,
            pattern,
            diag_slot,
            edge_slot,
            symbolic,
            mass: mesh.vertex_areas(),
        })
    }

    /// Values of the energy matrix A for `form` (lower triangle, in pattern order).
    fn energy_values(&self, form: &OneForm, weights: &[f64]) -> Vec<f64> {
        let mut values = vec![0.0; self.pattern.row_idx().len()];
        for (e, slots) in self.edge_slot.iter().enumerate() {
            let w = weights[e];
            let (sin, cos) = form.omega_rad[e].sin_cos();
            let s = f64::from(form.sign[e]);
            // Block (hi, lo) = −w·S·R(ω), S = diag(1, s).
            let block = [[cos, -sin], [s * sin, s * cos]];
            for a in 0..2 {
                for b in 0..2 {
                    values[slots[2 * a + b]] = -w * block[a][b];
                }
            }
        }
        values
    }

    /// Adds the per-vertex diagonal Σ_e w_e (+ `shift`·mass) to `values`.
    fn add_diagonal(&self, mesh: &PlateMesh, weights: &[f64], values: &mut [f64], shift: f64) {
        let mut degree = vec![0.0; self.vertex_count];
        for (e, &[lo, hi]) in mesh.edges.iter().enumerate() {
            degree[lo] += weights[e];
            degree[hi] += weights[e];
        }
        for i in 0..self.vertex_count {
            for b in 0..2 {
                values[self.diag_slot[i][b]] = degree[i] + shift * self.mass[i];
            }
        }
    }

    /// y = A x for the symmetric matrix stored as its lower triangle.
    fn multiply(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        let (col_ptr, row_idx) = (self.pattern.col_ptr(), self.pattern.row_idx());
        for col in 0..2 * self.vertex_count {
            let range = col_ptr[col]..col_ptr[col + 1];
            for (&row, &v) in row_idx[range.clone()].iter().zip(&values[range]) {
                y[row] += v * x[col];
                if row != col {
                    y[col] += v * x[row];
                }
            }
        }
    }

    fn mass_norm(&self, x: &[f64]) -> f64 {
        x.chunks_exact(2)
            .zip(&self.mass)
            .map(|(p, m)| m * (p[0] * p[0] + p[1] * p[1]))
            .sum::<f64>()
            .sqrt()
    }

    /// Buffers for [`Self::smallest_eigenvector`]: one per concurrent solve, reused layer
    /// after layer (a factor of a 200 mm plate is some 70 MB, which costs as much to allocate
    /// and fault in as a tenth of the layer's solve). Fails when they cannot be allocated.
    pub fn workspace(&self) -> Result<Workspace, StripeError> {
        let scratch = StackReq::any_of(&[
            self.symbolic
                .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            self.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        Ok(Workspace {
            factor: vec![0.0; self.symbolic.len_val()],
            stack: MemBuffer::try_new(scratch).map_err(|_| {
                StripeError::Factorization("out of memory for its workspace".into())
            })?,
        })
    }

    /// Smallest eigenvector of A ψ = λ M ψ (A from `form` and the edge `weights`) by inverse
    /// power iteration from `initial`, with one numeric Cholesky (on the shared symbolic one,
    /// in `workspace`) reused by every iteration, until the `limits`. The factorization runs
    /// on one thread, so the result does not depend on the thread pool (layers run side by
    /// side instead).
    pub fn smallest_eigenvector(
        &self,
        mesh: &PlateMesh,
        form: &OneForm,
        weights: &[f64],
        initial: &[f64],
        limits: IterationLimits,
        workspace: &mut Workspace,
    ) -> Result<EigenSolution, StripeError> {
        let n2 = 2 * self.vertex_count;
        let mut energy = self.energy_values(form, weights);
        self.add_diagonal(mesh, weights, &mut energy, 0.0);
        let mean_weight = weights.iter().sum::<f64>() / weights.len().max(1) as f64;
        let mean_mass = self.mass.iter().sum::<f64>() / self.mass.len().max(1) as f64;
        // A is only semi-definite (zero energy for a curl-free field); a tiny shift by the
        // mass matrix makes it definite without moving its eigenvectors.
        let shift = 1e-9 * mean_weight / mean_mass;
        let mut shifted = energy.clone();
        for i in 0..self.vertex_count {
            for b in 0..2 {
                let slot = self.diag_slot[i][b];
                // A vertex that no face uses has an empty row: pin it so the factorization
                // stays definite (its value never reaches a curve).
                shifted[slot] += if shifted[slot] == 0.0 && self.mass[i] == 0.0 {
                    1.0
                } else {
                    shift * self.mass[i]
                };
            }
        }
        let matrix = SparseColMatRef::new(self.pattern.as_ref(), &shifted);
        self.symbolic
            .factorize_numeric_llt(
                &mut workspace.factor,
                matrix,
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut workspace.stack),
                Default::default(),
            )
            .map_err(|e| StripeError::Factorization(format!("{e:?}")))?;
        let llt = LltRef::new(&self.symbolic, &workspace.factor);
        let mut psi = initial.to_vec();
        let norm = self.mass_norm(&psi);
        if !(norm.is_finite() && norm > 0.0) {
            return Err(StripeError::ZeroInitialSolution);
        }
        psi.iter_mut().for_each(|v| *v /= norm);
        let mut product = vec![0.0; n2];
        self.multiply(&energy, &psi, &mut product);
        let mut eigenvalue = dot(&psi, &product);
        let mut iterations = 0;
        while iterations < limits.max_iterations {
            iterations += 1;
            let mut rhs: Vec<f64> = psi
                .chunks_exact(2)
                .zip(&self.mass)
                .flat_map(|(p, m)| [m * p[0], m * p[1]])
                .collect();
            llt.solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(&mut rhs, n2, 1),
                Par::Seq,
                MemStack::new(&mut workspace.stack),
            );
            let norm = self.mass_norm(&rhs);
            if !(norm.is_finite() && norm > 0.0) {
                return Err(StripeError::IterationBrokeDown);
            }
            rhs.iter_mut().for_each(|v| *v /= norm);
            psi = rhs;
            self.multiply(&energy, &psi, &mut product);
            let updated = dot(&psi, &product);
            let change = (eigenvalue - updated).abs();
            eigenvalue = updated;
            if change <= limits.tolerance * updated.abs() + limits.absolute_tolerance {
                break;
            }
        }
        Ok(EigenSolution {
            psi,
            eigenvalue,
            iterations,
        })
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A breadth-first spanning forest of a plate's edges, one tree per component: fixed by the
/// mesh, so it is built once and every layer's initial ψ integrates its own 1-form along it.
pub(crate) struct SpanningForest {
    /// First vertex of each component, in visiting order.
    roots: Vec<usize>,
    /// Tree edges in visiting order: each reaches a new vertex from one already reached.
    steps: Vec<TreeStep>,
}

/// One tree edge of a [`SpanningForest`].
struct TreeStep {
    /// The vertex already reached.
    from: usize,
    /// The vertex it reaches.
    to: usize,
    /// The mesh edge joining them.
    edge: usize,
}

impl SpanningForest {
    /// The forest of `mesh`, rooted at each component's lowest-numbered vertex.
    pub fn new(mesh: &PlateMesh) -> Self {
        let n = mesh.positions.len();
        let mut incident: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (e, &[lo, hi]) in mesh.edges.iter().enumerate() {
            incident[lo].push(e);
            incident[hi].push(e);
        }
        let mut roots = Vec::new();
        let mut steps = Vec::with_capacity(n);
        let mut visited = vec![false; n];
        let mut queue = std::collections::VecDeque::new();
        for root in 0..n {
            if visited[root] {
                continue;
            }
            visited[root] = true;
            roots.push(root);
            queue.push_back(root);
            while let Some(v) = queue.pop_front() {
                for &e in &incident[v] {
                    let [lo, hi] = mesh.edges[e];
                    let other = if lo == v { hi } else { lo };
                    if !visited[other] {
                        visited[other] = true;
                        steps.push(TreeStep {
                            from: v,
                            to: other,
                            edge: e,
                        });
                        queue.push_back(other);
                    }
                }
            }
        }
        SpanningForest { roots, steps }
    }

    /// An initial ψ that satisfies `form` exactly along the forest's edges (so the curl of
    /// the field is left on the other edges): 1 at every root, transported outwards. `mesh`
    /// is the one the forest was built on.
    pub fn integrate(&self, mesh: &PlateMesh, form: &OneForm) -> Vec<f64> {
        let mut psi = vec![0.0; 2 * mesh.positions.len()];
        for &root in &self.roots {
            psi[2 * root] = 1.0;
        }
        for &TreeStep { from, to, edge } in &self.steps {
            let (sin, cos) = form.omega_rad[edge].sin_cos();
            let s = f64::from(form.sign[edge]);
            let (a, b) = (psi[2 * from], psi[2 * from + 1]);
            let (x, y) = if from == mesh.edges[edge][0] {
                // ψ̂_hi = e^{iω} ψ_lo, then undo the conjugation.
                (cos * a - sin * b, s * (sin * a + cos * b))
            } else {
                // ψ_lo = e^{−iω} ψ̂_hi.
                let (ha, hb) = (a, s * b);
                (cos * ha + sin * hb, -sin * ha + cos * hb)
            };
            psi[2 * to] = x;
            psi[2 * to + 1] = y;
        }
        psi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(nx: usize, ny: usize, h: f64) -> PlateMesh {
        let plate = crate::synthetic::grid(nx, ny, h, h);
        PlateMesh::new(plate.vertices, plate.faces).unwrap()
    }

    fn energy(system: &StripeSystem, mesh: &PlateMesh, form: &OneForm, psi: &[f64]) -> f64 {
        let weights = mesh.cotangent_weights(None);
        let mut values = system.energy_values(form, &weights);
        system.add_diagonal(mesh, &weights, &mut values, 0.0);
        let mut y = vec![0.0; psi.len()];
        system.multiply(&values, psi, &mut y);
        dot(psi, &y)
    }

    #[test]
    fn one_form_of_uniform_field_is_exact_phase_difference() {
        let mesh = grid(4, 3, 0.7);
        let theta = 0.4f64;
        let spacing = 0.4;
        let form = one_form(&mesh, &vec![theta; mesh.positions.len()], spacing);
        let normal = [-(theta.sin()), theta.cos()];
        for (e, &[lo, hi]) in mesh.edges.iter().enumerate() {
            let (p, q) = (mesh.positions[lo], mesh.positions[hi]);
            let expected =
                2.0 * PI / spacing * ((q[0] - p[0]) * normal[0] + (q[1] - p[1]) * normal[1]);
            assert!((form.omega_rad[e] - expected).abs() < 1e-12);
            assert_eq!(form.sign[e], 1);
        }
    }

    #[test]
    fn sign_flip_when_representatives_differ_by_pi() {
        let mesh = grid(1, 1, 1.0);
        // Same line at every vertex, stored as 0.3 and 0.3 − π alternately.
        let angles: Vec<f64> = (0..4)
            .map(|v| if v % 2 == 0 { 0.3 } else { 0.3 - PI })
            .collect();
        let form = one_form(&mesh, &angles, 0.5);
        let reference = one_form(&mesh, &[0.3; 4], 0.5);
        for (e, &[lo, hi]) in mesh.edges.iter().enumerate() {
            let flipped = (lo % 2) != (hi % 2);
            assert_eq!(form.sign[e], if flipped { -1 } else { 1 });
            // ω is measured in lo's frame: negated when lo's own vector is reversed.
            let expected = if lo % 2 == 1 {
                -reference.omega_rad[e]
            } else {
                reference.omega_rad[e]
            };
            assert!((form.omega_rad[e] - expected).abs() < 1e-12);
        }
    }

    #[test]
    fn plane_wave_has_zero_energy_and_inverse_iteration_finds_it() {
        let mesh = grid(12, 9, 0.9);
        let theta = -0.7f64;
        let spacing = 0.4;
        // Alternate the stored representative to exercise the conjugation.
        let angles: Vec<f64> = (0..mesh.positions.len())
            .map(|v| if v % 3 == 0 { theta + PI } else { theta })
            .collect();
        let form = one_form(&mesh, &angles, spacing);
        let system = StripeSystem::new(&mesh).unwrap();
        let nu = 2.0 * PI / spacing;
        let normal = [-(theta.sin()), theta.cos()];
        // Exact plane wave, conjugated at vertices whose vector is reversed.
        let wave: Vec<f64> = (0..mesh.positions.len())
            .flat_map(|v| {
                let p = mesh.positions[v];
                let phase = nu * (p[0] * normal[0] + p[1] * normal[1]);
                let s = if v % 3 == 0 { -1.0 } else { 1.0 };
                [phase.cos(), s * phase.sin()]
            })
            .collect();
        assert!(energy(&system, &mesh, &form, &wave) < 1e-9);
        // A random-ish start converges to a zero-energy eigenvector.
        let start: Vec<f64> = (0..2 * mesh.positions.len())
            .map(|i| ((i * 7919) % 113) as f64 / 113.0 - 0.4)
            .collect();
        let sol = system
            .smallest_eigenvector(
                &mesh,
                &form,
                &mesh.cotangent_weights(None),
                &start,
                IterationLimits {
                    max_iterations: 200,
                    tolerance: 1e-12,
                    absolute_tolerance: 0.0,
                },
                &mut system.workspace().unwrap(),
            )
            .unwrap();
        assert!(sol.eigenvalue < 1e-3, "eigenvalue {}", sol.eigenvalue);
        // The tree guess is exact for a curl-free field.
        let guess = SpanningForest::new(&mesh).integrate(&mesh, &form);
        assert!(energy(&system, &mesh, &form, &guess) < 1e-9);
    }
}
