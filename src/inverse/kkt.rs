//! Solver of the Sparse Gauss-Newton KKT system of METHOD.md §4:
//! `[[2M, 0, H], [0, R, Cᵀ], [H, C, 0]] · [Δx; Δθ; μ] = [0; −g; 0]` with H = ∂²W/∂x² and
//! C = ∂²W/∂x∂θ over the free coordinates, R = 2wM·Mθ + 2wL·L.
//!
//! 2M is diagonal and positive, so Δx = −(2M)⁻¹Hμ is eliminated exactly, leaving
//! `[[R, Cᵀ], [C, −H(2M)⁻¹H]] · [Δθ; μ] = [−g; 0]`. That matrix is quasi-definite (R positive
//! definite, −H(2M)⁻¹H negative definite whenever the equilibrium Hessian is nonsingular), so
//! a sparse LDLᵀ exists for every fill-reducing ordering: no pivoting is needed, and it costs a
//! fraction of a general sparse LU of the full KKT matrix (docs/method.md, "Figures behind
//! settings in the code").
//! The symbolic analysis is computed once per sparsity pattern; the system is scaled
//! symmetrically to unit diagonal before factorizing; one solve gives the step.

use crate::numerics::{FactorError, FactorParams, SparseMatrix, SymmetricFactor};
use crate::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::amd;
use faer::sparse::SymbolicSparseColMatRef;
use faer::Par;
use rayon::prelude::*;

/// Sparsity structure of the reduced system, fixed while the input patterns stay the same.
struct Structure {
    /// The inputs' patterns (H, C, R: column pointers and row indices) it was built for.
    inputs: [(Vec<usize>, Vec<usize>); 3],
    /// Lower triangle in the original order (θ first, then the free coordinates).
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// Position of each column's diagonal entry in `row_idx`.
    diagonal: Vec<Option<usize>>,
    /// Fill-reducing order: `old_of_new[k]` is the unknown placed k-th, `new_of_old` its
    /// inverse.
    old_of_new: Vec<usize>,
    new_of_old: Vec<usize>,
    /// Position in the permuted lower triangle of each original entry.
    slot: Vec<usize>,
    /// Factorization of the permuted matrix in its own (identity) order: faer then
    /// factorizes the values as they are assembled, without permuting them every step.
    factor: SymmetricFactor,
    /// Dynamic-regularization signs in the permuted order (+ for θ, − for μ).
    signs: Vec<i8>,
}

