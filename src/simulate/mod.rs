//! Forward simulation: the equilibrium 3D shape of a printed plate after activation
//! (METHOD.md §3, paper §3.1).
//!
//! Owns the non-Euclidean plate model ([`ShellModel`]: membrane and bending energy with the
//! orthotropic material norm, rest forms in the path frame, and a per-face shape operator
//! fitted through the dihedral-angle hinges instead of Grinspun's, see `element`), its exact
//! derivatives
//! (`element`, FD-tested), the sparse Hessians the inverse stage needs
//! ([`ShellModel::hessian_xx`], [`ShellModel::hessian_x_theta2`]) and the projected Newton
//! solver ([`EquilibriumSolver`], [`solve_equilibrium`]).
//!
//! Which way a plate curls: B̄00 = −Δλ·λ1/h < 0 and Λ is the differential of the normal
//! (positive for a sphere seen from outside), so a plate with parallel paths bends *towards*
//! its +z normal: its ends rise to +z, the centre of curvature lies on the top side and the
//! bottom layer (on the bed, z = −h/2, which shrinks less) is on the convex side.

mod dual;
pub mod element;
pub mod laminate;
mod model;
mod newton;
mod pattern;

pub use model::ShellModel;
pub use newton::{
    solve_equilibrium, Equilibrium, EquilibriumSolver, NewtonOptions, Refusal, REFUSAL_DECREMENT,
};

use nalgebra::Vector3;

/// Starting shape when no initial shape is given: the flat plate shrunk by the rest metric of
/// the central face (λ1 along its path direction, λ2 across, about its centroid), plus a small
/// deterministic out-of-plane perturbation (1e-3 of the mean edge length, pseudo-random per
/// vertex index so that it does not depend on how the plate is placed) that breaks the
/// symmetry of the flat state.
///
/// The shrinking matters: the central face's vertices stay where the start puts them (they
/// remove rigid motions), so the start must give that face its natural size, not the plate's.
pub fn perturbed_flat_start(model: &ShellModel) -> Vec<Vector3<f64>> {
    let plate = model.plate_positions();
    let mut total = 0.0;
    let mut count = 0usize;
    for f in model.faces() {
        for k in 0..3 {
            total += (plate[f[k]] - plate[f[(k + 1) % 3]]).norm();
            count += 1;
        }
    }
    let amplitude = 1e-3 * total / count.max(1) as f64;
    let central = model.central_face();
    let centroid = model.faces()[central]
        .iter()
        .map(|&v| plate[v])
        .sum::<nalgebra::Vector2<f64>>()
        / 3.0;
    let rot = nalgebra::Rotation2::new(model.theta1()[central]);
    let (l1, l2) = model.lambdas();
    let shrink = rot.matrix() * nalgebra::Matrix2::new(l1, 0.0, 0.0, l2) * rot.matrix().transpose();
    plate
        .iter()
        .enumerate()
        .map(|(i, p)| {
            // SplitMix64 of the index: a fixed, well-spread value in [−1, 1].
            let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let unit = (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            let q = centroid + shrink * (p - centroid);
            Vector3::new(q.x, q.y, amplitude * unit)
        })
        .collect()
}
