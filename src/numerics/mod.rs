//! The numerical machinery the stages share, one copy each:
//! - [`SparseMatrix`] and its helpers: compressed-column matrices, triplet assembly and products;
//! - [`FreeDofs`]: the numbering of free unknowns (fixed ones removed from a system);
//! - [`SymmetricPattern`]: a symmetric sparsity pattern assembled element by element
//!   (precompute the pattern and scatter maps once, then assemble values), with
//!   [`SymmetricExpansion`] to both triangles;
//! - [`SymmetricFactor`]: LLᵀ/LDLᵀ of such a pattern's matrices, symbolic analysis once,
//!   numeric refactorization into reused buffers, with a typed [`FactorError`];
//! - [`CholeskySolver`] and [`LuSolver`]: the same reuse for matrices in full storage of any
//!   pattern (the generic fallbacks, LU for singular or indefinite systems);
//! - [`newton_minimize`]: the projected-Newton driver over a [`NewtonEnergy`], with its
//!   Newton-matrix strategies ([`Regularization`]), line search and stopping tests;
//! - [`anderson_coefficients`] and [`DistanceStats`].

mod anderson;
mod factor;
mod free;
mod newton;
mod pattern;
mod solvers;
mod sparse;
mod stats;

pub use anderson::anderson_coefficients;
pub use factor::{
    parallelism_for, CholeskyVariant, FactorError, FactorKind, FactorParams, SymmetricFactor,
};
pub use free::FreeDofs;
pub use newton::{
    newton_minimize, Derivatives, NewtonEnergy, NewtonError, NewtonMatrix, NewtonProblem,
    NewtonRun, NewtonSettings, NewtonStart, NewtonStep, NewtonTimings, RefusalTest, Regularization,
    Tolerance,
};
pub(crate) use pattern::compress;
pub use pattern::{Storage, SymmetricExpansion, SymmetricPattern};
pub use solvers::{CholeskySolver, LuSolver};
pub use sparse::{
    dot, entries, from_triplets, mul_symmetric_lower, mul_transpose_vec, mul_vec, SparseMatrix,
};
pub use stats::DistanceStats;
