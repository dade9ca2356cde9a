//! Sparse linear algebra shared by the solvers: triplet assembly, products, and faer
//! factorizations that keep their symbolic analysis across numeric refactorizations (the
//! sparsity of a Hessian or a KKT matrix is fixed for a given mesh, only values change).

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, Lu, SymbolicLlt, SymbolicLu};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};

/// Sparse matrix type used across the crate.
pub type SparseMatrix = SparseColMat<usize, f64>;

/// Builds an `nrows × ncols` matrix from (row, col, value) entries; duplicates are summed.
pub fn from_triplets(nrows: usize, ncols: usize, entries: &[(usize, usize, f64)]) -> SparseMatrix {
    let triplets: Vec<Triplet<usize, usize, f64>> = entries
        .iter()
        .map(|&(r, c, v)| Triplet::new(r, c, v))
        .collect();
    SparseColMat::try_new_from_triplets(nrows, ncols, &triplets)
        .expect("triplet indices are in range")
}

/// Iterates the stored entries of `m` as (row, col, value).
pub fn entries(m: &SparseMatrix) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
    m.triplet_iter().map(|t| (t.row, t.col, *t.val))
}

/// y = A·x.
pub fn mul_vec(a: &SparseMatrix, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; a.nrows()];
    for (r, c, v) in entries(a) {
        y[r] += v * x[c];
    }
    y
}

/// y = S·v for a symmetric S stored as its lower triangle in compressed columns
/// (`col_ptr`, `row_idx`, `values`), as the sparse LDLᵀ/LLᵀ factorizations read it.
pub fn mul_symmetric_lower(
    col_ptr: &[usize],
    row_idx: &[usize],
    values: &[f64],
    v: &[f64],
) -> Vec<f64> {
    let mut y = vec![0.0; v.len()];
    for j in 0..col_ptr.len() - 1 {
        for p in col_ptr[j]..col_ptr[j + 1] {
            let (i, a) = (row_idx[p], values[p]);
            y[i] += a * v[j];
            if i != j {
                y[j] += a * v[i];
            }
        }
    }
    y
}

/// y = Aᵀ·x.
pub fn mul_transpose_vec(a: &SparseMatrix, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; a.ncols()];
    for (r, c, v) in entries(a) {
        y[c] += v * x[r];
    }
    y
}

/// Dot product.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Anderson mixing coefficients γ = argmin |r − Σ γ_i Δr_i| (in the norm weighted by
/// `weights`, or the Euclidean one), by the normal equations with a Tikhonov term of 1e-10
/// times the largest Gram diagonal: the differences become nearly dependent as a fixed-point
/// iteration converges. None when the system is degenerate or the result is not finite.
pub fn anderson_coefficients(
    differences: &[&[f64]],
    residual: &[f64],
    weights: Option<&[f64]>,
) -> Option<Vec<f64>> {
    let inner = |a: &[f64], b: &[f64]| -> f64 {
        match weights {
            Some(w) => a.iter().zip(b).zip(w).map(|((x, y), m)| x * y * m).sum(),
            None => dot(a, b),
        }
    };
    let m = differences.len();
    let gram = nalgebra::DMatrix::from_fn(m, m, |i, j| inner(differences[i], differences[j]));
    let scale = (0..m).map(|i| gram[(i, i)]).fold(0.0, f64::max);
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let regularized = gram + nalgebra::DMatrix::identity(m, m) * (1e-10 * scale);
    let right = nalgebra::DVector::from_fn(m, |i, _| inner(differences[i], residual));
    let gamma = regularized.cholesky()?.solve(&right);
    gamma
        .iter()
        .all(|g| g.is_finite())
        .then(|| gamma.iter().copied().collect())
}

fn column(values: &[f64]) -> Mat<f64> {
    Mat::from_fn(values.len(), 1, |i, _| values[i])
}

fn to_vec(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows()).map(|i| m[(i, 0)]).collect()
}

/// A symbolic analysis kept with the sparsity pattern it was computed for, so that it is
/// reused exactly when a new matrix has the same pattern (not merely the same size).
struct SymbolicCache<S> {
    entry: Option<(S, Vec<usize>, Vec<usize>)>,
}

impl<S> Default for SymbolicCache<S> {
    fn default() -> Self {
        SymbolicCache { entry: None }
    }
}

