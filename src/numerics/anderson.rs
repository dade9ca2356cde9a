//! Anderson mixing of a fixed-point iteration's residuals.

use super::sparse::dot;

/// Anderson mixing coefficients γ = argmin |r − Σ γ_i Δr_i| (in the norm weighted by
/// `weights`, or the Euclidean one), by the normal equations with a Tikhonov term of 1e-10
/// times the largest Gram diagonal: the differences become nearly dependent as a fixed-point
/// iteration converges. None when the system is degenerate or the result is not finite.
pub fn anderson_coefficients(
    differences: &[&[f64]],
    residual: &[f64],
    weights: Option<&[f64]>,
) -> Option<Vec<f64>> {
    let inner = |a: &[f64], b: &[f64]| -> f64 {
        match weights {
            Some(w) => a.iter().zip(b).zip(w).map(|((x, y), m)| x * y * m).sum(),
            None => dot(a, b),
        }
    };
    let m = differences.len();
    let gram = nalgebra::DMatrix::from_fn(m, m, |i, j| inner(differences[i], differences[j]));
    let scale = (0..m).map(|i| gram[(i, i)]).fold(0.0, f64::max);
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let regularized = gram + nalgebra::DMatrix::identity(m, m) * (1e-10 * scale);
    let right = nalgebra::DVector::from_fn(m, |i, _| inner(differences[i], residual));
    let gamma = regularized.cholesky()?.solve(&right);
    gamma
        .iter()
        .all(|g| g.is_finite())
        .then(|| gamma.iter().copied().collect())
}
