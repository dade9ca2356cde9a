//! Solver of the Sparse Gauss-Newton KKT system of METHOD.md §4:
//! `[[2M, 0, H], [0, R, Cᵀ], [H, C, 0]] · [Δx; Δθ; μ] = [0; −g; 0]` with H = ∂²W/∂x² and
//! C = ∂²W/∂x∂θ over the free coordinates, R = 2wM·Mθ + 2wL·L.
//!
//! 2M is diagonal and positive, so Δx = −(2M)⁻¹Hμ is eliminated exactly, leaving
//! `[[R, Cᵀ], [C, −H(2M)⁻¹H]] · [Δθ; μ] = [−g; 0]`. That matrix is quasi-definite (R positive
//! definite, −H(2M)⁻¹H negative definite whenever the equilibrium Hessian is nonsingular), so
//! a sparse LDLᵀ exists for every fill-reducing ordering: no pivoting is needed. Measured on the
//! bundled cap (5701 unknowns), a general sparse LU of the full KKT matrix took 0.3–0.7 s per
//! step, far more than everything else in the step; this LDLᵀ is a small fraction of that.
//! The symbolic analysis is computed once per sparsity pattern; the system is scaled
//! symmetrically to unit diagonal before factorizing and the solution is polished by
//! iterative refinement against the unscaled matrix.

use crate::linalg::SparseMatrix;
use crate::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LdltRef, SymbolicCholesky};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Par, Side};

/// Iterative refinement steps at most (each one solve and one product).
const REFINEMENT_STEPS: usize = 3;

/// Reduced KKT matrix in lower-triangular compressed columns with its factorization state.
#[derive(Default)]
pub struct KktSolver {
    dim: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// Symmetric scaling to unit diagonal.
    scale: Vec<f64>,
    scaled: Vec<f64>,
    symbolic: Option<(SymbolicCholesky<usize>, Vec<usize>, Vec<usize>)>,
    factor: Vec<f64>,
    scratch: Option<MemBuffer>,
    signs: Vec<i8>,
    /// Inverse of 2M over the free coordinates (for recovering Δx).
    inv_mass: Vec<f64>,
    /// H over the free coordinates (for recovering Δx).
    hessian: Option<SparseMatrix>,
    parameters: usize,
}

/// Solution of the KKT system.
pub struct KktSolution {
    /// Δx over the free coordinates.
    pub dx_free: Vec<f64>,
    /// Δθ.
    pub dtheta: Vec<f64>,
}

/// Column `j` of a compressed-column matrix as (row, value) pairs.
fn column(m: &SparseMatrix, j: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
    let sym = m.symbolic();
    let range = sym.col_ptr()[j]..sym.col_ptr()[j + 1];
    sym.row_idx()[range.clone()]
        .iter()
        .copied()
        .zip(m.val()[range].iter().copied())
}

