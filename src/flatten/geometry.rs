//! Per-face differential geometry of the target surface used by every flattening step
//! (METHOD.md §2): the gradients of the linear hat functions in each triangle's own 2D frame,
//! face areas, the cotangent Laplacian assembled from them, and the closed-form 2×2 singular
//! value decomposition of the surface → plate Jacobian.
//!
//! The Jacobian of face f, J = ∇(plate position) in the triangle's frame, is written through
//! its four *conformal invariants* `[E, H, F, G]`:
//! J = [[E + F, G − H], [G + H, E − F]] = (similarity with scale Q = |(E, H)|, angle β =
//! atan2(H, E)) + (anti-similarity with scale R = |(F, G)|, axis angle γ = atan2(G, F)).
//! Then σ_big = Q + R, σ_small = Q − R (negative when the face is flipped), and the left
//! singular vector of σ_big (the path direction θ1, in plate coordinates) has angle (β + γ)/2.
//! Both the local step and the Newton derivatives work in these coordinates.

use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;

/// Per-face data of the target surface, fixed during flattening.
#[derive(Debug, Clone)]
pub struct SurfaceFrames {
    /// Gradient, in the face's own orthonormal 2D frame, of the hat function of each corner
    /// (mm⁻¹). The Jacobian row of a scalar field u is Σ_k u_k · grads[f][k].
    pub grads: Vec<[Vector2<f64>; 3]>,
    /// Face areas (mm²).
    pub areas: Vec<f64>,
    /// Faces (vertex indices) the frames were built for.
    pub faces: Vec<[usize; 3]>,
}

impl SurfaceFrames {
    /// Builds the frames of `faces` over 3D `positions`. Returns the first face whose area
    /// is not positive and finite relative to its edge lengths as the error.
    pub fn new(positions: &[Vector3<f64>], faces: &[[usize; 3]]) -> Result<Self, usize> {
        let mut grads = Vec::with_capacity(faces.len());
        let mut areas = Vec::with_capacity(faces.len());
        for (fi, face) in faces.iter().enumerate() {
            let [p0, p1, p2] = face.map(|v| positions[v]);
            let e1 = p1 - p0;
            let e2 = p2 - p0;
            let normal = e1.cross(&e2);
            let double_area = normal.norm();
            let scale = e1.norm_squared().max(e2.norm_squared());
            // A sliver whose area vanishes relative to its edges has no usable frame.
            if !(double_area.is_finite() && double_area > 1e-14 * scale) {
                return Err(fi);
            }
            let u = e1 / e1.norm();
            let v = normal.cross(&u) / double_area;
            // Corner 1 at (|e1|, 0), corner 2 at (e2·u, e2·v) in the frame; X = [c1 c2].
            let (x1, x2, y2) = (e1.norm(), e2.dot(&u), e2.dot(&v));
            let det = x1 * y2;
            // Rows of X⁻¹ are the gradients of the hat functions of corners 1 and 2.
            let g1 = Vector2::new(y2, -x2) / det;
            let g2 = Vector2::new(0.0, x1) / det;
            grads.push([-g1 - g2, g1, g2]);
            areas.push(0.5 * double_area);
        }
        Ok(SurfaceFrames {
            grads,
            areas,
            faces: faces.to_vec(),
        })
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Sum of face areas (mm²).
    pub fn total_area(&self) -> f64 {
        self.areas.iter().sum()
    }

    /// Conformal invariants `[E, H, F, G]` of the Jacobian of face `f` under `plate`.
    pub fn invariants(&self, f: usize, plate: &[Vector2<f64>]) -> [f64; 4] {
        let (mut a, mut b, mut c, mut d) = (0.0, 0.0, 0.0, 0.0);
        for (k, &v) in self.faces[f].iter().enumerate() {
            let g = self.grads[f][k];
            let p = plate[v];
            a += p.x * g.x;
            b += p.x * g.y;
            c += p.y * g.x;
            d += p.y * g.y;
        }
        jacobian_to_invariants([a, b, c, d])
    }

    /// Local 3×3 cotangent-Laplacian block of face `f` (row-major), A_f ∇φ_i·∇φ_j: the
    /// Laplacian L = Σ_f of these blocks is positive semi-definite.
    // TODO(merge): use crate::mesh::operators::cotangent_laplacian once merged; this is the
    // same matrix written through hat-function gradients (A ∇φ_i·∇φ_j = −½ cot θ_k).
    pub fn laplacian_block(&self, f: usize) -> [f64; 9] {
        let mut block = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                block[3 * i + j] = self.areas[f] * self.grads[f][i].dot(&self.grads[f][j]);
            }
        }
        block
    }
}

