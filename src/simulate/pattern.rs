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
        }
        let (col_ptr, row_idx) = compress(columns);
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

/// Compressed columns (column starts, rows) from each column's rows, sorted and deduplicated.
fn compress(mut columns: Vec<Vec<usize>>) -> (Vec<usize>, Vec<usize>) {
    let mut col_ptr = Vec::with_capacity(columns.len() + 1);
    col_ptr.push(0);
    let mut row_idx = Vec::new();
    for rows in &mut columns {
        rows.sort_unstable();
        rows.dedup();
        row_idx.extend_from_slice(rows);
        col_ptr.push(row_idx.len());
    }
    (col_ptr, row_idx)
}

/// Full symmetric storage of a lower-triangular [`Pattern`]: for each stored entry of the full
/// matrix, the index of its value among the lower triangle's.
#[derive(Debug, Clone)]
pub struct SymmetricExpansion {
    /// Column starts of the full matrix.
    pub col_ptr: Vec<usize>,
    /// Rows of the full matrix, sorted within each column.
    pub row_idx: Vec<usize>,
    /// Index into the lower triangle's values of each full entry.
    source: Vec<usize>,
}

impl SymmetricExpansion {
    /// Expands `lower` (a pattern built with `lower_only`) to both triangles.
    pub fn of_lower(lower: &Pattern) -> Self {
        let dim = lower.dim;
        let mut counts = vec![0usize; dim + 1];
        for col in 0..dim {
            for &row in &lower.row_idx[lower.col_ptr[col]..lower.col_ptr[col + 1]] {
                counts[col + 1] += 1;
                if row != col {
                    counts[row + 1] += 1;
                }
            }
        }
        for j in 0..dim {
            counts[j + 1] += counts[j];
        }
        let col_ptr = counts;
        let mut next = col_ptr.clone();
        let total = col_ptr[dim];
        let mut row_idx = vec![0; total];
        let mut source = vec![0; total];
        // Upper entries of column c are (r < c), the mirrors of lower entries (c, r) of the
        // columns r < c; visiting columns in order writes each full column sorted: first its
        // upper part (rows r < c, increasing r), then its own lower part.
        for col in 0..dim {
            for p in lower.col_ptr[col]..lower.col_ptr[col + 1] {
                let row = lower.row_idx[p];
                if row != col {
                    // Mirror (col, row) into column `row`.
                    row_idx[next[row]] = col;
                    source[next[row]] = p;
                    next[row] += 1;
                }
            }
            for p in lower.col_ptr[col]..lower.col_ptr[col + 1] {
                row_idx[next[col]] = lower.row_idx[p];
                source[next[col]] = p;
                next[col] += 1;
            }
        }
        SymmetricExpansion {
            col_ptr,
            row_idx,
            source,
        }
    }

    /// Full values from the lower triangle's `lower_values`.
    pub fn values(&self, lower_values: &[f64]) -> Vec<f64> {
        self.source.iter().map(|&p| lower_values[p]).collect()
    }
}

/// Sparsity pattern of a mixed matrix whose column for vertex v sums, over the faces around
/// v, a stencil vector of the face (rows: stencil unknowns) times a weight per corner: the
/// shape of ∂²W/∂x∂θ2 when θ2 enters a face through its corners. Per face, where each
/// (stencil slot, corner) entry lands.
#[derive(Debug, Clone)]
pub struct MixedPattern {
    /// Number of rows (unknowns).
    pub rows: usize,
    /// Number of columns (vertices).
    pub cols: usize,
    /// Column starts (`cols + 1`).
    pub col_ptr: Vec<usize>,
    /// Row of each stored value, sorted within each column.
    pub row_idx: Vec<usize>,
    /// Per face, slot-major over (stencil slot, corner): index into the values or
    /// [`NOT_STORED`].
    scatter: Vec<[u32; STENCIL_DOFS * 3]>,
}

