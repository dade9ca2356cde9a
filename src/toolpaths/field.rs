//! Per-layer direction fields on the plate (METHOD.md §6): θ_k = θ1 + ((k−1)/(n−1) − ½)·θ2.
//!
//! θ1 is a line field (θ ≡ θ + π), so face values reach the vertices by averaging doubled
//! angles e^{2iθ}, never raw angles (which break where θ wraps at ±π/2).

use crate::formats::PlateFile;
use crate::simulate::laminate::layer_fraction;
use std::f64::consts::{FRAC_PI_2, PI};

/// Wraps a line direction into (−π/2, π/2].
pub fn wrap_line_angle(theta: f64) -> f64 {
    let mut t = theta.rem_euclid(PI);
    if t > FRAC_PI_2 {
        t -= PI;
    }
    t
}

/// Per-vertex line directions from per-face ones, weighted by `face_weights` (areas).
/// A vertex whose faces cancel out (a singularity) takes the direction of its heaviest face.
pub fn vertex_angles_from_faces(
    vertex_count: usize,
    faces: &[[usize; 3]],
    theta_face: &[f64],
    face_weights: &[f64],
) -> Vec<f64> {
    let mut sum = vec![(0.0f64, 0.0f64); vertex_count];
    let mut heaviest = vec![(f64::NEG_INFINITY, 0.0f64); vertex_count];
    for ((face, &theta), &w) in faces.iter().zip(theta_face).zip(face_weights) {
        let (s, c) = (2.0 * theta).sin_cos();
        for &v in face {
            sum[v].0 += w * c;
            sum[v].1 += w * s;
            if w > heaviest[v].0 {
                heaviest[v] = (w, theta);
            }
        }
    }
    sum.iter()
        .zip(&heaviest)
        .map(|(&(c, s), &(_, fallback))| {
            if c.hypot(s) > 1e-12 {
                wrap_line_angle(0.5 * s.atan2(c))
            } else {
                wrap_line_angle(fallback)
            }
        })
        .collect()
}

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

/// Field of layer `layer` (1-based, bottom first) of `layer_count` at each vertex.
pub fn layer_field(
    theta1_vertex: &[f64],
    theta2_vertex: &[f64],
    layer: u32,
    layer_count: u32,
) -> Vec<f64> {
    let t = if layer_count > 1 {
        f64::from(layer - 1) / f64::from(layer_count - 1) - 0.5
    } else {
        0.0
    };
    theta1_vertex
        .iter()
        .zip(theta2_vertex)
        .map(|(a, b)| wrap_line_angle(a + t * b))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubled_angle_average_handles_the_wrap() {
        // Two faces at +89° and −89° are nearly the same line direction: the vertex must be
        // near ±90°, not 0° as a raw average gives.
        let faces = [[0, 1, 2], [0, 2, 3]];
        let d = 89f64.to_radians();
        let v = vertex_angles_from_faces(4, &faces, &[d, -d], &[1.0, 1.0]);
        assert!((v[0].abs() - FRAC_PI_2).abs() < 1e-9, "{}", v[0]);
        // θ and θ + π give identical results.
        let w = vertex_angles_from_faces(4, &faces, &[d + PI, -d - 3.0 * PI], &[1.0, 1.0]);
        for (a, b) in v.iter().zip(&w) {
            assert!((2.0 * (a - b)).sin().abs() < 1e-12);
        }
        // Weights matter: a heavier face pulls the average.
        let u = vertex_angles_from_faces(4, &faces, &[0.0, 0.4], &[3.0, 1.0]);
        assert!(u[0] > 0.0 && u[0] < 0.2);
    }

    #[test]
    fn layer_fields_span_theta2_and_average_to_theta1() {
        let t1 = [0.1, -0.3];
        let t2 = [0.4, 0.2];
        let first = layer_field(&t1, &t2, 1, 10);
        let last = layer_field(&t1, &t2, 10, 10);
        assert!((first[0] - (0.1 - 0.2)).abs() < 1e-12);
        assert!((last[0] - (0.1 + 0.2)).abs() < 1e-12);
        assert!(((first[1] + last[1]) / 2.0 - t1[1]).abs() < 1e-12);
        assert!((wrap_line_angle(FRAC_PI_2 + 0.1) - (-FRAC_PI_2 + 0.1)).abs() < 1e-12);
    }
}