impl<S: Clone> SymbolicCache<S> {
    /// The analysis of `a`'s pattern, computed by `analyze` only when the pattern changed.
    fn get_or_analyze(
        &mut self,
        a: &SparseMatrix,
        analyze: impl FnOnce() -> Option<S>,
    ) -> Option<S> {
        let (col_ptr, row_idx) = (a.symbolic().col_ptr(), a.symbolic().row_idx());
        let same = matches!(&self.entry, Some((_, c, r)) if c == col_ptr && r == row_idx);
        if !same {
            self.entry = Some((analyze()?, col_ptr.to_vec(), row_idx.to_vec()));
        }
        self.entry.as_ref().map(|(s, _, _)| s.clone())
    }
}

/// Solves with a factorization that `factorize` must have produced.
fn solve_with<F: Solve<f64>>(factor: Option<&F>, rhs: &[f64]) -> Vec<f64> {
    let factor = factor.expect("factorize succeeded before solve");
    to_vec(&factor.solve(column(rhs)))
}

/// Cholesky (LLᵀ) solver of symmetric positive definite systems that computes the symbolic
/// analysis once and refactorizes numerically for every new matrix of the same pattern.
#[derive(Default)]
pub struct CholeskySolver {
    symbolic: SymbolicCache<SymbolicLlt<usize>>,
    factor: Option<Llt<usize, f64>>,
}

impl CholeskySolver {
    /// Factorizes `a` (full symmetric storage; the lower triangle is read). Returns false if
    /// the matrix is not numerically positive definite.
    pub fn factorize(&mut self, a: &SparseMatrix) -> bool {
        let symbolic = self
            .symbolic
            .get_or_analyze(a, || SymbolicLlt::try_new(a.symbolic(), Side::Lower).ok());
        self.factor =
            symbolic.and_then(|s| Llt::try_new_with_symbolic(s, a.as_ref(), Side::Lower).ok());
        self.factor.is_some()
    }

    /// Solves with the last successful factorization.
    pub fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        solve_with(self.factor.as_ref(), rhs)
    }
}

/// LU solver of general (e.g. symmetric indefinite KKT) systems with symbolic reuse.
#[derive(Default)]
pub struct LuSolver {
    symbolic: SymbolicCache<SymbolicLu<usize>>,
    factor: Option<Lu<usize, f64>>,
}

impl LuSolver {
    /// Factorizes `a`; false if it is singular.
    pub fn factorize(&mut self, a: &SparseMatrix) -> bool {
        let symbolic = self
            .symbolic
            .get_or_analyze(a, || SymbolicLu::try_new(a.symbolic()).ok());
        self.factor = symbolic.and_then(|s| Lu::try_new_with_symbolic(s, a.as_ref()).ok());
        self.factor.is_some()
    }

    /// Solves with the last successful factorization.
    pub fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        solve_with(self.factor.as_ref(), rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_and_lu_solve_small_systems_and_refactorize() {
        // Tridiagonal SPD matrix.
        let n = 6;
        let mut e = Vec::new();
        for i in 0..n {
            e.push((i, i, 4.0));
            if i + 1 < n {
                e.push((i, i + 1, -1.0));
                e.push((i + 1, i, -1.0));
            }
        }
        let a = from_triplets(n, n, &e);
        let x: Vec<f64> = (0..n).map(|i| i as f64 - 2.5).collect();
        let b = mul_vec(&a, &x);
        let mut chol = CholeskySolver::default();
        assert!(chol.factorize(&a));
        let got = chol.solve(&b);
        assert!(got.iter().zip(&x).all(|(g, w)| (g - w).abs() < 1e-12));
        // Same pattern, new values: reuses the symbolic analysis.
        let a2 = from_triplets(
            n,
            n,
            &e.iter()
                .map(|&(r, c, v)| (r, c, 2.0 * v))
                .collect::<Vec<_>>(),
        );
        assert!(chol.factorize(&a2));
        let got = chol.solve(&mul_vec(&a2, &x));
        assert!(got.iter().zip(&x).all(|(g, w)| (g - w).abs() < 1e-12));
        // Indefinite: Cholesky refuses, LU solves.
        let ind = from_triplets(2, 2, &[(0, 0, 1.0), (0, 1, 2.0), (1, 0, 2.0), (1, 1, 1.0)]);
        assert!(!chol.factorize(&ind));
        let mut lu = LuSolver::default();
        assert!(lu.factorize(&ind));
        let got = lu.solve(&[3.0, 3.0]);
        assert!((got[0] - 1.0).abs() < 1e-12 && (got[1] - 1.0).abs() < 1e-12);
        assert_eq!(mul_transpose_vec(&ind, &[1.0, 0.0]), vec![1.0, 2.0]);
    }
}