impl MixedPattern {
    /// Builds the pattern for faces with stencil unknowns `stencil_dofs[f]` (`None`: absent
    /// or fixed) and corner vertices `corners[f]`.
    pub fn build(
        rows: usize,
        cols: usize,
        stencil_dofs: &[[Option<usize>; STENCIL_DOFS]],
        corners: &[[usize; 3]],
    ) -> Self {
        let mut columns: Vec<Vec<usize>> = vec![Vec::new(); cols];
        for (dofs, face) in stencil_dofs.iter().zip(corners) {
            for &v in face {
                columns[v].extend(dofs.iter().flatten());
            }
        }
        let (col_ptr, row_idx) = compress(columns);
        let scatter = stencil_dofs
            .iter()
            .zip(corners)
            .map(|(dofs, face)| {
                let mut map = [NOT_STORED; STENCIL_DOFS * 3];
                for (a, row) in dofs.iter().enumerate() {
                    let Some(row) = row else { continue };
                    for (k, &v) in face.iter().enumerate() {
                        let rows = &row_idx[col_ptr[v]..col_ptr[v + 1]];
                        let at = rows.binary_search(row).expect("entry is in the pattern");
                        map[3 * a + k] = (col_ptr[v] + at) as u32;
                    }
                }
                map
            })
            .collect();
        MixedPattern {
            rows,
            cols,
            col_ptr,
            row_idx,
            scatter,
        }
    }

    /// Number of stored values.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Adds face `f`'s entries `column[a]·weight[k]` (stencil slot a, corner k) into
    /// `values`.
    #[inline]
    pub fn scatter_add(&self, f: usize, column: &[f64], weight: [f64; 3], values: &mut [f64]) {
        for (ak, &slot) in self.scatter[f].iter().enumerate() {
            if slot != NOT_STORED {
                values[slot as usize] += column[ak / 3] * weight[ak % 3];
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

        // The expansion of the lower pattern is the full one, values mirrored.
        let expansion = SymmetricExpansion::of_lower(&p);
        assert_eq!(expansion.col_ptr, full.col_ptr);
        assert_eq!(expansion.row_idx, full.row_idx);
        let lower_values = [1.0, 2.0, 3.0, 4.0, 5.0];
        // Full: col 0 = (0,0)=1 (1,0)=2 | col 1 = (0,1)=2 (1,1)=3 (2,1)=4 | col 2 = (1,2)=4 (2,2)=5
        assert_eq!(
            expansion.values(&lower_values),
            vec![1.0, 2.0, 2.0, 3.0, 4.0, 4.0, 5.0]
        );
    }

    #[test]
    fn mixed_entries_accumulate_per_corner_vertex() {
        // Face 0: corners 0 1 2, unknowns 0 and 3 in slots 0 and 4. Face 1: corners 2 3 4,
        // unknown 3 in slot 1 (shared with face 0) and unknown 5 in slot 7.
        let mut a = [None; STENCIL_DOFS];
        a[0] = Some(0);
        a[4] = Some(3);
        let mut b = [None; STENCIL_DOFS];
        b[1] = Some(3);
        b[7] = Some(5);
        let p = MixedPattern::build(6, 5, &[a, b], &[[0, 1, 2], [2, 3, 4]]);
        assert_eq!(p.col_ptr, vec![0, 2, 4, 7, 9, 11]);
        assert_eq!(p.row_idx, vec![0, 3, 0, 3, 0, 3, 5, 3, 5, 3, 5]);
        let mut values = vec![0.0; p.nnz()];
        let mut column_a = [0.0; STENCIL_DOFS];
        column_a[0] = 1.0;
        column_a[4] = 2.0;
        let mut column_b = [0.0; STENCIL_DOFS];
        column_b[1] = 10.0;
        column_b[7] = 20.0;
        p.scatter_add(0, &column_a, [1.0, 0.5, 0.25], &mut values);
        p.scatter_add(1, &column_b, [1.0, 2.0, 3.0], &mut values);
        // Vertex 2 is corner 2 of face 0 (weight 0.25) and corner 0 of face 1 (weight 1).
        assert_eq!(
            values,
            vec![
                1.0,
                2.0,
                0.5,
                1.0,
                0.25,
                0.5 + 10.0,
                20.0,
                20.0,
                40.0,
                30.0,
                60.0
            ]
        );
    }
}
