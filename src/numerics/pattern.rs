//! Symmetric sparsity patterns assembled element by element: compressed columns plus, per
//! element, the value slot of each entry of its dense local matrix, so that every assembly
//! is a scatter-add into one value array whose pattern (and so whose symbolic factorization)
//! never changes.

use faer::sparse::SymbolicSparseColMatRef;

/// Marks an element entry that is not stored (an absent or fixed unknown, or the upper
/// twin of a lower-triangle entry).
const NOT_STORED: u32 = u32::MAX;

/// Which entries a [`SymmetricPattern`] stores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// Rows ≥ columns only: what the Cholesky and LDLᵀ factorizations read.
    Lower,
    /// Both triangles.
    Full,
}

/// A `dim × dim` symmetric pattern in compressed columns (rows sorted within each column,
/// every diagonal entry present so that a shift can always be added), with per-element
/// scatter maps.
#[derive(Debug, Clone)]
pub struct SymmetricPattern {
    dim: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    diagonal: Vec<usize>,
    /// Per element, `len²` slots row-major over its local matrix, or [`NOT_STORED`].
    slots: Vec<u32>,
    element_offsets: Vec<usize>,
}

impl SymmetricPattern {
    /// The pattern of `Σ_e` element matrices. Element `e`'s local unknown `a` is the row and
    /// column `elements[e][a]` (`None`: absent or fixed, its entries are dropped); repeated
    /// unknowns in one element add up. Panics if an unknown is `≥ dim` or the pattern has
    /// more than `u32::MAX` entries.
    pub fn new<E: AsRef<[Option<usize>]>>(dim: usize, elements: &[E], storage: Storage) -> Self {
        let keep = |row: usize, col: usize| storage == Storage::Full || row >= col;
        let mut columns: Vec<Vec<usize>> = (0..dim).map(|c| vec![c]).collect();
        for element in elements {
            let unknowns = element.as_ref();
            for &col in unknowns.iter().flatten() {
                for &row in unknowns.iter().flatten() {
                    if keep(row, col) {
                        columns[col].push(row);
                    }
                }
            }
        }
        let (col_ptr, row_idx) = compress(columns);
        let find = |row: usize, col: usize| -> usize {
            let rows = &row_idx[col_ptr[col]..col_ptr[col + 1]];
            col_ptr[col] + rows.binary_search(&row).expect("entry is in the pattern")
        };
        let diagonal = (0..dim).map(|c| find(c, c)).collect();
        let mut slots = Vec::new();
        let mut element_offsets = Vec::with_capacity(elements.len() + 1);
        element_offsets.push(0);
        for element in elements {
            let unknowns = element.as_ref();
            for ra in unknowns {
                for cb in unknowns {
                    slots.push(match (ra, cb) {
                        (Some(r), Some(c)) if keep(*r, *c) => {
                            u32::try_from(find(*r, *c)).expect("pattern fits u32 slots")
                        }
                        _ => NOT_STORED,
                    });
                }
            }
            element_offsets.push(slots.len());
        }
        SymmetricPattern {
            dim,
            col_ptr,
            row_idx,
            diagonal,
            slots,
            element_offsets,
        }
    }

    /// Matrix size.
    pub fn dimension(&self) -> usize {
        self.dim
    }

    /// Number of stored values.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Column starts (`dimension + 1`).
    pub fn col_ptr(&self) -> &[usize] {
        &self.col_ptr
    }

    /// Row of each stored value.
    pub fn row_idx(&self) -> &[usize] {
        &self.row_idx
    }

    /// Value index of each diagonal entry.
    pub fn diagonal(&self) -> &[usize] {
        &self.diagonal
    }

    /// Symbolic view for faer.
    pub fn symbolic(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(self.dim, self.dim, &self.col_ptr, None, &self.row_idx)
    }

    /// A zeroed value array for this pattern.
    pub fn zero_values(&self) -> Vec<f64> {
        vec![0.0; self.nnz()]
    }

