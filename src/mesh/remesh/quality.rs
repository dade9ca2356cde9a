//! Triangle shape and the distance between two surfaces: what the remeshing reports and
//! what decides that a target's triangles are too badly shaped to keep.

use super::closest::ClosestGrid;
use crate::mesh::TriMesh;
use nalgebra::Vector3;
use rayon::prelude::*;

/// Faces whose smallest angle is below this (degrees) count as slivers or needles.
pub const SLIVER_ANGLE_DEG: f64 = 10.0;

/// A target whose slivers cover more than this fraction of its area is remeshed at its own
/// resolution. The paper's models have at most 0.1 % of their area in such faces; a jittered
/// or scanned mesh that needs it has several percent.
pub const SLIVER_AREA_FRACTION: f64 = 0.01;

/// A target with a single face whose smallest angle is below this (degrees) is remeshed at its
/// own resolution too, whatever its area: one such needle distorts the flattening around it
/// (by up to 38 % on a jittered cap with holes, whose smallest angle is 0.4°) and stiffens the
/// shell there so much that the equilibrium from the target stalls. The paper's models have
/// none below 8°.
pub const NEEDLE_ANGLE_DEG: f64 = 5.0;

/// The smallest corner angle of face `f` (degrees).
pub fn min_angle_deg(mesh: &TriMesh, f: usize) -> f64 {
    let p = mesh.faces[f].map(|v| mesh.positions[v]);
    (0..3)
        .map(|k| {
            let u = p[(k + 1) % 3] - p[k];
            let w = p[(k + 2) % 3] - p[k];
            u.angle(&w).to_degrees()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The smallest corner angle over all faces (degrees; infinite without faces).
pub fn mesh_min_angle_deg(mesh: &TriMesh) -> f64 {
    (0..mesh.face_count())
        .map(|f| min_angle_deg(mesh, f))
        .fold(f64::INFINITY, f64::min)
}

/// The fraction of the area in faces whose smallest angle is below [`SLIVER_ANGLE_DEG`].
pub fn sliver_area_fraction(mesh: &TriMesh) -> f64 {
    let total = mesh.total_area();
    if total <= 0.0 {
        return 0.0;
    }
    let slivers: f64 = (0..mesh.face_count())
        .filter(|&f| min_angle_deg(mesh, f) < SLIVER_ANGLE_DEG)
        .map(|f| mesh.face_area(f))
        .sum();
    slivers / total
}

/// Whether more than [`SLIVER_AREA_FRACTION`] of the area is in slivers or needles, or a
/// face has an angle below [`NEEDLE_ANGLE_DEG`].
pub fn is_badly_shaped(mesh: &TriMesh) -> bool {
    sliver_area_fraction(mesh) > SLIVER_AREA_FRACTION || mesh_min_angle_deg(mesh) < NEEDLE_ANGLE_DEG
}

/// Distances between two surfaces, sampled both ways at vertices and face centroids (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deviation {
    /// Largest sampled distance.
    pub max_mm: f64,
    /// Mean of the two directions' mean distances.
    pub mean_mm: f64,
}

/// Triangles of `mesh` as corner points, for a [`ClosestGrid`].
pub(super) fn triangles(mesh: &TriMesh) -> Vec<[Vector3<f64>; 3]> {
    mesh.faces
        .iter()
        .map(|f| f.map(|v| mesh.positions[v]))
        .collect()
}

/// A cell size for a grid over `mesh`: about two mean edge lengths.
pub(super) fn grid_cell(mesh: &TriMesh) -> f64 {
    2.0 * (2.0 * mesh.total_area() / mesh.face_count().max(1) as f64).sqrt()
}

/// The deviation between `a` and `b`, whose closest-point grid `b_grid` is given
/// (`a` is measured against it and a grid over `a` is built for the other way).
pub(super) fn deviation(a: &TriMesh, b: &TriMesh, b_grid: &ClosestGrid) -> Deviation {
    let a_grid = ClosestGrid::new(triangles(a), grid_cell(a));
    let (max_ab, mean_ab) = one_way(a, b_grid);
    let (max_ba, mean_ba) = one_way(b, &a_grid);
    Deviation {
        max_mm: max_ab.max(max_ba),
        mean_mm: 0.5 * (mean_ab + mean_ba),
    }
}

/// Largest and mean distance from `mesh`'s vertices and face centroids to `grid`.
fn one_way(mesh: &TriMesh, grid: &ClosestGrid) -> (f64, f64) {
    let centroids = mesh
        .faces
        .iter()
        .map(|f| f.iter().map(|&v| mesh.positions[v]).sum::<Vector3<f64>>() / 3.0);
    let samples: Vec<Vector3<f64>> = mesh.positions.iter().copied().chain(centroids).collect();
    let d: Vec<f64> = samples.par_iter().map(|p| grid.closest(p).1).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    (max, d.iter().sum::<f64>() / d.len().max(1) as f64)
}
