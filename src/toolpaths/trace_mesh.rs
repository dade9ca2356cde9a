//! The mesh the trajectory plugin traces on, and the field on it that gives every plate face
//! its own direction.
//!
//! Why: the shell model sees one direction per plate face, and a face's printed direction is
//! the mean direction of the curves inside it. A field given at the plate's vertices (linear
//! inside each face) can give a face only the mean of its corners, which differs from the
//! face's designed θ1 by 1.85° on average on the face model (docs/method.md, "Paths that
//! print the field"). So every plate triangle is split into four, and the field, linear
//! from the doubled-angle mean of the faces at the plate's vertices, is offset at every
//! vertex of the split so that each face's mean comes back to its own angle.

use super::field::{vertex_angles_from_faces, wrap_line_angle};
use crate::formats::PlateFile;
use crate::mesh::subdivide::split_faces;
use crate::mesh::Topology;
use crate::{Error, Result};
use shrink_morph_geometry::line_angle_difference;

/// Weight of the offsets' size against the faces' means (a face's own weight in the normal
/// equations is 3⅓): it keeps the offsets bounded where the faces alternate in a pattern
/// that the split cannot reproduce. On the face and beetle designs, 0.1 and 0.05 land within
/// 0.01 % of each other; 0.03 and below let the offsets of a few faces grow past 90° and
/// land farther (docs/method.md, "Paths that print the field").
const OFFSET_DAMPING: f64 = 0.1;

/// Largest difference between a face's angle and its corners' mean that the offsets make up
/// (degrees). Beyond it (at the field's singularities, and faces that the flattening turned
/// far from their neighbours) the linear offsets would turn the field past a right angle
/// along a part's edge; 30° lands closest on the face model (20° and 45° farther).
const MAX_FITTED_DIFFERENCE_DEG: f64 = 30.0;

/// Conjugate-gradient iterations of the midpoint fit; the system is well conditioned by
/// [`OFFSET_DAMPING`], so this many reach round-off on every paper model.
const FIT_ITERATIONS: usize = 200;

/// The plate split 1:4: vertex `v < n` is plate vertex `v`; vertex `n + e` is the midpoint of
/// plate edge `e`.
pub struct TraceMesh {
    /// Vertices in plate coordinates (mm).
    pub vertices: Vec<[f64; 2]>,
    /// Counter-clockwise triangles, four per plate face (corners' first, then the middle one).
    pub faces: Vec<[usize; 3]>,
    plate_faces: Vec<[usize; 3]>,
    plate_areas: Vec<f64>,
    edges: Vec<[usize; 2]>,
    face_edges: Vec<[usize; 3]>,
}

impl TraceMesh {
    /// Splits `plate`. Fails when its faces do not form an oriented manifold.
    pub fn new(plate: &PlateFile) -> Result<Self> {
        let topology = Topology::build(plate.vertices.len(), &plate.faces)
            .map_err(|e| Error::computation("toolpaths", format!("plate mesh: {e}")))?;
        let n = plate.vertices.len();
        let mut vertices = plate.vertices.clone();
        vertices.extend(topology.edges.iter().map(|&[a, b]| {
            let (p, q) = (plate.vertices[a], plate.vertices[b]);
            [0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])]
        }));
        let faces = split_faces(&plate.faces, &topology.face_edges, n);
        Ok(TraceMesh {
            vertices,
            faces,
            plate_faces: plate.faces.clone(),
            plate_areas: plate.face_areas(),
            edges: topology.edges,
            face_edges: topology.face_edges,
        })
    }

    /// The field on this mesh (radians, one per vertex, wrapped into (−π/2, π/2]) whose mean
    /// over each plate face is `face_angles[f]` (one line angle per plate face), as closely as
    /// the split allows: from the plate vertices' area-weighted doubled-angle mean of their
    /// faces, interpolated linearly to the midpoints, every vertex takes the smallest offset
    /// (damped, [`OFFSET_DAMPING`]) that makes up each face's difference from its corners'
    /// mean, up to [`MAX_FITTED_DIFFERENCE_DEG`].
    pub fn field(&self, face_angles: &[f64]) -> Vec<f64> {
        let n = self.vertices.len() - self.edges.len();
        let at_vertices =
            vertex_angles_from_faces(n, &self.plate_faces, face_angles, &self.plate_areas);
        // Linear along each edge: the midpoint is its ends' mean (as line angles).
        let linear: Vec<f64> = self
            .edges
            .iter()
            .map(|&[a, b]| {
                at_vertices[a] + 0.5 * line_angle_difference(at_vertices[b], at_vertices[a])
            })
            .collect();
        // A face's mean over its four parts is (Σ corners + 3 Σ midpoints)/12; from the
        // linear field (mean: the corners' mean) offsets x change 4 × the mean by
        // Σ x_corner/3 + Σ x_midpoint.
        let wanted: Vec<f64> = self
            .plate_faces
            .iter()
            .zip(face_angles)
            .map(|(face, &angle)| {
                let base = at_vertices[face[0]];
                let mean = base
                    + (line_angle_difference(at_vertices[face[1]], base)
                        + line_angle_difference(at_vertices[face[2]], base))
                        / 3.0;
                let limit = MAX_FITTED_DIFFERENCE_DEG.to_radians();
                4.0 * line_angle_difference(angle, mean).clamp(-limit, limit)
            })
            .collect();
        let offsets = self.offsets(&wanted);
        at_vertices
            .iter()
            .chain(&linear)
            .zip(&offsets)
            .map(|(l, o)| wrap_line_angle(l + o))
            .collect()
    }

    /// The smallest offsets x (one per vertex of this mesh) with (A x)_f = wanted_f, damped:
    /// x = Aᵀλ with (AAᵀ + μI)λ = wanted, solved by conjugate gradients; row f of A has 1/3
    /// at the face's corners and 1 at its midpoints.
    fn offsets(&self, wanted: &[f64]) -> Vec<f64> {
        let n = self.vertices.len() - self.edges.len();
        let rows = |f: usize| {
            let corners = self.plate_faces[f].map(|v| (v, 1.0 / 3.0));
            let mids = self.face_edges[f].map(|e| (n + e, 1.0));
            corners.into_iter().chain(mids)
        };
        let spread = |lambda: &[f64]| {
            let mut x = vec![0.0; self.vertices.len()];
            for (f, l) in lambda.iter().enumerate() {
                for (i, w) in rows(f) {
                    x[i] += w * l;
                }
            }
            x
        };
        let apply = |lambda: &[f64]| -> Vec<f64> {
            let x = spread(lambda);
            (0..lambda.len())
                .map(|f| rows(f).map(|(i, w)| w * x[i]).sum::<f64>() + OFFSET_DAMPING * lambda[f])
                .collect()
        };
        let lambda = conjugate_gradient(&apply, wanted, FIT_ITERATIONS);
        spread(&lambda)
    }
}

