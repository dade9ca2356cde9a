//! Sparse symmetric systems of the flattening (METHOD.md §2): a fixed lower-triangular
//! pattern over the free unknowns, built once from the elements' variable lists, so that the
//! Tutte/ARAP Laplacians and the Newton Hessians of the smoothing step are assembled into a
//! value array and Cholesky-factorized with one reused symbolic analysis (faer).

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Mat, Side};

/// A symmetric sparsity pattern (lower triangle, CSC) over free unknowns, with for every
/// element the value slot of each of its local (row, column) pairs.
#[derive(Debug, Clone)]
pub struct SymmetricPattern {
    symbolic: SymbolicSparseColMat<usize>,
    cholesky_symbolic: SymbolicLlt<usize>,
    /// Per element, `local_len²` slots row-major; `usize::MAX` when the pair is dropped
    /// (a pinned unknown, or the upper-triangle twin of a kept pair).
    slots: Vec<usize>,
    element_offsets: Vec<usize>,
    diagonal_slots: Vec<usize>,
}

/// Marks a dropped slot.
const DROPPED: usize = usize::MAX;

impl SymmetricPattern {
    /// Builds the pattern. `free_index[u]` is the free position of global unknown `u` (None
    /// when pinned); `elements` lists each element's global unknowns (repeats are allowed:
    /// their contributions add up).
    pub fn new(free_index: &[Option<usize>], elements: &[Vec<usize>]) -> Result<Self, String> {
        let n = free_index.iter().flatten().count();
        let mut columns: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (c, column) in columns.iter_mut().enumerate() {
            column.push(c);
        }
        for element in elements {
            for &ga in element {
                for &gb in element {
                    if let (Some(r), Some(c)) = (free_index[ga], free_index[gb]) {
                        if r > c {
                            columns[c].push(r);
                        }
                    }
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for column in &mut columns {
            column.sort_unstable();
            column.dedup();
            row_idx.extend_from_slice(column);
            col_ptr.push(row_idx.len());
        }
        let slot_of = |r: usize, c: usize| -> usize {
            let rows = &row_idx[col_ptr[c]..col_ptr[c + 1]];
            col_ptr[c] + rows.binary_search(&r).unwrap_or(0)
        };
        let mut slots = Vec::new();
        let mut element_offsets = Vec::with_capacity(elements.len() + 1);
        element_offsets.push(0);
        for element in elements {
            for &ga in element {
                for &gb in element {
                    let slot = match (free_index[ga], free_index[gb]) {
                        (Some(r), Some(c)) if r >= c => slot_of(r, c),
                        _ => DROPPED,
                    };
                    slots.push(slot);
                }
            }
            element_offsets.push(slots.len());
        }
        let diagonal_slots = (0..n).map(|c| col_ptr[c]).collect();
        let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let cholesky_symbolic = SymbolicLlt::try_new(symbolic.as_ref(), Side::Lower)
            .map_err(|e| format!("symbolic Cholesky failed: {e:?}"))?;
        Ok(SymmetricPattern {
            symbolic,
            cholesky_symbolic,
            slots,
            element_offsets,
            diagonal_slots,
        })
    }

    /// Number of free unknowns.
    pub fn dimension(&self) -> usize {
        self.diagonal_slots.len()
    }

    /// A zeroed value array for this pattern.
    pub fn zero_values(&self) -> Vec<f64> {
        vec![0.0; self.symbolic.row_idx().len()]
    }

    /// Adds element `e`'s dense local matrix (row-major, `local_len²` entries) to `values`.
    pub fn add_element(&self, values: &mut [f64], e: usize, local: &[f64]) {
        let slots = &self.slots[self.element_offsets[e]..self.element_offsets[e + 1]];
        for (&slot, &v) in slots.iter().zip(local) {
            if slot != DROPPED {
                values[slot] += v;
            }
        }
    }

    /// Adds `shift` to every diagonal entry of `values`.
    pub fn shift_diagonal(&self, values: &mut [f64], shift: f64) {
        for &s in &self.diagonal_slots {
            values[s] += shift;
        }
    }

    /// Mean diagonal entry of `values` (a scale for regularization shifts).
    pub fn mean_diagonal(&self, values: &[f64]) -> f64 {
        let n = self.diagonal_slots.len().max(1);
        self.diagonal_slots.iter().map(|&s| values[s]).sum::<f64>() / n as f64
    }

    /// Cholesky factorization of the matrix with these `values`, reusing the symbolic
    /// analysis. Fails when the matrix is not numerically positive definite.
    pub fn factorize(&self, values: &[f64]) -> Result<Factor, String> {
        let matrix = SparseColMatRef::new(self.symbolic.as_ref(), values);
        Llt::try_new_with_symbolic(self.cholesky_symbolic.clone(), matrix, Side::Lower)
            .map(|llt| Factor { llt })
            .map_err(|e| format!("Cholesky factorization failed: {e:?}"))
    }
}

/// A numeric Cholesky factor.
#[derive(Debug)]
pub struct Factor {
    llt: Llt<usize, f64>,
}

impl Factor {
    /// Solves in place for every column of `rhs` (independent right-hand sides).
    pub fn solve_in_place(&self, rhs: &mut Mat<f64>) {
        self.llt.solve_in_place(rhs.as_mut());
    }

    /// Solves one right-hand side.
    pub fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        let mut b = Mat::from_fn(rhs.len(), 1, |i, _| rhs[i]);
        self.solve_in_place(&mut b);
        (0..rhs.len()).map(|i| b[(i, 0)]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assembled_system_solves_a_small_chain() {
        // Three unknowns, the first pinned; elements are springs (1,−1;−1,1) on (0,1), (1,2).
        let free = [None, Some(0), Some(1)];
        let elements = vec![vec![0, 1], vec![1, 2]];
        let pattern = SymmetricPattern::new(&free, &elements).unwrap();
        let mut values = pattern.zero_values();
        for e in 0..2 {
            pattern.add_element(&mut values, e, &[1.0, -1.0, -1.0, 1.0]);
        }
        let factor = pattern.factorize(&values).unwrap();
        // K = [[2, −1], [−1, 1]]; K x = (1, 1) gives x = (2, 3).
        let x = factor.solve(&[1.0, 1.0]);
        assert!((x[0] - 2.0).abs() < 1e-12 && (x[1] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn indefinite_matrix_is_rejected() {
        let free = [Some(0), Some(1)];
        let pattern = SymmetricPattern::new(&free, &[vec![0, 1]]).unwrap();
        let mut values = pattern.zero_values();
        pattern.add_element(&mut values, 0, &[1.0, 2.0, 2.0, 1.0]);
        assert!(pattern.factorize(&values).is_err());
    }
}
