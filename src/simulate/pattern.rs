//! Sparsity pattern of the mixed Hessian ∂²W/∂x∂θ2: compressed columns (one per vertex)
//! plus, per face, where each (stencil slot, corner) entry lands. The symmetric Hessian
//! patterns are [`crate::numerics::SymmetricPattern`]s.

use super::element::STENCIL_DOFS;
use crate::numerics::compress;

/// Marks an element entry that is not stored (fixed unknown).
const NOT_STORED: u32 = u32::MAX;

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