/// Solves `apply(x) = b` for a symmetric positive definite `apply` from x = 0, stopping at a
/// residual of 1e-12 of |b| or after `iterations`.
fn conjugate_gradient(
    apply: &impl Fn(&[f64]) -> Vec<f64>,
    b: &[f64],
    iterations: usize,
) -> Vec<f64> {
    let dot = |u: &[f64], v: &[f64]| u.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
    let mut x = vec![0.0; b.len()];
    let mut r = b.to_vec();
    let mut p = r.clone();
    let mut rr = dot(&r, &r);
    let stop = 1e-24 * rr;
    for _ in 0..iterations {
        if rr <= stop || rr == 0.0 {
            break;
        }
        let ap = apply(&p);
        let step = rr / dot(&p, &ap);
        for i in 0..x.len() {
            x[i] += step * p[i];
            r[i] -= step * ap[i];
        }
        let next = dot(&r, &r);
        let beta = next / rr;
        rr = next;
        for (pi, ri) in p.iter_mut().zip(&r) {
            *pi = ri + beta * *pi;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes;

    fn disc_plate() -> PlateFile {
        let mesh = shapes::disc(20.0, 6).unwrap();
        let vertices: Vec<[f64; 2]> = mesh.positions.iter().map(|p| [p.x, p.y]).collect();
        let faces = mesh.faces.clone();
        let theta1 = (0..faces.len())
            .map(|f| 0.3 * (f as f64 * 1.7).sin())
            .collect();
        let theta2 = vec![0.0; vertices.len()];
        PlateFile::new(vertices, faces, theta1, theta2, None)
    }

    /// Mean of the split field over plate face `f` (its four parts have equal areas).
    fn face_mean(mesh: &TraceMesh, field: &[f64], f: usize) -> f64 {
        let parts = &mesh.faces[4 * f..4 * f + 4];
        let base = field[parts[0][0]];
        let sum: f64 = parts
            .iter()
            .flat_map(|t| t.iter())
            .map(|&v| line_angle_difference(field[v], base))
            .sum();
        base + sum / 12.0
    }

    #[test]
    fn the_split_field_gives_each_face_its_own_mean() {
        let plate = disc_plate();
        let mesh = TraceMesh::new(&plate).unwrap();
        assert_eq!(mesh.faces.len(), 4 * plate.faces.len());
        let field = mesh.field(&plate.theta1);
        let at_vertices = plate.vertex_theta1();
        let (mut before, mut after) = (0.0f64, 0.0f64);
        for (f, face) in plate.faces.iter().enumerate() {
            let corners: f64 = face.iter().map(|&v| at_vertices[v]).sum::<f64>() / 3.0;
            before += (corners - plate.theta1[f]).abs();
            after += line_angle_difference(face_mean(&mesh, &field, f), plate.theta1[f]).abs();
        }
        assert!(
            after < 0.2 * before,
            "mean error {after} against {before} at the corners"
        );
    }

    #[test]
    fn a_uniform_field_stays_uniform_and_every_part_is_counter_clockwise() {
        let plate = disc_plate();
        let mesh = TraceMesh::new(&plate).unwrap();
        let field = mesh.field(&vec![0.4; plate.faces.len()]);
        assert!(field.iter().all(|a| (a - 0.4).abs() < 1e-9));
        for t in &mesh.faces {
            let [a, b, c] = t.map(|v| mesh.vertices[v]);
            let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            assert!(cross > 0.0);
        }
    }
}
