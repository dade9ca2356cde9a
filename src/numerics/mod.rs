//! The numerical machinery the stages share: sparse matrices and products ([`sparse`]), the
//! numbering of free unknowns ([`FreeDofs`]), symmetric sparsity patterns assembled element
//! by element with a symbolic factorization kept across numeric refactorizations, full-storage
//! Cholesky and LU solvers with symbolic reuse ([`CholeskySolver`], [`LuSolver`]), Anderson
//! mixing and distance statistics.

mod anderson;
mod free;
mod solvers;
mod sparse;
mod stats;

pub use anderson::anderson_coefficients;
pub use free::FreeDofs;
pub use solvers::{CholeskySolver, LuSolver};
pub use sparse::{
    dot, entries, from_triplets, mul_symmetric_lower, mul_transpose_vec, mul_vec, SparseMatrix,
};
pub use stats::DistanceStats;
