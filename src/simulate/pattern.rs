//! Sparsity pattern of the stencil Hessians: compressed columns plus, per face, where each
//! entry of its 18×18 element matrix lands. Built once per model (or per solver) so that every
//! assembly is a plain scatter-add and the symbolic Cholesky factorization can be reused.

use super::element::STENCIL_DOFS;
use faer::sparse::SymbolicSparseColMatRef;

/// Marks an element entry that is not stored (fixed unknown, or upper triangle).
const NOT_STORED: u32 = u32::MAX;

/// Compressed-column sparsity pattern with per-face scatter maps.
#[derive(Debug, Clone)]
pub struct Pattern {
    /// Matrix size.
    pub dim: usize,
    /// Column starts (`dim + 1`).
    pub col_ptr: Vec<usize>,
    /// Row of each stored value, sorted within each column.
    pub row_idx: Vec<usize>,
    /// Per face, row-major over the 18×18 stencil matrix: index into the values, or
    /// [`NOT_STORED`].
    scatter: Vec<[u32; STENCIL_DOFS * STENCIL_DOFS]>,
    /// Value index of each diagonal entry.
    pub diagonal: Vec<usize>,
}

impl Pattern {
    /// Builds the pattern of `Σ_f` stencil matrices. `stencil_dofs[f][a]` is the global
    /// unknown of local slot `a` (`None` when absent or fixed). With `lower_only`, only
    /// entries with row ≥ column are stored (what the Cholesky reads); otherwise the full
    /// symmetric matrix.
    pub fn build(
        dim: usize,
        stencil_dofs: &[[Option<usize>; STENCIL_DOFS]],
        lower_only: bool,
    ) -> Self {
        let keep = |row: usize, col: usize| !lower_only || row >= col;
        let mut columns: Vec<Vec<usize>> = vec![Vec::new(); dim];
        for dofs in stencil_dofs {
            for &col in dofs.iter().flatten() {
                for &row in dofs.iter().flatten() {
                    if keep(row, col) {
                        columns[col].push(row);
                    }
                }
            }
        }
        // Every diagonal entry exists so that regularization can always be added.
        for (col, rows) in columns.iter_mut().enumerate() {
            rows.push(col);
            rows.sort_unstable();
            rows.dedup();
        }
        let mut col_ptr = Vec::with_capacity(dim + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::new();
        for rows in &columns {
            row_idx.extend_from_slice(rows);
            col_ptr.push(row_idx.len());
        }
        let find = |row: usize, col: usize| -> usize {
            let rows = &row_idx[col_ptr[col]..col_ptr[col + 1]];
            col_ptr[col] + rows.binary_search(&row).expect("entry is in the pattern")
        };
        let diagonal = (0..dim).map(|c| find(c, c)).collect();
        let scatter = stencil_dofs
            .iter()
            .map(|dofs| {
                let mut map = [NOT_STORED; STENCIL_DOFS * STENCIL_DOFS];
                for (a, ra) in dofs.iter().enumerate() {
                    for (b, cb) in dofs.iter().enumerate() {
                        if let (Some(row), Some(col)) = (ra, cb) {
                            if keep(*row, *col) {
                                map[a * STENCIL_DOFS + b] = find(*row, *col) as u32;
                            }
                        }
                    }
                }
                map
            })
            .collect();
        Pattern {
            dim,
            col_ptr,
            row_idx,
            scatter,
            diagonal,
        }
    }

    /// Number of stored values.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Symbolic view for faer.
    pub fn symbolic(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(self.dim, self.dim, &self.col_ptr, None, &self.row_idx)
    }

    /// Adds face `f`'s element matrix `h` (row-major access through `h(a, b)`) into `values`.
    #[inline]
    pub fn scatter_add(&self, f: usize, h: impl Fn(usize, usize) -> f64, values: &mut [f64]) {
        for (ab, &slot) in self.scatter[f].iter().enumerate() {
            if slot != NOT_STORED {
                values[slot as usize] += h(ab / STENCIL_DOFS, ab % STENCIL_DOFS);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_unknowns_accumulate_into_one_entry() {
        // Two "faces" sharing unknown 1; slots beyond the first two are absent.
        let mut a = [None; STENCIL_DOFS];
        a[0] = Some(0);
        a[1] = Some(1);
        let mut b = [None; STENCIL_DOFS];
        b[0] = Some(1);
        b[1] = Some(2);
        // A duplicated unknown in one stencil (two slots, same vertex) must sum too.
        b[2] = Some(2);
        let p = Pattern::build(3, &[a, b], true);
        assert_eq!(p.col_ptr, vec![0, 2, 4, 5]);
        let mut values = vec![0.0; p.nnz()];
        p.scatter_add(0, |_, _| 1.0, &mut values);
        p.scatter_add(1, |_, _| 1.0, &mut values);
        // Lower triangle: (0,0)=1 (1,0)=1 | (1,1)=2 (2,1)=2 | (2,2)=4
        assert_eq!(values, vec![1.0, 1.0, 2.0, 2.0, 4.0]);
        let full = Pattern::build(3, &[a, b], false);
        assert_eq!(full.nnz(), 7);
    }
}