/// `[E, H, F, G]` of the 2×2 matrix `[[a, b], [c, d]]` given row-major as `[a, b, c, d]`.
pub fn jacobian_to_invariants([a, b, c, d]: [f64; 4]) -> [f64; 4] {
    [0.5 * (a + d), 0.5 * (c - b), 0.5 * (a - d), 0.5 * (b + c)]
}

/// Row-major `[a, b, c, d]` of the 2×2 matrix with invariants `[E, H, F, G]`.
pub fn invariants_to_jacobian([e, h, f, g]: [f64; 4]) -> [f64; 4] {
    [e + f, g - h, g + h, e - f]
}

/// Signed singular values `(σ_big, σ_small)` of a Jacobian given by its invariants;
/// σ_small < 0 when the face is mirrored.
pub fn singular_values([e, h, f, g]: [f64; 4]) -> (f64, f64) {
    // sqrt of squares: libm's hypot is several times slower and overflow cannot occur here.
    let q = (e * e + h * h).sqrt();
    let r = (f * f + g * g).sqrt();
    (q + r, q - r)
}

/// Angle (rad, in (−π/2, π/2]) in plate coordinates of the left singular vector of σ_big:
/// the direction along which the plate is most stretched relative to the surface.
pub fn big_direction([e, h, f, g]: [f64; 4]) -> f64 {
    // e^{2iα} = e^{iβ}·e^{iγ}; the complex product keeps the angle a line direction.
    let re = e * f - h * g;
    let im = e * g + h * f;
    normalize_line_angle(0.5 * im.atan2(re))
}

/// Maps any angle to the representative of its line direction in (−π/2, π/2].
pub fn normalize_line_angle(theta_rad: f64) -> f64 {
    let half_turn = std::f64::consts::PI;
    let mut t = theta_rad.rem_euclid(half_turn);
    if t > 0.5 * half_turn {
        t -= half_turn;
    }
    t
}

/// Signed area of the plate triangle `face` (positive when counter-clockwise).
pub fn signed_area_2d(plate: &[Vector2<f64>], face: &[usize; 3]) -> f64 {
    let [a, b, c] = face.map(|v| plate[v]);
    let (u, w) = (b - a, c - a);
    0.5 * (u.x * w.y - u.y * w.x)
}

/// The fraction of a step the flattening keeps when a full step would turn a face over:
/// the face then keeps a fifth of the area it had at the start of the step, or more.
pub const INJECTIVE_STEP_SAFETY: f64 = 0.8;

/// Largest `t` in (0, 1] such that every face of `faces` that is counter-clockwise in `from`
/// stays counter-clockwise (positive area) all along `from + s·(to − from)`, s ≤ `t`: 1 when
/// no face degenerates on the way, otherwise [`INJECTIVE_STEP_SAFETY`] times the first `s`
/// at which one would. A face's doubled area along the step is a quadratic in `s`, so the
/// bound is exact. Faces already degenerate or clockwise in `from` do not limit the step.
pub fn injective_step(from: &[Vector2<f64>], to: &[Vector2<f64>], faces: &[[usize; 3]]) -> f64 {
    faces
        .par_iter()
        .with_min_len(1024)
        .map(|face| {
            let [a, b, c] = face.map(|v| from[v]);
            let [da, db, dc] = face.map(|v| to[v] - from[v]);
            let cross = |p: Vector2<f64>, q: Vector2<f64>| p.x * q.y - p.y * q.x;
            let (u, w, du, dw) = (b - a, c - a, db - da, dc - da);
            let c0 = cross(u, w);
            // Also NaN: a face that is not counter-clockwise now does not limit the step.
            if c0.is_nan() || c0 <= 0.0 {
                return 1.0;
            }
            first_zero_in_unit_interval(cross(du, dw), cross(u, dw) + cross(du, w), c0)
                .map_or(1.0, |s| INJECTIVE_STEP_SAFETY * s)
        })
        .reduce(|| 1.0, f64::min)
}

