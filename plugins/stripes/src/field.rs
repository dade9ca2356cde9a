//! Line fields on the plate (METHOD.md §6): angles θ with θ ≡ θ + π, where the samples of a
//! layer's field live ([`AngleField`]), their conversion to vertex angles and interpolation
//! inside a triangle. The line-field arithmetic itself (wrapping, doubled-angle averaging,
//! the per-layer blend) is `shrink-morph-geometry`'s, the same the host uses.

pub use shrink_morph_geometry::{interpolate_line_angle, layer_angle, line_angle_difference};
use shrink_morph_geometry::{plate_face_areas, vertex_angles_from_faces};

use crate::StripeError;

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

/// Vertex line angles from face line angles (radians, one per face): the area-weighted
/// average of `e^{2iθ}` over the faces around each vertex, halved back to an angle in
/// (−π/2, π/2]. Averaging raw angles would break where θ wraps at ±π/2 (METHOD.md §6).
/// Where the doubled angles cancel, the vertex takes its largest face's angle, as the host's
/// plate fields do ([`vertex_angles_from_faces`]). Fails when the counts differ or an angle
/// is not finite.
pub fn vertex_angles_from_face_angles(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    face_angles_rad: &[f64],
) -> Result<Vec<f64>, StripeError> {
    if face_angles_rad.len() != faces.len() {
        return Err(StripeError::WrongCount {
            given: face_angles_rad.len(),
            what: "face angles".to_string(),
            expected: faces.len(),
            per: "faces",
        });
    }
    if face_angles_rad.iter().any(|theta| !theta.is_finite()) {
        return Err(StripeError::NotFinite("face angle".to_string()));
    }
    let areas = plate_face_areas(vertices, faces);
    Ok(vertex_angles_from_faces(
        vertices.len(),
        faces,
        face_angles_rad,
        &areas,
    ))
}

/// Per-vertex angles of `field`, converting face samples when needed; checks the length and
/// that every angle is finite.
pub fn vertex_angles(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    field: AngleField<'_>,
) -> Result<Vec<f64>, StripeError> {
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
fn check_per_vertex(values: &[f64], vertex_count: usize, what: &str) -> Result<(), StripeError> {
    if values.len() != vertex_count {
        return Err(StripeError::WrongCount {
            given: values.len(),
            what: format!("{what}s"),
            expected: vertex_count,
            per: "vertices",
        });
    }
    if values.iter().any(|a| !a.is_finite()) {
        return Err(StripeError::NotFinite(what.to_string()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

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

    #[test]
    fn cancelling_face_angles_take_the_largest_face() {
        // Vertices 0 and 2 see a 0° face and a 90° face of equal area: the doubled angles
        // cancel and they take the first face's angle (the host's rule), not 0 by accident.
        let vertices = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let faces = [[0, 1, 2], [0, 2, 3]];
        let v = vertex_angles_from_face_angles(&vertices, &faces, &[FRAC_PI_2, 0.0]).unwrap();
        assert_eq!(v[0], FRAC_PI_2);
        assert_eq!(v[2], FRAC_PI_2);
        // Host and plugin agree on the same plate.
        let areas = [0.5, 0.5];
        let host = vertex_angles_from_faces(4, &faces, &[FRAC_PI_2, 0.0], &areas);
        assert_eq!(v, host);
    }
}
