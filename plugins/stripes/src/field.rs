//! Line fields on the plate (METHOD.md §6): angles θ with θ ≡ θ + π, conversion from face to
//! vertex angles by averaging doubled angles, interpolation inside a triangle, and the
//! per-layer blend θ_k = θ1 + ((k−1)/(n−1) − ½)·θ2.

use std::f64::consts::{FRAC_PI_2, PI};

use crate::mesh::triangle_area;

/// Where the samples of an angle field live.
#[derive(Debug, Clone, Copy)]
pub enum AngleField<'a> {
    /// One line angle (radians) per plate vertex.
    PerVertex(&'a [f64]),
    /// One line angle (radians) per plate face.
    PerFace(&'a [f64]),
    /// A face angle plus a vertex offset interpolated linearly inside the face (radians):
    /// a designed layer, θ1 per face plus t_k·θ2 per vertex. Its vertex angles (for the
    /// stripe solve) are the faces' averaged to the vertices plus the offsets.
    FacePlusVertex { face: &'a [f64], vertex: &'a [f64] },
}

impl AngleField<'_> {
    /// The angle at barycentric coordinates `bary` of face `face`, given the field's vertex
    /// angles from [`vertex_angles`]; indices must be in range.
    pub fn at(
        &self,
        faces: &[[usize; 3]],
        vertex_angles: &[f64],
        face: usize,
        bary: [f64; 3],
    ) -> f64 {
        let corners = faces[face];
        match self {
            AngleField::PerVertex(_) => {
                interpolate_line_angle(corners.map(|v| vertex_angles[v]), bary)
            }
            AngleField::PerFace(angles) => angles[face],
            AngleField::FacePlusVertex {
                face: angles,
                vertex,
            } => angles[face] + (0..3).map(|k| bary[k] * vertex[corners[k]]).sum::<f64>(),
        }
    }
}

/// `a − b` for line angles, wrapped into `(−π/2, π/2]`: the smallest turn taking line `b`
/// onto line `a`.
pub fn line_angle_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(PI);
    if d > FRAC_PI_2 {
        d - PI
    } else {
        d
    }
}

/// Vertex line angles from face line angles: the area-weighted average of `e^{2iθ}` over the
/// faces around each vertex, halved back to an angle. Averaging raw angles would break where
/// θ wraps at ±π/2 (METHOD.md §6).
pub fn vertex_angles_from_face_angles(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    face_angles_rad: &[f64],
) -> Result<Vec<f64>, String> {
    if face_angles_rad.len() != faces.len() {
        return Err(format!(
            "{} face angles given for {} faces",
            face_angles_rad.len(),
            faces.len()
        ));
    }
    let mut doubled = vec![[0.0f64; 2]; vertices.len()];
    for (face, &theta) in faces.iter().zip(face_angles_rad) {
        if !theta.is_finite() {
            return Err("a face angle is not finite".into());
        }
        let area = triangle_area(vertices[face[0]], vertices[face[1]], vertices[face[2]]);
        let (s, c) = (2.0 * theta).sin_cos();
        for &v in face {
            doubled[v][0] += area * c;
            doubled[v][1] += area * s;
        }
    }
    // A vertex whose faces cancel exactly (or belongs to no face) gets angle 0.
    Ok(doubled.iter().map(|d| 0.5 * d[1].atan2(d[0])).collect())
}

/// Per-vertex angles of `field`, converting face samples when needed; checks the length and
/// that every angle is finite.
pub fn vertex_angles(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    field: AngleField<'_>,
) -> Result<Vec<f64>, String> {
    match field {
        AngleField::PerVertex(angles) => {
            check_per_vertex(angles, vertices.len(), "vertex angle")?;
            Ok(angles.to_vec())
        }
        AngleField::PerFace(angles) => vertex_angles_from_face_angles(vertices, faces, angles),
        AngleField::FacePlusVertex { face, vertex } => {
            check_per_vertex(vertex, vertices.len(), "vertex offset")?;
            let averaged = vertex_angles_from_face_angles(vertices, faces, face)?;
            Ok(averaged.iter().zip(vertex).map(|(a, o)| a + o).collect())
        }
    }
}

