//! Sparse matrices in compressed columns: triplet assembly and products.

use faer::sparse::{SparseColMat, Triplet};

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
