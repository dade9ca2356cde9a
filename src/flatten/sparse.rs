//! Sparse symmetric systems of the flattening (METHOD.md §2): a fixed lower-triangular
//! pattern over the free unknowns, built once from the elements' variable lists, so that the
//! Tutte/ARAP Laplacians and the Newton Hessians of the smoothing step are assembled into a
//! value array and Cholesky-factorized with one reused symbolic analysis (faer). The numeric
//! factor keeps its value and workspace buffers, so refactorizing a Newton matrix of the same
//! pattern allocates nothing.

use std::sync::Arc;

use crate::numerics::FreeDofs;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

/// A symmetric sparsity pattern (lower triangle, CSC) over free unknowns, with for every
/// element the value slot of each of its local (row, column) pairs.
#[derive(Debug, Clone)]
pub struct SymmetricPattern {
    symbolic: SymbolicSparseColMat<usize>,
    cholesky_symbolic: Arc<SymbolicCholesky<usize>>,
    /// Per element, `local_len²` slots row-major; `usize::MAX` when the pair is dropped
    /// (a pinned unknown, or the upper-triangle twin of a kept pair).
    slots: Vec<usize>,
    element_offsets: Vec<usize>,
    diagonal_slots: Vec<usize>,
}

/// Which Cholesky variant a pattern uses. faer's flop heuristic picks simplicial for these
/// mesh matrices, but on the Newton Hessians (a few thousand unknowns, 2D fill) supernodal
/// factorizes about 1.5× faster; simplicial solves faster, which is what the local/global
/// iterations (one factorization, hundreds of solves) need.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CholeskyVariant {
    /// Column by column: cheapest solves.
    Simplicial,
    /// Dense blocks: cheapest refactorizations.
    Supernodal,
}

/// Marks a dropped slot.
const DROPPED: usize = usize::MAX;

/// Systems up to this many unknowns are factorized and solved on one thread: the work is a
/// few hundred microseconds, less than waking a second thread on a shared machine.
const SEQUENTIAL_UP_TO: usize = 20_000;

impl SymmetricPattern {
    /// Builds the pattern over the free unknowns of `free`; `elements` lists each element's global unknowns (repeats are allowed:
    /// their contributions add up).
    pub fn new(free: &FreeDofs, elements: &[Vec<usize>]) -> Result<Self, String> {
        Self::with_variant(free, elements, CholeskyVariant::Supernodal)
    }