/// An error unless `values` has one finite `what` per vertex.
fn check_per_vertex(values: &[f64], vertex_count: usize, what: &str) -> Result<(), String> {
    if values.len() != vertex_count {
        return Err(format!(
            "{} {what}s given for {vertex_count} vertices",
            values.len()
        ));
    }
    if values.iter().any(|a| !a.is_finite()) {
        return Err(format!("a {what} is not finite"));
    }
    Ok(())
}

/// Line angle at barycentric coordinates `bary` of a triangle with corner angles `corner`,
/// interpolating doubled-angle unit vectors (the field the stripes are asked to follow).
pub fn interpolate_line_angle(corner: [f64; 3], bary: [f64; 3]) -> f64 {
    let (mut c, mut s) = (0.0, 0.0);
    for k in 0..3 {
        let (sk, ck) = (2.0 * corner[k]).sin_cos();
        c += bary[k] * ck;
        s += bary[k] * sk;
    }
    0.5 * s.atan2(c)
}

/// Angle of layer `layer` (1-based, of `layer_count`) from θ1 and θ2:
/// θ_k = θ1 + ((k−1)/(n−1) − ½)·θ2. A single layer uses θ1.
pub fn layer_angle(theta1_rad: f64, theta2_rad: f64, layer: usize, layer_count: usize) -> f64 {
    if layer_count <= 1 {
        return theta1_rad;
    }
    let t = (layer.saturating_sub(1)) as f64 / (layer_count - 1) as f64 - 0.5;
    theta1_rad + t * theta2_rad
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_difference_wraps_at_half_turns() {
        assert!((line_angle_difference(0.1, PI - 0.1) - 0.2).abs() < 1e-12);
        assert!((line_angle_difference(-1.5, 1.5) - (PI - 3.0)).abs() < 1e-12);
        assert!((line_angle_difference(2.0 * PI + 0.3, 0.0) - 0.3).abs() < 1e-12);
        assert!(line_angle_difference(1.0, 1.0).abs() < 1e-15);
    }

    #[test]
    fn doubled_angle_average_survives_the_wrap() {
        // Two faces with lines at ±85°: nearly vertical; the raw average (0°) would be
        // horizontal, the doubled-angle average must be vertical.
        let vertices = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let faces = [[0, 1, 2], [0, 2, 3]];
        let faces_deg = [85f64.to_radians(), -85f64.to_radians()];
        let v = vertex_angles_from_face_angles(&vertices, &faces, &faces_deg).unwrap();
        // Vertices 0 and 2 see both faces equally: exactly vertical.
        for &i in &[0, 2] {
            assert!(
                line_angle_difference(v[i], FRAC_PI_2).abs() < 1e-12,
                "{}",
                v[i]
            );
        }
        assert!(line_angle_difference(v[1], faces_deg[0]).abs() < 1e-12);
        assert!(line_angle_difference(v[3], faces_deg[1]).abs() < 1e-12);
    }

    #[test]
    fn interpolation_and_layer_blend() {
        let a = interpolate_line_angle([0.0, 0.0, FRAC_PI_2 - 0.01], [0.5, 0.5, 0.0]);
        assert!(a.abs() < 1e-12);
        let m = interpolate_line_angle([1.5, -1.5, 1.5], [1.0 / 3.0; 3]);
        assert!(line_angle_difference(m, 1.5).abs() < 0.1);
        assert!((layer_angle(0.2, 1.0, 1, 10) - (0.2 - 0.5)).abs() < 1e-12);
        assert!((layer_angle(0.2, 1.0, 10, 10) - (0.2 + 0.5)).abs() < 1e-12);
        assert!((layer_angle(0.2, 1.0, 1, 1) - 0.2).abs() < 1e-12);
    }
}
