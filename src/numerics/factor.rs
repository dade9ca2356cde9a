//! Numeric LLᵀ and LDLᵀ factorizations of symmetric sparse matrices given by their lower
//! triangle, with the symbolic analysis computed once per pattern and the factor's value and
//! workspace buffers reused by every refactorization (faer's supernodal/simplicial Cholesky).

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use super::pattern::SymmetricPattern;

/// Why a factorization could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FactorError {
    /// The symbolic analysis (fill-reducing ordering, elimination tree) failed.
    #[error("symbolic Cholesky failed: {0}")]
    Symbolic(String),
    /// The workspace could not be allocated.
    #[error("out of memory for the Cholesky workspace")]
    OutOfMemory,
    /// LLᵀ: the matrix is not numerically positive definite.
    #[error("Cholesky factorization failed: {0}")]
    NotPositiveDefinite(String),
    /// LDLᵀ: a pivot vanished.
    #[error("LDLᵀ factorization failed: {0}")]
    ZeroPivot(String),
}

/// Supernodal or simplicial storage of the factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CholeskyVariant {
    /// faer's flop-ratio heuristic.
    #[default]
    Auto,
    /// Column by column: cheapest solves.
    Simplicial,
    /// Dense blocks: cheapest refactorizations.
    Supernodal,
}

/// Settings of a [`SymmetricFactor`].
#[derive(Debug, Clone, Copy)]
pub struct FactorParams {
    /// Storage of the factor.
    pub variant: CholeskyVariant,
    /// Most right-hand sides solved at once.
    pub rhs_columns: usize,
    /// Most parallelism any operation will be given (sizes the workspace).
    pub max_parallelism: Par,
}

impl Default for FactorParams {
    fn default() -> Self {
        FactorParams {
            variant: CholeskyVariant::Auto,
            rhs_columns: 1,
            max_parallelism: Par::Seq,
        }
    }
}

/// Which factorization a [`SymmetricFactor`] holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FactorKind {
    /// LLᵀ of a positive definite matrix.
    Llt,
    /// LDLᵀ without pivoting (symmetric indefinite or quasi-definite matrices).
    Ldlt,
}

/// Systems up to this many unknowns are best factorized and solved on one thread: the work
/// is a few hundred microseconds, less than waking a second thread on a shared machine.
const SEQUENTIAL_UP_TO: usize = 20_000;

/// One thread for systems of up to [`SEQUENTIAL_UP_TO`] unknowns, faer's global
/// parallelism beyond.
pub fn parallelism_for(dimension: usize) -> Par {
    if dimension <= SEQUENTIAL_UP_TO {
        Par::Seq
    } else {
        faer::get_global_parallelism()
    }
}

/// A factorization of the symmetric matrices of one lower-triangular pattern: symbolic
/// analysis made once, numeric factor and workspace reused.
pub struct SymmetricFactor {
    symbolic: SymbolicCholesky<usize>,
    matrix: SymbolicSparseColMat<usize>,
    values: Vec<f64>,
    stack: MemBuffer,
    kind: Option<FactorKind>,
}

impl std::fmt::Debug for SymmetricFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SymmetricFactor")
            .field("dimension", &self.symbolic.nrows())
            .field("factor_values", &self.values.len())
            .field("kind", &self.kind)
            .finish()
    }
}

