//! Numbering of the free unknowns of a system whose other unknowns are held fixed (pinned
//! vertices, coordinates that remove rigid motions).

use super::sparse::{entries, from_triplets, SparseMatrix};

/// The free position of each of a system's unknowns: the free ones are numbered 0, 1, … in
/// increasing order of their global index, the fixed ones have none.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FreeDofs {
    index: Vec<Option<usize>>,
    count: usize,
}

impl FreeDofs {
    /// Numbers the unknowns `0..total` for which `is_free` holds.
    pub fn new(total: usize, is_free: impl Fn(usize) -> bool) -> Self {
        let mut count = 0;
        let index = (0..total)
            .map(|u| {
                is_free(u).then(|| {
                    count += 1;
                    count - 1
                })
            })
            .collect();
        FreeDofs { index, count }
    }

    /// All of `0..total` but `fixed` (any order, repeats allowed; each must be below `total`).
    pub fn all_but(total: usize, fixed: &[usize]) -> Self {
        let mut is_fixed = vec![false; total];
        for &u in fixed {
            is_fixed[u] = true;
        }
        Self::new(total, |u| !is_fixed[u])
    }

    /// Number of unknowns, free or fixed.
    pub fn total(&self) -> usize {
        self.index.len()
    }

    /// Number of free unknowns.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Free position of global unknown `u` (`None` when fixed). Panics if `u ≥ total`.
    pub fn get(&self, u: usize) -> Option<usize> {
        self.index[u]
    }

    /// The free position of every unknown, by global index.
    pub fn as_slice(&self) -> &[Option<usize>] {
        &self.index
    }

    /// (global index, free position) of every free unknown, in increasing order.
    pub fn iter(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.index
            .iter()
            .enumerate()
            .filter_map(|(u, r)| r.map(|r| (u, r)))
    }

    /// The free positions of an element's global `unknowns` (`None` for fixed ones), as
    /// [`super::SymmetricPattern::new`] takes them.
    pub fn of_element(&self, unknowns: &[usize]) -> Vec<Option<usize>> {
        unknowns.iter().map(|&u| self.index[u]).collect()
    }

    /// The free entries of `values` (length `total`), in free order.
    pub fn gather(&self, values: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.count];
        for (u, r) in self.iter() {
            out[r] = values[u];
        }
        out
    }

    /// A vector of length `total` holding `free_values` (length `count`) at the free
    /// unknowns and zero at the fixed ones.
    pub fn scatter(&self, free_values: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.total()];
        for (u, r) in self.iter() {
            out[u] = free_values[r];
        }
        out
    }

    /// The free rows of `m` (`total` rows), and when `square` also only its free columns.
    pub fn restrict(&self, m: &SparseMatrix, square: bool) -> SparseMatrix {
        let kept: Vec<(usize, usize, f64)> = entries(m)
            .filter_map(|(r, c, v)| {
                let r = self.index[r]?;
                let c = if square { self.index[c]? } else { c };
                Some((r, c, v))
            })
            .collect();
        let ncols = if square { self.count } else { m.ncols() };
        from_triplets(self.count, ncols, &kept)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_unknowns_are_numbered_in_order_and_round_trip() {
        let free = FreeDofs::all_but(5, &[3, 1, 3]);
        assert_eq!(free.as_slice(), &[Some(0), None, Some(1), None, Some(2)]);
        assert_eq!((free.total(), free.count()), (5, 3));
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(free.gather(&v), vec![1.0, 3.0, 5.0]);
        assert_eq!(
            free.scatter(&free.gather(&v)),
            vec![1.0, 0.0, 3.0, 0.0, 5.0]
        );
        let m = from_triplets(5, 2, &[(0, 0, 1.0), (1, 1, 2.0), (4, 1, 3.0)]);
        let r: Vec<_> = entries(&free.restrict(&m, false)).collect();
        assert_eq!(r, vec![(0, 0, 1.0), (2, 1, 3.0)]);
    }
}
