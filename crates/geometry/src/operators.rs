//! Per-face and per-vertex measures of triangle meshes: face areas, corner cotangents and the
//! lumped (barycentric) vertex mass, from which the host assembles its cotangent Laplacian
//! and masses and the stripe plugin its edge weights.
//!
//! The functions over `SVector<f64, D>` serve the 3D target and the flat plate alike (the
//! dimension is inferred from the slice passed in); they measure a triangle through its Gram
//! determinant. [`triangle_area`] and [`plate_corner_cotangents`] take plain `[f64; 2]` plate
//! points and use the 2D cross product at each corner; the two ways round differently, and
//! each caller's outputs are pinned to the one it uses.
//!
//! Faces must index into the positions (callers pass validated meshes).

use nalgebra::SVector;
use rayon::prelude::*;

/// Twice the area of the triangle `p` and, per corner k, the dot product of the two edge
/// vectors leaving corner k. Area by the Gram determinant so it works in any dimension.
fn double_area_and_corner_dots<const D: usize>(p: [&SVector<f64, D>; 3]) -> (f64, [f64; 3]) {
    let mut dots = [0.0; 3];
    for (k, dot) in dots.iter_mut().enumerate() {
        let u = p[(k + 1) % 3] - p[k];
        let v = p[(k + 2) % 3] - p[k];
        *dot = u.dot(&v);
    }
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let gram = e1.norm_squared() * e2.norm_squared() - dots[0] * dots[0];
    (gram.max(0.0).sqrt(), dots)
}

fn corners<'a, const D: usize>(
    positions: &'a [SVector<f64, D>],
    face: &[usize; 3],
) -> [&'a SVector<f64, D>; 3] {
    [
        &positions[face[0]],
        &positions[face[1]],
        &positions[face[2]],
    ]
}

/// Area of every face (mm² when positions are in mm).
pub fn face_areas<const D: usize>(positions: &[SVector<f64, D>], faces: &[[usize; 3]]) -> Vec<f64> {
    faces
        .par_iter()
        .map(|face| 0.5 * double_area_and_corner_dots(corners(positions, face)).0)
        .collect()
}

/// Cotangent of the interior angle at each corner of every face: `cot[f][k]` is the angle at
/// vertex `faces[f][k]`, i.e. the angle opposite the edge opposite corner k (the
/// [`Topology`](crate::Topology) convention). A face of zero (or non-finite) area has no
/// defined angles and gets zeros, so it adds nothing to a Laplacian instead of infinities.
pub fn face_cotangents<const D: usize>(
    positions: &[SVector<f64, D>],
    faces: &[[usize; 3]],
) -> Vec<[f64; 3]> {
    faces
        .par_iter()
        .map(|face| {
            let (double_area, dots) = double_area_and_corner_dots(corners(positions, face));
            if double_area > 0.0 && double_area.is_finite() {
                // cot θ = (u·v) / |u × v| and |u × v| = 2·area for every corner.
                dots.map(|d| d / double_area)
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

/// Lumped (barycentric) vertex mass: each face gives a third of its area to each of its
/// corners. Sums to the total area; vertices used by no face get 0.
pub fn lumped_mass<const D: usize>(
    positions: &[SVector<f64, D>],
    faces: &[[usize; 3]],
) -> Vec<f64> {
    let areas = face_areas(positions, faces);
    lumped_mass_from_areas(positions.len(), faces, &areas)
}

/// Lumped vertex mass over `vertex_count` vertices from precomputed face areas (one per
/// face, in the faces' units), see [`lumped_mass`].
pub fn lumped_mass_from_areas(
    vertex_count: usize,
    faces: &[[usize; 3]],
    face_areas: &[f64],
) -> Vec<f64> {
    let mut mass = vec![0.0; vertex_count];
    for (face, area) in faces.iter().zip(face_areas) {
        for &v in face {
            mass[v] += area / 3.0;
        }
    }
    mass
}

/// Unsigned area of the plate triangle `a, b, c` (mm² for points in mm).
pub fn triangle_area(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs()
}

/// [`triangle_area`] of every face of a plate (`points` in mm, faces indexing them).
pub fn plate_face_areas(points: &[[f64; 2]], faces: &[[usize; 3]]) -> Vec<f64> {
    faces
        .iter()
        .map(|f| triangle_area(points[f[0]], points[f[1]], points[f[2]]))
        .collect()
}

/// Cotangent of the angle at each corner of the plate triangle `p` (same corner convention
/// as [`face_cotangents`]), from the dot and cross products of the corner's two edges.
/// The triangle must have non-zero area; a degenerate one gives infinities or NaN.
pub fn plate_corner_cotangents(p: [[f64; 2]; 3]) -> [f64; 3] {
    std::array::from_fn(|k| {
        let (o, a, b) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
        let (u, v) = ([a[0] - o[0], a[1] - o[1]], [b[0] - o[0], b[1] - o[1]]);
        let dot = u[0] * v[0] + u[1] * v[1];
        let cross = (u[0] * v[1] - u[1] * v[0]).abs();
        dot / cross
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn plate_and_generic_measures_agree_on_a_right_triangle() {
        let p = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]];
        let cot = plate_corner_cotangents(p);
        assert!(cot[0].abs() < 1e-15 && (cot[1] - 1.0).abs() < 1e-15);
        assert!((cot[2] - 1.0).abs() < 1e-15);
        assert_eq!(triangle_area(p[0], p[1], p[2]), 2.0);
        let positions: Vec<Vector2<f64>> = p.iter().map(|q| Vector2::new(q[0], q[1])).collect();
        let generic = face_cotangents(&positions, &[[0, 1, 2]])[0];
        for (a, b) in cot.iter().zip(generic) {
            assert!((a - b).abs() < 1e-14);
        }
        let mass = lumped_mass(&positions, &[[0, 1, 2]]);
        assert!(mass.iter().all(|m| (m - 2.0 / 3.0).abs() < 1e-15));
    }
}