impl SymmetricFactor {
    /// Analyses the lower triangle of `pattern` (a [`super::Storage::Lower`] pattern) with
    /// the approximate minimum degree ordering.
    pub fn new(pattern: &SymmetricPattern, params: &FactorParams) -> Result<Self, FactorError> {
        let symbolic_params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: match params.variant {
                CholeskyVariant::Auto => {
                    CholeskySymbolicParams::default().supernodal_flop_ratio_threshold
                }
                CholeskyVariant::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
                CholeskyVariant::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
            },
            ..Default::default()
        };
        let symbolic = factorize_symbolic_cholesky(
            pattern.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            symbolic_params,
        )
        .map_err(|e| FactorError::Symbolic(format!("{e:?}")))?;
        let matrix = SymbolicSparseColMat::new_checked(
            pattern.dimension(),
            pattern.dimension(),
            pattern.col_ptr().to_vec(),
            None,
            pattern.row_idx().to_vec(),
        );
        Self::with_symbolic(symbolic, matrix, params)
    }

    /// Analyses the lower-triangular pattern (`col_ptr`, `row_idx`: compressed columns, rows
    /// sorted, `dim` square) in the order it is given, for a caller that has applied its own
    /// fill-reducing permutation and assembles values directly in that order.
    pub fn in_given_order(
        dim: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        params: &FactorParams,
    ) -> Result<Self, FactorError> {
        // faer's symbolic analysis in the identity order reads the pattern as the upper
        // triangle whatever side it is told: give it the transpose.
        let mut upper_col_ptr = vec![0usize; dim + 1];
        for &row in &row_idx {
            upper_col_ptr[row + 1] += 1;
        }
        for j in 0..dim {
            upper_col_ptr[j + 1] += upper_col_ptr[j];
        }
        let mut next = upper_col_ptr.clone();
        let mut upper_row_idx = vec![0; row_idx.len()];
        for col in 0..dim {
            for &row in &row_idx[col_ptr[col]..col_ptr[col + 1]] {
                upper_row_idx[next[row]] = col;
                next[row] += 1;
            }
        }
        let upper =
            SymbolicSparseColMatRef::new_checked(dim, dim, &upper_col_ptr, None, &upper_row_idx);
        let symbolic = factorize_symbolic_cholesky(
            upper,
            Side::Upper,
            SymmetricOrdering::Identity,
            Default::default(),
        )
        .map_err(|e| FactorError::Symbolic(format!("{e:?}")))?;
        let matrix = SymbolicSparseColMat::new_checked(dim, dim, col_ptr, None, row_idx);
        Self::with_symbolic(symbolic, matrix, params)
    }

    fn with_symbolic(
        symbolic: SymbolicCholesky<usize>,
        matrix: SymbolicSparseColMat<usize>,
        params: &FactorParams,
    ) -> Result<Self, FactorError> {
        let par = params.max_parallelism;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(params.rhs_columns, par),
        ]);
        let stack = MemBuffer::try_new(req).map_err(|_| FactorError::OutOfMemory)?;
        Ok(SymmetricFactor {
            values: vec![0.0; symbolic.len_val()],
            symbolic,
            matrix,
            stack,
            kind: None,
        })
    }

    /// Number of unknowns.
    pub fn dimension(&self) -> usize {
        self.symbolic.nrows()
    }

    /// The factorization held, `None` before the first success and after a failure.
    pub fn kind(&self) -> Option<FactorKind> {
        self.kind
    }

    /// Whether every entry of the factor is finite.
    pub fn is_finite(&self) -> bool {
        self.values.iter().all(|v| v.is_finite())
    }

    /// LLᵀ of the matrix with lower-triangle `values` (in the pattern's order). Fails when
    /// it is not numerically positive definite; the factor is then unusable until a later
    /// factorization succeeds.
    pub fn llt(&mut self, values: &[f64], par: Par) -> Result<(), FactorError> {
        self.kind = None;
        let matrix = SparseColMatRef::new(self.matrix.as_ref(), values);
        self.symbolic
            .factorize_numeric_llt(
                &mut self.values,
                matrix,
                Side::Lower,
                Default::default(),
                par,
                MemStack::new(&mut self.stack),
                Default::default(),
            )
            .map_err(|e| FactorError::NotPositiveDefinite(format!("{e:?}")))?;
        self.kind = Some(FactorKind::Llt);
        Ok(())
    }

    /// LDLᵀ, without pivoting, of the matrix with lower-triangle `values`, with faer's
    /// dynamic regularization `regularization`. Fails when a pivot vanishes.
    pub fn ldlt(
        &mut self,
        values: &[f64],
        regularization: LdltRegularization<'_, f64>,
        par: Par,
    ) -> Result<(), FactorError> {
        self.kind = None;
        let matrix = SparseColMatRef::new(self.matrix.as_ref(), values);
        self.symbolic
            .factorize_numeric_ldlt(
                &mut self.values,
                matrix,
                Side::Lower,
                regularization,
                par,
                MemStack::new(&mut self.stack),
                Default::default(),
            )
            .map_err(|e| FactorError::ZeroPivot(format!("{e:?}")))?;
        self.kind = Some(FactorKind::Ldlt);
        Ok(())
    }

    /// Solves in place for every column of `rhs` (at most [`FactorParams::rhs_columns`]).
    /// Panics without a successful factorization.
    pub fn solve_in_place(&mut self, rhs: MatMut<'_, f64>, par: Par) {
        let stack = MemStack::new(&mut self.stack);
        match self.kind.expect("solve with a successful factorization") {
            FactorKind::Llt => LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
                Conj::No,
                rhs,
                par,
                stack,
            ),
            FactorKind::Ldlt => LdltRef::new(&self.symbolic, &self.values)
                .solve_in_place_with_conj(Conj::No, rhs, par, stack),
        }
    }

    /// Solves one right-hand side in place.
    pub fn solve_slice_in_place(&mut self, rhs: &mut [f64], par: Par) {
        let n = rhs.len();
        self.solve_in_place(MatMut::from_column_major_slice_mut(rhs, n, 1), par);
    }
}

#[cfg(test)]
mod tests {
    use super::super::pattern::Storage;
    use super::*;

    fn chain() -> (SymmetricPattern, Vec<f64>) {
        // Springs (1,−1;−1,1) on unknowns (pinned, 0) and (0, 1).
        let pattern =
            SymmetricPattern::new(2, &[[None, Some(0)], [Some(0), Some(1)]], Storage::Lower);
        let mut values = pattern.zero_values();
        for e in 0..2 {
            pattern.add_element(&mut values, e, &[1.0, -1.0, -1.0, 1.0]);
        }
        (pattern, values)
    }

    #[test]
    fn assembled_system_solves_a_small_chain() {
        let (pattern, values) = chain();
        for variant in [CholeskyVariant::Supernodal, CholeskyVariant::Simplicial] {
            let params = FactorParams {
                variant,
                ..Default::default()
            };
            let mut factor = SymmetricFactor::new(&pattern, &params).unwrap();
            factor.llt(&values, Par::Seq).unwrap();
            // K = [[2, −1], [−1, 1]]; K x = (1, 1) gives x = (2, 3).
            let mut x = [1.0, 1.0];
            factor.solve_slice_in_place(&mut x, Par::Seq);
            assert!((x[0] - 2.0).abs() < 1e-12 && (x[1] - 3.0).abs() < 1e-12);
        }
    }

    #[test]
    fn indefinite_matrix_is_rejected_by_llt_and_solved_by_ldlt() {
        let pattern = SymmetricPattern::new(2, &[[Some(0), Some(1)]], Storage::Lower);
        let mut values = pattern.zero_values();
        pattern.add_element(&mut values, 0, &[1.0, 2.0, 2.0, 1.0]);
        let mut factor = SymmetricFactor::new(&pattern, &FactorParams::default()).unwrap();
        assert!(factor.llt(&values, Par::Seq).is_err());
        assert_eq!(factor.kind(), None);
        factor.ldlt(&values, Default::default(), Par::Seq).unwrap();
        let mut x = [3.0, 3.0];
        factor.solve_slice_in_place(&mut x, Par::Seq);
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12);
    }
}