    /// [`Self::new`] with the factorization variant chosen by the caller.
    pub fn with_variant(
        free: &FreeDofs,
        elements: &[Vec<usize>],
        variant: CholeskyVariant,
    ) -> Result<Self, String> {
        let free_index = free.as_slice();
        let n = free.count();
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
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: match variant {
                CholeskyVariant::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
                CholeskyVariant::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
            },
            ..Default::default()
        };
        let cholesky_symbolic = factorize_symbolic_cholesky(
            symbolic.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            params,
        )
        .map_err(|e| format!("symbolic Cholesky failed: {e:?}"))?;
        Ok(SymmetricPattern {
            symbolic,
            cholesky_symbolic: Arc::new(cholesky_symbolic),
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

    /// The value slots of element `e`'s local matrix (row-major, `local_len²` entries;
    /// [`usize::MAX`] marks a dropped pair).
    pub fn element_slots(&self, e: usize) -> &[usize] {
        &self.slots[self.element_offsets[e]..self.element_offsets[e + 1]]
    }

    /// Adds element `e`'s dense local matrix (row-major, `local_len²` entries) to `values`.
    pub fn add_element(&self, values: &mut [f64], e: usize, local: &[f64]) {
        for (&slot, &v) in self.element_slots(e).iter().zip(local) {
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

    /// A numeric factor for this pattern (not yet factorized): its buffers are allocated
    /// once and reused by every [`Factor::refactorize`].
    pub fn new_factor(&self) -> Result<Factor, String> {
        let symbolic = Arc::clone(&self.cholesky_symbolic);
        let n = self.dimension();
        let par = if n <= SEQUENTIAL_UP_TO {
            Par::Seq
        } else {
            faer::get_global_parallelism()
        };
        let factor_req = symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default());
        // Up to two right-hand sides (the two plate coordinates).
        let solve_req = symbolic.solve_in_place_scratch::<f64>(2, par);
        let stack = MemBuffer::try_new(factor_req.or(solve_req))
            .map_err(|_| "out of memory for the Cholesky workspace".to_string())?;
        Ok(Factor {
            l_values: vec![0.0; symbolic.len_val()],
            symbolic,
            matrix_symbolic: self.symbolic.clone(),
            stack,
            par,
            valid: false,
        })
    }

    /// Cholesky factorization of the matrix with these `values`, reusing the symbolic
    /// analysis. Fails when the matrix is not numerically positive definite.
    pub fn factorize(&self, values: &[f64]) -> Result<Factor, String> {
        let mut factor = self.new_factor()?;
        factor.refactorize(values)?;
        Ok(factor)
    }
}

/// A numeric Cholesky factor with its reusable buffers.
pub struct Factor {
    symbolic: Arc<SymbolicCholesky<usize>>,
    matrix_symbolic: SymbolicSparseColMat<usize>,
    l_values: Vec<f64>,
    stack: MemBuffer,
    par: Par,
    /// False until a factorization succeeded (and after one failed).
    valid: bool,
}

impl std::fmt::Debug for Factor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Factor")
            .field("dimension", &self.symbolic.nrows())
            .field("factor_values", &self.l_values.len())
            .field("valid", &self.valid)
            .finish()
    }
}

impl Factor {
    /// Factorizes the matrix with `values` (in the pattern this factor was made for) in
    /// place. Fails when the matrix is not numerically positive definite; the factor is then
    /// unusable until a later call succeeds.
    pub fn refactorize(&mut self, values: &[f64]) -> Result<(), String> {
        self.valid = false;
        let matrix = SparseColMatRef::new(self.matrix_symbolic.as_ref(), values);
        self.symbolic
            .factorize_numeric_llt(
                &mut self.l_values,
                matrix,
                Side::Lower,
                LltRegularization::default(),
                self.par,
                MemStack::new(&mut self.stack),
                Default::default(),
            )
            .map_err(|e| format!("Cholesky factorization failed: {e:?}"))?;
        self.valid = true;
        Ok(())
    }

    /// Solves in place for every column of `rhs` (independent right-hand sides, at most
    /// two).
    pub fn solve_in_place(&mut self, rhs: MatMut<'_, f64>) {
        assert!(self.valid, "solve with a failed Cholesky factor");
        LltRef::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
            Conj::No,
            rhs,
            self.par,
            MemStack::new(&mut self.stack),
        );
    }

    /// Solves one right-hand side in place.
    pub fn solve_slice_in_place(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        self.solve_in_place(faer::MatMut::from_column_major_slice_mut(rhs, n, 1));
    }

    /// Solves one right-hand side.
    #[cfg(test)]
    pub fn solve(&mut self, rhs: &[f64]) -> Vec<f64> {
        let mut b = rhs.to_vec();
        self.solve_slice_in_place(&mut b);
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assembled_system_solves_a_small_chain() {
        // Three unknowns, the first pinned; elements are springs (1,−1;−1,1) on (0,1), (1,2).
        let free = FreeDofs::all_but(3, &[0]);
        let elements = vec![vec![0, 1], vec![1, 2]];
        let pattern = SymmetricPattern::new(&free, &elements).unwrap();
        let mut values = pattern.zero_values();
        for e in 0..2 {
            pattern.add_element(&mut values, e, &[1.0, -1.0, -1.0, 1.0]);
        }
        let mut factor = pattern.factorize(&values).unwrap();
        // K = [[2, −1], [−1, 1]]; K x = (1, 1) gives x = (2, 3).
        let x = factor.solve(&[1.0, 1.0]);
        assert!((x[0] - 2.0).abs() < 1e-12 && (x[1] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn indefinite_matrix_is_rejected() {
        let free = FreeDofs::all_but(2, &[]);
        let pattern = SymmetricPattern::new(&free, &[vec![0, 1]]).unwrap();
        let mut values = pattern.zero_values();
        pattern.add_element(&mut values, 0, &[1.0, 2.0, 2.0, 1.0]);
        assert!(pattern.factorize(&values).is_err());
    }
}