/// Reduced KKT matrix in lower-triangular compressed columns with its factorization state.
#[derive(Default)]
pub struct KktSolver {
    dim: usize,
    structure: Option<Structure>,
    /// Unscaled values of the lower triangle in the original order.
    values: Vec<f64>,
    /// Symmetric scaling to unit diagonal.
    scale: Vec<f64>,
    /// Scaled values in the permuted order (what is factorized).
    permuted: Vec<f64>,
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

/// A matrix's pattern, to compare with the one a structure was built for.
fn pattern_of(m: &SparseMatrix) -> (Vec<usize>, Vec<usize>) {
    (
        m.symbolic().col_ptr().to_vec(),
        m.symbolic().row_idx().to_vec(),
    )
}

fn same_pattern(m: &SparseMatrix, pattern: &(Vec<usize>, Vec<usize>)) -> bool {
    m.symbolic().col_ptr() == pattern.0.as_slice() && m.symbolic().row_idx() == pattern.1.as_slice()
}

fn out_of_memory() -> Error {
    Error::computation(
        "inverse design",
        "out of memory for the Gauss-Newton system",
    )
}

fn analysis_error(what: impl std::fmt::Debug) -> Error {
    Error::computation(
        "inverse design",
        format!("symbolic analysis of the Gauss-Newton system failed: {what:?}"),
    )
}

/// Lower triangle (compressed columns, rows sorted) of the reduced matrix
/// `[[R, Cᵀ], [C, −H(2M)⁻¹H]]`, θ first, then the free coordinates.
fn reduced_pattern(
    regularization: &SparseMatrix,
    hessian_free: &SparseMatrix,
    mixed_free: &SparseMatrix,
) -> (Vec<usize>, Vec<usize>) {
    let m = regularization.nrows();
    let nf = hessian_free.nrows();
    let dim = m + nf;
    let mut col_ptr = Vec::with_capacity(dim + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0);
    for c in 0..m {
        row_idx.extend(
            column(regularization, c)
                .map(|(r, _)| r)
                .filter(|&r| r >= c),
        );
        row_idx.extend(column(mixed_free, c).map(|(r, _)| m + r));
        col_ptr.push(row_idx.len());
    }
    // Rows i ≥ j of column j of H·H: those reached through some k of H's column j.
    let mut seen = vec![false; nf];
    let mut touched: Vec<usize> = Vec::new();
    for j in 0..nf {
        seen[j] = true;
        touched.push(j);
        for (k, _) in column(hessian_free, j) {
            for (i, _) in column(hessian_free, k) {
                if i > j && !seen[i] {
                    seen[i] = true;
                    touched.push(i);
                }
            }
        }
        touched.sort_unstable();
        for &i in &touched {
            row_idx.push(m + i);
            seen[i] = false;
        }
        touched.clear();
        col_ptr.push(row_idx.len());
    }
    (col_ptr, row_idx)
}

impl Structure {
    /// Pattern of the reduced matrix, its fill-reducing order and symbolic factorization.
    fn new(
        regularization: &SparseMatrix,
        hessian_free: &SparseMatrix,
        mixed_free: &SparseMatrix,
    ) -> Result<Self> {
        let m = regularization.nrows();
        let dim = m + hessian_free.nrows();
        let (col_ptr, row_idx) = reduced_pattern(regularization, hessian_free, mixed_free);
        let diagonal = (0..dim)
            .map(|j| (col_ptr[j]..col_ptr[j + 1]).find(|&p| row_idx[p] == j))
            .collect();

        let pattern = SymbolicSparseColMatRef::new_checked(dim, dim, &col_ptr, None, &row_idx);
        // The fill-reducing order alone (faer's symbolic analysis would compute it the same
        // way, on this same pattern, and then analyse a factorization not used here).
        let mut old_of_new = vec![0usize; dim];
        let mut new_of_old = vec![0usize; dim];
        let amd_scratch = amd::order_maybe_unsorted_scratch::<usize>(dim, row_idx.len());
        let mut amd_memory = MemBuffer::try_new(amd_scratch).map_err(|_| out_of_memory())?;
        amd::order_maybe_unsorted(
            &mut old_of_new,
            &mut new_of_old,
            pattern,
            Default::default(),
            MemStack::new(&mut amd_memory),
        )
        .map_err(analysis_error)?;
        // The permuted lower triangle: entry (i, j) moves to (max, min) of its new indices.
        let mut counts = vec![0usize; dim + 1];
        let mut moved = Vec::with_capacity(row_idx.len());
        for j in 0..dim {
            for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
                let (a, b) = (new_of_old[i], new_of_old[j]);
                let (row, col) = (a.max(b), a.min(b));
                moved.push((row, col));
                counts[col + 1] += 1;
            }
        }
        let mut permuted_col_ptr = counts;
        for j in 0..dim {
            permuted_col_ptr[j + 1] += permuted_col_ptr[j];
        }
        let mut order: Vec<usize> = (0..moved.len()).collect();
        order.sort_unstable_by_key(|&p| (moved[p].1, moved[p].0));
        let mut slot = vec![0; moved.len()];
        let mut permuted_row_idx = vec![0; moved.len()];
        for (q, &p) in order.iter().enumerate() {
            slot[p] = q;
            permuted_row_idx[q] = moved[p].0;
        }
        let params = FactorParams {
            max_parallelism: Par::rayon(0),
            ..Default::default()
        };
        let factor =
            SymmetricFactor::in_given_order(dim, permuted_col_ptr, permuted_row_idx, &params)
                .map_err(|e| match e {
                    FactorError::OutOfMemory => out_of_memory(),
                    e => analysis_error(e.to_string()),
                })?;
        let signs = old_of_new
            .iter()
            .map(|&old| if old < m { 1 } else { -1 })
            .collect();
        Ok(Structure {
            inputs: [
                pattern_of(hessian_free),
                pattern_of(mixed_free),
                pattern_of(regularization),
            ],
            col_ptr,
            row_idx,
            diagonal,
            old_of_new,
            new_of_old,
            slot,
            factor,
            signs,
        })
    }

