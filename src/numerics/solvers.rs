//! Factorizations of matrices in full storage ([`SparseMatrix`]) that keep their symbolic
//! analysis while the sparsity pattern stays the same: Cholesky for positive definite
//! systems, LU for the general (singular or indefinite) fallbacks.

use super::sparse::SparseMatrix;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, Lu, SymbolicLlt, SymbolicLu};
use faer::{Mat, Side};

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
    use crate::numerics::sparse::{from_triplets, mul_transpose_vec, mul_vec};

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
