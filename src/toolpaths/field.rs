//! Per-layer direction fields on the plate (METHOD.md §6): θ_k = θ1 + ((k−1)/(n−1) − ½)·θ2.
//!
//! The line-field arithmetic (wrapping, doubled-angle averaging, the layer blend) lives in
//! `shrink-morph-geometry`, shared with the stripes plugin; this module applies it to a
//! [`PlateFile`].

use crate::formats::PlateFile;
use shrink_morph_geometry::layer_fraction;
pub use shrink_morph_geometry::{vertex_angles_from_faces, wrap_line_angle};

/// The designed direction of each face and layer (0-based, bottom first), as the shell
/// model sees it: θ1 + t_k·θ2, with the face's θ1 and the mean of its corners' θ2 (radians).
pub fn designed_face_angles(plate: &PlateFile, layers: usize) -> Vec<Vec<f64>> {
    plate
        .faces
        .iter()
        .zip(&plate.theta1)
        .map(|(face, &theta1)| {
            let theta2 = face.iter().map(|&v| plate.theta2[v]).sum::<f64>() / 3.0;
            (0..layers)
                .map(|k| theta1 + layer_fraction(k, layers) * theta2)
                .collect()
        })
        .collect()
}

/// Field of layer `layer` (1-based, bottom first) of `layer_count` at each vertex, wrapped
/// into (−π/2, π/2]: see [`shrink_morph_geometry::layer_field`].
pub fn layer_field(
    theta1_vertex: &[f64],
    theta2_vertex: &[f64],
    layer: u32,
    layer_count: u32,
) -> Vec<f64> {
    shrink_morph_geometry::layer_field(
        theta1_vertex,
        theta2_vertex,
        layer as usize,
        layer_count as usize,
    )
}