/// The smallest root in (0, 1] of q(s) = a·s² + b·s + c (c > 0), if q reaches zero there.
fn first_zero_in_unit_interval(a: f64, b: f64, c: f64) -> Option<f64> {
    let roots = if a == 0.0 {
        [-c / b, f64::NAN]
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        // The cancellation-free pair of roots (accurate for tiny a too).
        let q = -0.5 * (b + b.signum() * disc.sqrt());
        [q / a, c / q]
    };
    roots
        .into_iter()
        .filter(|s| *s > 0.0 && *s <= 1.0)
        .min_by(f64::total_cmp)
}

/// Dual cotangent weight of every edge for the face-based smoothness term (paper eq. 12):
/// the cotangent weight of the dual edge joining the incenters of the two faces, in the
/// triangles it forms with each endpoint: ½ (cot((a + b)/2) + cot((c + d)/2)), a, b the
/// angles of the two faces at one endpoint and c, d at the other. Boundary edges get 0.
/// Negative weights (an endpoint whose two angles sum past π) are clamped to 0 because they
/// would reward misaligned neighbours.
pub fn dual_cotan_weights(
    positions: &[Vector3<f64>],
    faces: &[[usize; 3]],
    edges: &[[usize; 2]],
    edge_faces: &[[Option<usize>; 2]],
) -> Vec<f64> {
    let corner_angle = |face: usize, at: usize, toward: usize| -> f64 {
        let apex = faces[face]
            .iter()
            .copied()
            .find(|&v| v != at && v != toward)
            .unwrap_or(at);
        let u = positions[toward] - positions[at];
        let w = positions[apex] - positions[at];
        u.cross(&w).norm().atan2(u.dot(&w))
    };
    edges
        .iter()
        .zip(edge_faces)
        .map(|(&[t, h], ef)| match ef {
            [Some(f), Some(g)] => {
                let at_t = 0.5 * (corner_angle(*f, t, h) + corner_angle(*g, t, h));
                let at_h = 0.5 * (corner_angle(*f, h, t) + corner_angle(*g, h, t));
                let cot = |x: f64| x.cos() / x.sin();
                (0.5 * (cot(at_t) + cot(at_h))).max(0.0)
            }
            _ => 0.0,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted_triangle() -> (Vec<Vector3<f64>>, Vec<[usize; 3]>) {
        (
            vec![
                Vector3::new(0.3, -0.2, 0.1),
                Vector3::new(2.0, 0.4, -0.5),
                Vector3::new(0.7, 1.9, 0.8),
            ],
            vec![[0, 1, 2]],
        )
    }

    #[test]
    fn gradients_reproduce_linear_functions() {
        let (pos, faces) = tilted_triangle();
        let frames = SurfaceFrames::new(&pos, &faces).unwrap();
        // A linear function u(x) = k·x restricted to the plane has gradient equal to the
        // tangential part of k; its norm must match.
        let k = Vector3::new(0.4, -1.3, 0.7);
        let n = (pos[1] - pos[0]).cross(&(pos[2] - pos[0])).normalize();
        let tangential = k - n * n.dot(&k);
        let grad: Vector2<f64> = (0..3).map(|i| frames.grads[0][i] * k.dot(&pos[i])).sum();
        assert!((grad.norm() - tangential.norm()).abs() < 1e-12);
        let area = 0.5 * (pos[1] - pos[0]).cross(&(pos[2] - pos[0])).norm();
        assert!((frames.areas[0] - area).abs() < 1e-12);
    }

    #[test]
    fn isometric_unfolding_has_unit_singular_values_and_correct_orientation() {
        let (pos, faces) = tilted_triangle();
        let frames = SurfaceFrames::new(&pos, &faces).unwrap();
        // Unfold the triangle isometrically and counter-clockwise into the plane.
        let (e1, e2) = (pos[1] - pos[0], pos[2] - pos[0]);
        let u = e1.normalize();
        let v = e1.cross(&e2).cross(&e1).normalize();
        let plate: Vec<Vector2<f64>> = pos
            .iter()
            .map(|p| Vector2::new((p - pos[0]).dot(&u), (p - pos[0]).dot(&v)))
            .collect();
        let (big, small) = singular_values(frames.invariants(0, &plate));
        assert!((big - 1.0).abs() < 1e-12 && (small - 1.0).abs() < 1e-12);
        // Mirroring the plate flips the sign of σ_small.
        let mirrored: Vec<Vector2<f64>> = plate.iter().map(|p| Vector2::new(-p.x, p.y)).collect();
        let (_, small) = singular_values(frames.invariants(0, &mirrored));
        assert!((small + 1.0).abs() < 1e-12);
    }

    #[test]
    fn closed_form_svd_matches_nalgebra() {
        let m = nalgebra::Matrix2::new(1.3, -0.4, 0.9, 0.2);
        let inv = jacobian_to_invariants([m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]]);
        let (big, small) = singular_values(inv);
        let svd = m.svd(true, false);
        assert!((big - svd.singular_values[0]).abs() < 1e-12);
        assert!((small.abs() - svd.singular_values[1]).abs() < 1e-12);
        let u = svd.u.unwrap().column(0).into_owned();
        let alpha = big_direction(inv);
        // Same line: |cross| = 0.
        assert!((u.x * alpha.sin() - u.y * alpha.cos()).abs() < 1e-12);
        assert_eq!(
            invariants_to_jacobian(inv).map(|x| (x * 1e12).round()),
            [1.3, -0.4, 0.9, 0.2].map(|x: f64| (x * 1e12).round())
        );
    }

    #[test]
    fn line_angles_are_normalized_to_half_open_interval() {
        use std::f64::consts::PI;
        assert!((normalize_line_angle(-PI / 2.0) - PI / 2.0).abs() < 1e-15);
        assert!((normalize_line_angle(PI / 2.0) - PI / 2.0).abs() < 1e-15);
        assert!((normalize_line_angle(0.3 + PI) - 0.3).abs() < 1e-12);
        assert!((normalize_line_angle(0.3 - 3.0 * PI) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn injective_step_stops_short_of_the_first_turned_over_face() {
        let from = [
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(0.0, 1.0),
        ];
        let faces = [[0, 1, 2]];
        // The apex moves straight down through the base: the area is zero at s = ½.
        let mut to = from;
        to[2] = Vector2::new(0.0, -1.0);
        let t = injective_step(&from, &to, &faces);
        assert!((t - INJECTIVE_STEP_SAFETY * 0.5).abs() < 1e-15, "{t}");
        // A rotation keeps the area (a quadratic that never reaches zero): the whole step.
        let turned = from.map(|p| Vector2::new(-p.y, p.x));
        assert_eq!(injective_step(&from, &turned, &faces), 1.0);
        // Two corners crossing: zero where the quadratic first vanishes, not the linear guess.
        let mut swap = from;
        swap[1] = Vector2::new(0.0, 1.0);
        swap[2] = Vector2::new(1.0, 0.0);
        let t = injective_step(&from, &swap, &faces);
        let area = |s: f64| {
            let p: Vec<_> = from
                .iter()
                .zip(&swap)
                .map(|(a, b)| a + (b - a) * s)
                .collect();
            signed_area_2d(&p, &faces[0])
        };
        assert!(
            area(t / INJECTIVE_STEP_SAFETY - 1e-9) > 0.0
                && area(t / INJECTIVE_STEP_SAFETY + 1e-9) < 0.0
        );
    }

    #[test]
    fn dual_weight_of_equilateral_pair_is_cot_60() {
        let s = 3f64.sqrt() / 2.0;
        let pos = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.5, s, 0.0),
            Vector3::new(0.5, -s, 0.0),
        ];
        let faces = vec![[0, 1, 2], [1, 0, 3]];
        let edges = vec![[0, 1]];
        let ef = vec![[Some(0), Some(1)]];
        let w = dual_cotan_weights(&pos, &faces, &edges, &ef);
        assert!((w[0] - 1.0 / 3f64.sqrt()).abs() < 1e-12);
    }
}