    /// The value slots of element `e`'s local matrix (row-major, `len²` entries;
    /// `u32::MAX` marks a dropped entry).
    pub fn element_slots(&self, e: usize) -> &[u32] {
        &self.slots[self.element_offsets[e]..self.element_offsets[e + 1]]
    }

    /// Adds element `e`'s dense local matrix (row-major, `len²` entries) to `values`.
    pub fn add_element(&self, values: &mut [f64], e: usize, local: &[f64]) {
        for (&slot, &v) in self.element_slots(e).iter().zip(local) {
            if slot != NOT_STORED {
                values[slot as usize] += v;
            }
        }
    }

    /// Adds element `e`'s local matrix `h(a, b)` (`N` local unknowns; panics if the element
    /// has another number) to `values`.
    #[inline]
    pub fn scatter_add<const N: usize>(
        &self,
        e: usize,
        h: impl Fn(usize, usize) -> f64,
        values: &mut [f64],
    ) {
        let slots = self.element_slots(e);
        assert_eq!(slots.len(), N * N, "element size");
        for (ab, &slot) in slots.iter().enumerate() {
            if slot != NOT_STORED {
                values[slot as usize] += h(ab / N, ab % N);
            }
        }
    }

    /// Adds `shift` to every diagonal entry of `values`.
    pub fn shift_diagonal(&self, values: &mut [f64], shift: f64) {
        for &s in &self.diagonal {
            values[s] += shift;
        }
    }

    /// Mean diagonal entry of `values` (a scale for regularization shifts).
    pub fn mean_diagonal(&self, values: &[f64]) -> f64 {
        let n = self.diagonal.len().max(1);
        self.diagonal.iter().map(|&s| values[s]).sum::<f64>() / n as f64
    }

    /// Largest magnitude on the diagonal of `values` (0 for an empty matrix).
    pub fn largest_diagonal(&self, values: &[f64]) -> f64 {
        self.diagonal
            .iter()
            .map(|&d| values[d].abs())
            .fold(0.0f64, f64::max)
    }
}

/// Compressed columns (column starts, rows) from each column's rows, sorted and deduplicated.
pub(crate) fn compress(mut columns: Vec<Vec<usize>>) -> (Vec<usize>, Vec<usize>) {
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

/// Full symmetric storage of a [`Storage::Lower`] pattern: for each stored entry of the full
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
    /// Expands `lower` (a pattern of [`Storage::Lower`]) to both triangles.
    pub fn of_lower(lower: &SymmetricPattern) -> Self {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_unknowns_accumulate_into_one_entry() {
        // Two elements sharing unknown 1; the second repeats unknown 2 (two slots, one
        // vertex), which must sum too.
        let elements = [
            vec![Some(0), Some(1), None],
            vec![Some(1), Some(2), Some(2)],
        ];
        let p = SymmetricPattern::new(3, &elements, Storage::Lower);
        assert_eq!(p.col_ptr(), &[0, 2, 4, 5]);
        let mut values = p.zero_values();
        p.scatter_add::<3>(0, |_, _| 1.0, &mut values);
        p.scatter_add::<3>(1, |_, _| 1.0, &mut values);
        // Lower triangle: (0,0)=1 (1,0)=1 | (1,1)=2 (2,1)=2 | (2,2)=4
        assert_eq!(values, vec![1.0, 1.0, 2.0, 2.0, 4.0]);
        let full = SymmetricPattern::new(3, &elements, Storage::Full);
        assert_eq!(full.nnz(), 7);

        // The expansion of the lower pattern is the full one, values mirrored.
        let expansion = SymmetricExpansion::of_lower(&p);
        assert_eq!(expansion.col_ptr, full.col_ptr());
        assert_eq!(expansion.row_idx, full.row_idx());
        let lower_values = [1.0, 2.0, 3.0, 4.0, 5.0];
        // Full: col 0 = (0,0)=1 (1,0)=2 | col 1 = (0,1)=2 (1,1)=3 (2,1)=4 | col 2 = (1,2)=4 (2,2)=5
        assert_eq!(
            expansion.values(&lower_values),
            vec![1.0, 2.0, 2.0, 3.0, 4.0, 4.0, 5.0]
        );
    }
}
