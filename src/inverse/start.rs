//! A start for the θ2 optimization read off the target's curvature.
//!
//! Why: θ2 = 0 can start the optimization far from the target, where Gauss-Newton crawls. The
//! top's θ2 = 0 plate lands 6.18 / 52.55 % off and its first 17 steps take the line search's
//! short steps (docs/method.md, "The θ2 optimization's start"). Each face's designed rest
//! curvature B̄(θ2) is known in closed form from the laminate, and the target's second
//! fundamental form in plate coordinates is what the equilibrium tries to give B̄; the θ2 whose
//! B̄ is nearest it, face by face, is a start that already bends each region the right way.

use crate::mesh::TriMesh;
use crate::simulate::ShellModel;
use nalgebra::Matrix2;

/// Samples of θ2 per radian of the searched range (the fit's resolution is 1/200 rad).
const SAMPLES_PER_RAD: f64 = 200.0;

/// θ2 per vertex (radians, within ±`limit_rad`, and within ±π/2 whatever the limit) whose
/// designed rest curvature is nearest, face by face in the Frobenius norm, the target's second
/// fundamental form in the plate's path frame; each vertex takes the area-weighted mean of its
/// faces' values. Faces whose stencil lacks a neighbour measure only part of the curvature:
/// they count only at vertices that no complete face touches. `target` has `model`'s vertices
/// and faces.
pub fn curvature_matched_theta2(model: &ShellModel, target: &TriMesh, limit_rad: f64) -> Vec<f64> {
    let range = limit_rad.clamp(0.0, std::f64::consts::FRAC_PI_2);
    let steps = (2.0 * range * SAMPLES_PER_RAD).ceil().max(1.0) as usize;
    let samples: Vec<(f64, Matrix2<f64>)> = (0..=steps)
        .map(|i| {
            let theta2 = -range + 2.0 * range * i as f64 / steps as f64;
            (theta2, model.rest_second_form(theta2))
        })
        .collect();
    let n = target.vertex_count();
    // Per vertex: (weighted sum, weight) over complete faces, then over partial ones.
    let mut complete = vec![(0.0, 0.0); n];
    let mut partial = vec![(0.0, 0.0); n];
    for (f, face) in target.faces.iter().enumerate() {
        let form = model.pulled_back_shape_operator(f, &target.positions);
        let nearest = samples
            .iter()
            .map(|(theta2, rest)| (*theta2, (form - rest).norm_squared()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0.0, |(theta2, _)| theta2);
        let sums = if model.stencil_vertices(f).iter().all(Option::is_some) {
            &mut complete
        } else {
            &mut partial
        };
        let area = target.face_area(f);
        for &v in face {
            sums[v].0 += area * nearest;
            sums[v].1 += area;
        }
    }
    complete
        .iter()
        .zip(&partial)
        .map(|(&c, &p)| {
            let (sum, weight) = if c.1 > 0.0 { c } else { p };
            if weight > 0.0 {
                sum / weight
            } else {
                0.0
            }
        })
        .collect()
}