impl KktSolver {
    /// Assembles and factorizes the reduced system for masses `two_mass_free` (the diagonal
    /// of 2M over free coordinates), regularization matrix `regularization` (R, parameters
    /// square, full symmetric storage), `hessian_free` (H, full symmetric storage) and
    /// `mixed_free` (C, free coordinates × parameters).
    pub fn factorize(
        &mut self,
        two_mass_free: &[f64],
        regularization: &SparseMatrix,
        hessian_free: &SparseMatrix,
        mixed_free: &SparseMatrix,
    ) -> Result<()> {
        let m = regularization.nrows();
        let nf = hessian_free.nrows();
        let dim = m + nf;
        self.inv_mass = two_mass_free.iter().map(|w| 1.0 / w).collect();
        // Rows of C per free coordinate, to fill the Cᵀ-free lower block column by column:
        // column c (< m) holds R's lower part and then C's column c shifted by m.
        let mut col_ptr = Vec::with_capacity(dim + 1);
        let mut row_idx = Vec::new();
        let mut values = Vec::new();
        col_ptr.push(0);
        for c in 0..m {
            for (r, v) in column(regularization, c) {
                if r >= c {
                    row_idx.push(r);
                    values.push(v);
                }
            }
            for (r, v) in column(mixed_free, c) {
                row_idx.push(m + r);
                values.push(v);
            }
            col_ptr.push(row_idx.len());
        }
        // −H(2M)⁻¹H, lower part, column by column with a dense accumulator.
        let mut acc = vec![0.0; nf];
        let mut touched: Vec<usize> = Vec::new();
        let mut seen = vec![false; nf];
        for j in 0..nf {
            for (k, hkj) in column(hessian_free, j) {
                let w = hkj * self.inv_mass[k];
                // H is symmetric: column k holds row k.
                for (i, hik) in column(hessian_free, k) {
                    if i < j {
                        continue;
                    }
                    if !seen[i] {
                        seen[i] = true;
                        touched.push(i);
                    }
                    acc[i] -= hik * w;
                }
            }
            if !seen[j] {
                touched.push(j);
            }
            touched.sort_unstable();
            for &i in &touched {
                row_idx.push(m + i);
                values.push(acc[i]);
                acc[i] = 0.0;
                seen[i] = false;
            }
            touched.clear();
            col_ptr.push(row_idx.len());
        }

        let same_pattern =
            matches!(&self.symbolic, Some((_, c, r)) if *c == col_ptr && *r == row_idx);
        if !same_pattern {
            let pattern = SymbolicSparseColMatRef::new_checked(dim, dim, &col_ptr, None, &row_idx);
            let symbolic = factorize_symbolic_cholesky(
                pattern,
                Side::Lower,
                Default::default(),
                Default::default(),
            )
            .map_err(|e| {
                Error::computation(
                    "inverse design",
                    format!("symbolic analysis of the Gauss-Newton system failed: {e:?}"),
                )
            })?;
            let req = StackReq::any_of(&[
                symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
                symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
            ]);
            self.scratch = Some(MemBuffer::try_new(req).map_err(|_| {
                Error::computation(
                    "inverse design",
                    "out of memory for the Gauss-Newton system",
                )
            })?);
            self.factor = vec![0.0; symbolic.len_val()];
            self.symbolic = Some((symbolic, col_ptr.clone(), row_idx.clone()));
        }
        self.signs = (0..dim).map(|i| if i < m { 1 } else { -1 }).collect();
        // Diagonal of each column is its first stored entry at or after the column index.
        self.scale = (0..dim)
            .map(|j| {
                let d = (col_ptr[j]..col_ptr[j + 1])
                    .find(|&p| row_idx[p] == j)
                    .map_or(0.0, |p| values[p].abs());
                if d > 0.0 && d.is_finite() {
                    1.0 / d.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        self.scaled = values.clone();
        for (j, bounds) in col_ptr.windows(2).enumerate() {
            for (v, &i) in self.scaled[bounds[0]..bounds[1]]
                .iter_mut()
                .zip(&row_idx[bounds[0]..bounds[1]])
            {
                *v *= self.scale[i] * self.scale[j];
            }
        }
        self.dim = dim;
        self.parameters = m;
        self.col_ptr = col_ptr;
        self.row_idx = row_idx;
        self.values = values;
        self.hessian = Some(hessian_free.clone());

        let (symbolic, _, _) = self.symbolic.as_ref().expect("analysed above");
        let scratch = self.scratch.as_mut().expect("allocated with the analysis");
        let mat = SparseColMatRef::new(
            SymbolicSparseColMatRef::new_checked(dim, dim, &self.col_ptr, None, &self.row_idx),
            &self.scaled,
        );
        symbolic
            .factorize_numeric_ldlt(
                &mut self.factor,
                mat,
                Side::Lower,
                LdltRegularization {
                    dynamic_regularization_signs: Some(&self.signs),
                    dynamic_regularization_delta: 1e-10,
                    dynamic_regularization_epsilon: 1e-14,
                },
                Par::Seq,
                MemStack::new(scratch),
                Default::default(),
            )
            .map_err(|e| {
                Error::computation(
                    "inverse design",
                    format!("the Gauss-Newton system could not be factorized: {e:?}"),
                )
            })?;
        Ok(())
    }

    /// y = S·v with S the (unscaled) reduced matrix, stored as its lower triangle.
    fn multiply(&self, v: &[f64]) -> Vec<f64> {
        crate::linalg::mul_symmetric_lower(&self.col_ptr, &self.row_idx, &self.values, v)
    }

    /// Solves S·z = b with the scaled factorization: z = D·(DSD)⁻¹·D·b.
    fn solve_reduced(&mut self, b: &[f64]) -> Vec<f64> {
        let (symbolic, _, _) = self.symbolic.as_ref().expect("factorized before solving");
        let scratch = self.scratch.as_mut().expect("allocated with the analysis");
        let mut rhs = faer::Mat::<f64>::from_fn(self.dim, 1, |i, _| b[i] * self.scale[i]);
        LdltRef::new(symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            rhs.as_mut(),
            Par::Seq,
            MemStack::new(scratch),
        );
        (0..self.dim).map(|i| rhs[(i, 0)] * self.scale[i]).collect()
    }

    /// Solves the KKT system for the right-hand side `[0; −g; 0]`.
    pub fn solve(&mut self, gradient: &[f64]) -> KktSolution {
        let m = self.parameters;
        let mut b = vec![0.0; self.dim];
        for (bi, gi) in b.iter_mut().zip(gradient) {
            *bi = -gi;
        }
        let mut z = self.solve_reduced(&b);
        let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
        let mut residual_norm = f64::INFINITY;
        for _ in 0..REFINEMENT_STEPS {
            let sz = self.multiply(&z);
            let r: Vec<f64> = b.iter().zip(&sz).map(|(bi, si)| bi - si).collect();
            let rn = norm(&r);
            let improving = rn < 0.5 * residual_norm;
            if !improving || rn <= 1e-14 * norm(&b) {
                break;
            }
            residual_norm = rn;
            let dz = self.solve_reduced(&r);
            for (zi, d) in z.iter_mut().zip(dz) {
                *zi += d;
            }
        }
        let mu = &z[m..];
        let h = self.hessian.as_ref().expect("factorized before solving");
        let mut h_mu = vec![0.0; mu.len()];
        for (r, c, v) in crate::linalg::entries(h) {
            h_mu[r] += v * mu[c];
        }
        KktSolution {
            dx_free: h_mu
                .iter()
                .zip(&self.inv_mass)
                .map(|(a, w)| -a * w)
                .collect(),
            dtheta: z[..m].to_vec(),
        }
    }
}