    fn fits(
        &self,
        regularization: &SparseMatrix,
        hessian_free: &SparseMatrix,
        mixed_free: &SparseMatrix,
    ) -> bool {
        same_pattern(hessian_free, &self.inputs[0])
            && same_pattern(mixed_free, &self.inputs[1])
            && same_pattern(regularization, &self.inputs[2])
    }
}

/// Fills `values`, the reduced matrix's values in the coordinate columns (from `m` on, in
/// `st`'s pattern), with −H(2M)⁻¹H's lower triangle; `inv_mass` is (2M)⁻¹'s diagonal.
fn schur_values(
    values: &mut [f64],
    st: &Structure,
    m: usize,
    hessian_free: &SparseMatrix,
    inv_mass: &[f64],
) {
    let nf = hessian_free.nrows();
    // In parallel over blocks of columns: each block owns a contiguous run of values.
    let blocks = (4 * rayon::current_num_threads()).clamp(1, nf.max(1));
    let mut runs = Vec::with_capacity(blocks);
    let mut rest = values;
    let mut taken = st.col_ptr[m];
    for b in 0..blocks {
        let (first, last) = (b * nf / blocks, (b + 1) * nf / blocks);
        let end = st.col_ptr[m + last];
        let (run, tail) = rest.split_at_mut(end - taken);
        runs.push((first..last, run));
        rest = tail;
        taken = end;
    }
    let (col_ptr, row_idx) = (&st.col_ptr, &st.row_idx);
    let (h_col_ptr, h_row_idx, h_values) = (
        hessian_free.symbolic().col_ptr(),
        hessian_free.symbolic().row_idx(),
        hessian_free.val(),
    );
    runs.into_par_iter().for_each(|(columns, run)| {
        // A dense accumulator per block: every row a column touches is in the column's
        // pattern, which also clears it.
        let mut acc = vec![0.0; nf];
        let mut out = run.iter_mut();
        for j in columns {
            for p in h_col_ptr[j]..h_col_ptr[j + 1] {
                let k = h_row_idx[p];
                let w = h_values[p] * inv_mass[k];
                // H is symmetric: column k holds row k. Its rows are sorted, so the
                // lower part (i ≥ j) is a suffix.
                let rows = &h_row_idx[h_col_ptr[k]..h_col_ptr[k + 1]];
                let first = h_col_ptr[k] + rows.partition_point(|&i| i < j);
                for q in first..h_col_ptr[k + 1] {
                    acc[h_row_idx[q]] -= h_values[q] * w;
                }
            }
            for &i in &row_idx[col_ptr[m + j]..col_ptr[m + j + 1]] {
                *out.next().expect("one value per pattern entry") = acc[i - m];
                acc[i - m] = 0.0;
            }
        }
    });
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
        if !self
            .structure
            .as_ref()
            .is_some_and(|st| st.fits(regularization, hessian_free, mixed_free))
        {
            self.structure = None;
            self.structure = Some(Structure::new(regularization, hessian_free, mixed_free)?);
        }
        let st = self.structure.as_mut().expect("built above");

        // Values in the structure's order: θ columns are R's lower part, then C's column;
        // the others −H(2M)⁻¹H, column by column.
        self.values.clear();
        self.values.reserve(st.row_idx.len());
        for c in 0..m {
            self.values.extend(
                column(regularization, c)
                    .filter(|&(r, _)| r >= c)
                    .map(|(_, v)| v),
            );
            self.values.extend(column(mixed_free, c).map(|(_, v)| v));
        }
        let mu_start = self.values.len();
        self.values.resize(st.row_idx.len(), 0.0);
        schur_values(
            &mut self.values[mu_start..],
            st,
            m,
            hessian_free,
            &self.inv_mass,
        );

        self.scale = st
            .diagonal
            .iter()
            .map(|position| {
                let d = position.map_or(0.0, |p| self.values[p].abs());
                if d > 0.0 && d.is_finite() {
                    1.0 / d.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        self.permuted.resize(self.values.len(), 0.0);
        for j in 0..dim {
            for p in st.col_ptr[j]..st.col_ptr[j + 1] {
                self.permuted[st.slot[p]] =
                    self.values[p] * self.scale[st.row_idx[p]] * self.scale[j];
            }
        }
        self.dim = dim;
        self.parameters = m;
        self.hessian = Some(hessian_free.clone());

        st.factor
            .ldlt(
                &self.permuted,
                LdltRegularization {
                    dynamic_regularization_signs: Some(&st.signs),
                    dynamic_regularization_delta: 1e-10,
                    dynamic_regularization_epsilon: 1e-14,
                },
                // Two threads factorize the hat's system (21 M factor entries) faster than
                // one; the solves stay sequential: in parallel they were slower.
                Par::rayon(0),
            )
            .map_err(|e| {
                // faer's own report of the failure.
                let detail = match e {
                    FactorError::ZeroPivot(m) | FactorError::NotPositiveDefinite(m) => m,
                    e => e.to_string(),
                };
                Error::computation(
                    "inverse design",
                    format!("the Gauss-Newton system could not be factorized: {detail}"),
                )
            })?;
        Ok(())
    }

    /// Solves S·z = b with the scaled, permuted factorization: z = D·(DSD)⁻¹·D·b.
    fn solve_reduced(&mut self, b: &[f64]) -> Vec<f64> {
        let st = self.structure.as_mut().expect("factorized before solving");
        let mut rhs = faer::Mat::<f64>::from_fn(self.dim, 1, |k, _| {
            let old = st.old_of_new[k];
            b[old] * self.scale[old]
        });
        st.factor.solve_in_place(rhs.as_mut(), Par::Seq);
        (0..self.dim)
            .map(|i| rhs[(st.new_of_old[i], 0)] * self.scale[i])
            .collect()
    }

    /// Solves the KKT system for the right-hand side `[0; −g; 0]`.
    pub fn solve(&mut self, gradient: &[f64]) -> KktSolution {
        let m = self.parameters;
        let mut b = vec![0.0; self.dim];
        for (bi, gi) in b.iter_mut().zip(gradient) {
            *bi = -gi;
        }
        // One solve, not refined: the residual of the unscaled system is at its round-off
        // floor already (GMRES, tried, estimated 1e-13 while the recomputed residual stayed
        // at 1e-6 of |b| on the saddle and 6e-4 to 4e-2 on the hat), so a correction
        // computed from it only adds noise. With one such refinement step the hat took 47
        // Gauss-Newton steps; without, 35.
        let z = self.solve_reduced(&b);
        let mu = &z[m..];
        let h = self.hessian.as_ref().expect("factorized before solving");
        let mut h_mu = vec![0.0; mu.len()];
        for (r, c, v) in crate::numerics::entries(h) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::from_triplets;
    use nalgebra::{DMatrix, DVector};

    /// A symmetric positive definite H coupling each coordinate to those `band` apart and to
    /// a far one (so the fill-reducing order is not the identity), C coupling coordinate
    /// pairs to parameters, R a tridiagonal SPD matrix; `scale` varies the values only.
    fn system(nf: usize, m: usize, band: usize, scale: f64) -> [SparseMatrix; 3] {
        let mut h = Vec::new();
        for i in 0..nf {
            h.push((i, i, 4.0 * scale + i as f64 * 0.01));
            for j in [i + band, (i * 7 + 3) % nf] {
                if j < nf && j != i {
                    let v = -0.3 * scale / (1.0 + (i + j) as f64 * 0.05);
                    h.push((i, j, v));
                    h.push((j, i, v));
                }
            }
        }
        let mut c = Vec::new();
        for p in 0..m {
            c.push(((3 * p) % nf, p, 0.7 * scale));
            c.push(((3 * p + 5) % nf, p, -0.4));
        }
        let mut r = Vec::new();
        for p in 0..m {
            r.push((p, p, 2.0 + 0.1 * p as f64));
            if p + 1 < m {
                r.push((p, p + 1, -0.5));
                r.push((p + 1, p, -0.5));
            }
        }
        [
            from_triplets(nf, nf, &h),
            from_triplets(nf, m, &c),
            from_triplets(m, m, &r),
        ]
    }

    /// Dense solution of `[[2M, 0, H], [0, R, Cᵀ], [H, C, 0]] [Δx; Δθ; μ] = [0; −g; 0]`.
    fn dense_reference(
        two_mass: &[f64],
        [h, c, r]: &[SparseMatrix; 3],
        g: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let (nf, m) = (h.nrows(), r.nrows());
        let mut k = DMatrix::<f64>::zeros(2 * nf + m, 2 * nf + m);
        for (i, w) in two_mass.iter().enumerate() {
            k[(i, i)] = *w;
        }
        for (i, j, v) in crate::numerics::entries(h) {
            k[(i, nf + m + j)] += v;
            k[(nf + m + i, j)] += v;
        }
        for (i, j, v) in crate::numerics::entries(r) {
            k[(nf + i, nf + j)] += v;
        }
        for (i, p, v) in crate::numerics::entries(c) {
            k[(nf + m + i, nf + p)] += v;
            k[(nf + p, nf + m + i)] += v;
        }
        let mut rhs = DVector::<f64>::zeros(2 * nf + m);
        for (p, gp) in g.iter().enumerate() {
            rhs[nf + p] = -gp;
        }
        let z = k.lu().solve(&rhs).expect("nonsingular reference");
        (
            z.rows(0, nf).iter().copied().collect(),
            z.rows(nf, m).iter().copied().collect(),
        )
    }

    #[test]
    fn reused_and_rebuilt_structures_solve_the_full_kkt_system() {
        let (nf, m) = (40, 9);
        let two_mass: Vec<f64> = (0..nf).map(|i| 0.5 + 0.02 * i as f64).collect();
        let g: Vec<f64> = (0..m).map(|p| (p as f64 * 0.9).sin() + 0.2).collect();
        let mut solver = KktSolver::default();
        // Same pattern with new values (the structure is reused), then a new pattern.
        for (band, scale) in [(1, 1.0), (1, 2.5), (3, 1.0)] {
            let sys = system(nf, m, band, scale);
            let [h, c, r] = &sys;
            solver.factorize(&two_mass, r, h, c).unwrap();
            let solution = solver.solve(&g);
            let (dx, dtheta) = dense_reference(&two_mass, &sys, &g);
            for (a, b) in solution.dtheta.iter().zip(&dtheta) {
                assert!((a - b).abs() < 1e-10 * (1.0 + b.abs()), "Δθ {a} vs {b}");
            }
            for (a, b) in solution.dx_free.iter().zip(&dx) {
                assert!((a - b).abs() < 1e-10 * (1.0 + b.abs()), "Δx {a} vs {b}");
            }
        }
        let order = &solver.structure.as_ref().unwrap().old_of_new;
        assert!(
            order.iter().enumerate().any(|(k, &old)| k != old),
            "the test system should not be in its fill-reducing order already"
        );
    }
}
