//! Which side of the target the plate's top becomes (METHOD.md §2 orientation convention and
//! §3 curl direction).
//!
//! A mesh's face winding is arbitrary, and with it the side of the surface that the flattening
//! maps to the plate's top (+z). The activated plate curls with its natural curvature
//! B̄00 = −Δλ·λ1/h along the paths, towards its top. When the target bends the other way along
//! its paths, the simulation with θ2 = 0 settles on the mirror image of the target (several
//! times farther, docs/method.md), and θ2, which only adds twist, cannot undo it. Printing the plate upside down
//! fixes that: [`flip_side`] mirrors the plate and its paths and reverses every face, so the
//! other side of the target faces the top.

use crate::mesh::TriMesh;
use crate::simulate::ShellModel;
use nalgebra::Vector2;

/// Area-weighted mean, over the target's faces, of its normal curvature along the path
/// direction (mm⁻¹), in the sign convention of [`ShellModel::rest_second_form`]: the same sign
/// as B̄00 when the target bends the way the plate curls.
pub fn mean_curvature_along_paths(model: &ShellModel, target: &TriMesh) -> f64 {
    let (mut weighted, mut area) = (0.0, 0.0);
    for f in 0..target.face_count() {
        let a = target.face_area(f);
        weighted += a * model.path_frame_curvature(f, &target.positions)[(0, 0)];
        area += a;
    }
    if area > 0.0 {
        weighted / area
    } else {
        0.0
    }
}

/// True when the target, as oriented for `model`, bends against the plate's natural curl
/// along the paths (the plate should be printed the other side up).
pub fn bends_against_curl(model: &ShellModel, target: &TriMesh) -> bool {
    mean_curvature_along_paths(model, target) * model.rest_second_form(0.0)[(0, 0)] < 0.0
}

/// Turns a design the other side up: mirrors the plate (x → −x) and the path angles
/// (θ1 → −θ1, kept in (−π/2, π/2]) and reverses the winding of every face of the target (the
/// plate shares its faces), so that plate faces stay counter-clockwise and the target's
/// other side faces the plate's top. The metric, and so the flattening's distortion, is
/// unchanged.
pub fn flip_side(plate: &mut [Vector2<f64>], theta1_rad: &mut [f64], target: &mut TriMesh) {
    for p in plate.iter_mut() {
        p.x = -p.x;
    }
    for t in theta1_rad.iter_mut() {
        let mut mirrored = (-*t).rem_euclid(std::f64::consts::PI);
        if mirrored > std::f64::consts::FRAC_PI_2 {
            mirrored -= std::f64::consts::PI;
        }
        *t = mirrored;
    }
    for f in target.faces.iter_mut() {
        f.swap(1, 2);
    }
}
