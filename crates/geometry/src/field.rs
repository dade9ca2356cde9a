//! Line fields (METHOD.md §6): directions θ with θ ≡ θ + π, in radians. Face values reach the
//! vertices by averaging doubled angles e^{2iθ}, never raw angles (which break where θ wraps
//! at ±π/2), and layer k of n follows θ_k = θ1 + ((k−1)/(n−1) − ½)·θ2.

use std::f64::consts::{FRAC_PI_2, PI};

/// Wraps a line direction into (−π/2, π/2].
pub fn wrap_line_angle(theta: f64) -> f64 {
    let mut t = theta.rem_euclid(PI);
    if t > FRAC_PI_2 {
        t -= PI;
    }
    t
}

/// `a − b` for line angles, wrapped into (−π/2, π/2]: the smallest turn taking line `b`
/// onto line `a`.
pub fn line_angle_difference(a: f64, b: f64) -> f64 {
    wrap_line_angle(a - b)
}

/// Per-vertex line directions from per-face ones (`theta_face[f]` for `faces[f]`), weighted
/// by `face_weights` (areas): the weighted mean of e^{2iθ} over each vertex's faces, halved
/// back to an angle and wrapped into (−π/2, π/2].
///
/// Contract where the doubled angles cancel (the mean's length is at most 1e-12, as at a
/// singularity of the field): the vertex takes the direction of its heaviest face (the
/// first such face on ties), wrapped. A vertex used by no face gets 0. Faces must index
/// below `vertex_count`; angles and weights should be finite (non-finite ones propagate).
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

/// Line angle at barycentric coordinates `bary` of a triangle with corner angles `corner`
/// (radians): the `bary`-weighted mean of the corners' doubled-angle unit vectors, halved
/// back to an angle in (−π/2, π/2]. Weights `[1.0; 3]` give the corners' plain mean.
/// Where the weighted vectors cancel the angle is that of `atan2` of rounding noise.
pub fn interpolate_line_angle(corner: [f64; 3], bary: [f64; 3]) -> f64 {
    let (mut c, mut s) = (0.0, 0.0);
    for k in 0..3 {
        let (sk, ck) = (2.0 * corner[k]).sin_cos();
        c += bary[k] * ck;
        s += bary[k] * sk;
    }
    0.5 * s.atan2(c)
}

/// The layer offset t_k of 0-based layer `k` of `n`: `k/(n−1) − ½`, from −½ (bottom) to
/// +½ (top); 0 for a single layer.
pub fn layer_fraction(k: usize, n: usize) -> f64 {
    if n > 1 {
        k as f64 / (n - 1) as f64 - 0.5
    } else {
        0.0
    }
}

/// Angle of layer `layer` (1-based, bottom first, of `layer_count`) from θ1 and θ2 (radians,
/// not wrapped): θ1 + t_k·θ2 with t_k from [`layer_fraction`].
pub fn layer_angle(theta1_rad: f64, theta2_rad: f64, layer: usize, layer_count: usize) -> f64 {
    theta1_rad + layer_fraction(layer.saturating_sub(1), layer_count) * theta2_rad
}

/// Field of layer `layer` (1-based, bottom first, of `layer_count`) at each vertex:
/// [`layer_angle`] of the vertex's θ1 and θ2, wrapped into (−π/2, π/2].
pub fn layer_field(
    theta1_vertex: &[f64],
    theta2_vertex: &[f64],
    layer: usize,
    layer_count: usize,
) -> Vec<f64> {
    theta1_vertex
        .iter()
        .zip(theta2_vertex)
        .map(|(&a, &b)| wrap_line_angle(layer_angle(a, b, layer, layer_count)))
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
    fn cancelling_angles_take_the_heaviest_face() {
        // Vertex 0 sees 0° and 90° lines with equal weight: e^{2iθ} = 1 and −1 cancel. It
        // takes the heavier face's line; on a tie, the first face's. Vertex 4 has no face.
        let faces = [[0, 1, 2], [0, 2, 3]];
        let (flat, upright) = (0.0, FRAC_PI_2);
        let tie = vertex_angles_from_faces(5, &faces, &[flat, upright], &[1.0, 1.0]);
        assert_eq!(tie[0], flat);
        assert_eq!(tie[4], 0.0);
        // Unequal weights no longer cancel, so the vertex follows the heavier face.
        let heavier = vertex_angles_from_faces(4, &faces, &[flat, upright], &[1.0, 2.0]);
        assert!(line_angle_difference(heavier[0], upright).abs() < 1e-12);
        // Exact cancellation with unequal weights: two faces at 0° against one at 90°
        // weighing as much as both, on a fan around vertex 0.
        let fan = [[0, 1, 2], [0, 2, 3], [0, 3, 4]];
        let v = vertex_angles_from_faces(5, &fan, &[flat, upright, flat], &[1.0, 2.0, 1.0]);
        assert_eq!(v[0], wrap_line_angle(upright));
        // Vertices 1 and 4 see one face each.
        assert_eq!(v[1], flat);
        assert_eq!(v[4], flat);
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
        assert_eq!(layer_angle(0.2, 1.0, 1, 1), 0.2);
        assert_eq!(layer_fraction(0, 5), -0.5);
        assert_eq!(layer_fraction(4, 5), 0.5);
    }

    #[test]
    fn line_difference_wraps_at_half_turns() {
        assert!((line_angle_difference(0.1, PI - 0.1) - 0.2).abs() < 1e-12);
        assert!((line_angle_difference(-1.5, 1.5) - (PI - 3.0)).abs() < 1e-12);
        assert!((line_angle_difference(2.0 * PI + 0.3, 0.0) - 0.3).abs() < 1e-12);
        assert!(line_angle_difference(1.0, 1.0).abs() < 1e-15);
    }
}
