//! Flat plate meshes for the stripe solver (METHOD.md §6): input validation, edge
//! connectivity, adaptive refinement to the chosen resolution, cotangent weights and lumped
//! vertex areas. Connectivity, areas and cotangents come from `shrink-morph-geometry`, the
//! same code the host uses.

use shrink_morph_geometry::{
    interpolate_line_angle, line_angle_difference, lumped_mass_from_areas, plate_corner_cotangents,
    plate_face_areas, triangle_area, EdgeTable, TopologyError,
};

use crate::StripeError;

/// A triangulated flat plate with edge connectivity.
#[derive(Debug, Clone)]
pub(crate) struct PlateMesh {
    /// Plate positions in mm.
    pub positions: Vec<[f64; 2]>,
    /// Triangles as vertex indices.
    pub faces: Vec<[usize; 3]>,
    /// Unique edges `[lo, hi]` with `lo < hi`.
    pub edges: Vec<[usize; 2]>,
    /// Edge opposite each corner: `face_edges[f][k]` joins corners `k+1` and `k+2`.
    pub face_edges: Vec<[usize; 3]>,
    /// Faces on each side of an edge; the second is `None` on the boundary.
    pub edge_faces: Vec<[Option<usize>; 2]>,
}

fn edge_length(positions: &[[f64; 2]], [a, b]: [usize; 2]) -> f64 {
    let (p, q) = (positions[a], positions[b]);
    (q[0] - p[0]).hypot(q[1] - p[1])
}

/// Checks indices, finiteness and degeneracy of a plate given by the caller.
pub(crate) fn validate_plate(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
) -> Result<(), StripeError> {
    if vertices.is_empty() || faces.is_empty() {
        return Err(StripeError::EmptyPlate);
    }
    if let Some(v) = vertices
        .iter()
        .position(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return Err(StripeError::VertexNotFinite(v + 1));
    }
    for (f, face) in faces.iter().enumerate() {
        if face.iter().any(|&v| v >= vertices.len()) {
            return Err(StripeError::VertexOutOfRange {
                face: f + 1,
                vertex_count: vertices.len(),
            });
        }
        if face[0] == face[1] || face[1] == face[2] || face[0] == face[2] {
            return Err(StripeError::RepeatedVertex(f + 1));
        }
        let area = triangle_area(vertices[face[0]], vertices[face[1]], vertices[face[2]]);
        if area.is_nan() || area <= 0.0 {
            return Err(StripeError::ZeroArea(f + 1));
        }
    }
    Ok(())
}

impl PlateMesh {
    /// Builds the edge table; fails when an edge is shared by more than two faces.
    pub fn new(positions: Vec<[f64; 2]>, faces: Vec<[usize; 3]>) -> Result<Self, StripeError> {
        let table = EdgeTable::build(&faces).map_err(|e| match e {
            TopologyError::NonManifoldEdge { a, b } => {
                StripeError::NonManifoldEdge { a: a + 1, b: b + 1 }
            }
            other => StripeError::Topology(other),
        })?;
        Ok(PlateMesh {
            positions,
            faces,
            edges: table.edges,
            face_edges: table.face_edges,
            edge_faces: table.edge_faces,
        })
    }

    /// Length of edge `e` in mm.
    pub fn edge_length(&self, e: usize) -> f64 {
        edge_length(&self.positions, self.edges[e])
    }

    /// True when edge `e` has a face on one side only.
    pub fn is_boundary_edge(&self, e: usize) -> bool {
        self.edge_faces[e][1].is_none()
    }

    /// Cotangent weight per edge, `(cot α + cot β)/2`, clamped at zero so the connection
    /// Laplacian stays positive semi-definite on meshes with obtuse triangles.
    ///
    /// With `anisotropy = Some((vertex_angles, a))`, each face is first compressed by `1/a`
    /// along its field direction (the doubled-angle mean of its corners): the weights are
    /// then those of the Dirichlet energy `a·(∂u/∂t)² + (1/a)·(∂u/∂n)²` (t along the field),
    /// which makes a phase that drifts along the stripes (misalignment) `a²` times as costly
    /// as a phase that drifts across them (uneven spacing).
    pub fn cotangent_weights(&self, anisotropy: Option<(&[f64], f64)>) -> Vec<f64> {
        let mut weights = vec![0.0; self.edges.len()];
        for (face, fe) in self.faces.iter().zip(&self.face_edges) {
            let mut corners = face.map(|v| self.positions[v]);
            if let Some((angles, along_weight)) = anisotropy {
                let theta = interpolate_line_angle(face.map(|v| angles[v]), [1.0; 3]);
                let (sin, cos) = theta.sin_cos();
                for p in &mut corners {
                    let along = cos * p[0] + sin * p[1];
                    let across = -sin * p[0] + cos * p[1];
                    *p = [along / along_weight, across];
                }
            }
            let cot = plate_corner_cotangents(corners);
            for k in 0..3 {
                weights[fe[k]] += 0.5 * cot[k];
            }
        }
        weights.iter_mut().for_each(|w| *w = w.max(0.0));
        weights
    }

    /// Lumped (barycentric) vertex areas in mm².
    pub fn vertex_areas(&self) -> Vec<f64> {
        let areas = plate_face_areas(&self.positions, &self.faces);
        lumped_mass_from_areas(self.positions.len(), &self.faces, &areas)
    }
}

/// When an edge is split during refinement.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RefineCriteria {
    /// Split every edge longer than this.
    pub max_edge_mm: f64,
    /// Also split edges across which the line field turns by more than this...
    pub max_turn_rad: f64,
    /// ...as long as they are longer than this.
    pub min_edge_mm: f64,
}

/// Refines `mesh` by splitting marked edges at their midpoints (red/green templates keep the
/// mesh conforming) until no edge is marked. An edge is marked when it is too long, or when
/// any of `fields` (per-vertex line angles) turns too much across it. New vertices take, in
/// every field, the line angle halfway between the edge's ends (the doubled-angle average),
/// so the fields stay piecewise linear in angle along the original edges. Returns the
/// refined mesh and, for each new vertex in order, the two vertices it is the midpoint of.
pub(crate) fn refine(
    mut mesh: PlateMesh,
    mut fields: Vec<Vec<f64>>,
    criteria: RefineCriteria,
) -> Result<(PlateMesh, Vec<[usize; 2]>), StripeError> {
    let mut parents = Vec::new();
    // Each pass at least halves every marked edge; 40 passes is far beyond any real need
    // and only guards against a pathological loop.
    for _pass in 0..40 {
        let marked: Vec<bool> = (0..mesh.edges.len())
            .map(|e| {
                let length = mesh.edge_length(e);
                let [a, b] = mesh.edges[e];
                let turn = fields
                    .iter()
                    .map(|angles| line_angle_difference(angles[b], angles[a]).abs())
                    .fold(0.0, f64::max);
                length > criteria.max_edge_mm
                    || (turn > criteria.max_turn_rad && length > criteria.min_edge_mm)
            })
            .collect();
        if !marked.iter().any(|&m| m) {
            return Ok((mesh, parents));
        }
        let mut positions = mesh.positions.clone();
        let mut midpoint = vec![usize::MAX; mesh.edges.len()];
        for (e, &[a, b]) in mesh.edges.iter().enumerate() {
            if marked[e] {
                midpoint[e] = positions.len();
                parents.push([a, b]);
                let (p, q) = (positions[a], positions[b]);
                positions.push([0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])]);
                for angles in &mut fields {
                    let mid = angles[a] + 0.5 * line_angle_difference(angles[b], angles[a]);
                    angles.push(mid);
                }
            }
        }
        let mut faces = Vec::with_capacity(mesh.faces.len() * 2);
        for (face, fe) in mesh.faces.iter().zip(&mesh.face_edges) {
            split_face(*face, fe.map(|e| midpoint[e]), &positions, &mut faces);
        }
        mesh = PlateMesh::new(positions, faces)?;
    }
    Err(StripeError::RefinementDidNotTerminate)
}

/// Appends the triangles of `face` after splitting the edges that have a midpoint
/// (`mid[k]` is the midpoint of the edge opposite corner k, or `usize::MAX`). Winding is
/// preserved.
fn split_face(
    face: [usize; 3],
    mid: [usize; 3],
    positions: &[[f64; 2]],
    out: &mut Vec<[usize; 3]>,
) {
    let split = mid.iter().filter(|&&m| m != usize::MAX).count();
    match split {
        0 => out.push(face),
        3 => {
            let [a, b, c] = face;
            let [ma, mb, mc] = mid; // ma on bc, mb on ca, mc on ab
            out.extend([[a, mc, mb], [mc, b, ma], [mb, ma, c], [ma, mb, mc]]);
        }
        1 => {
            let k = mid.iter().position(|&m| m != usize::MAX).unwrap_or(0);
            let (p, q, r) = (face[k], face[(k + 1) % 3], face[(k + 2) % 3]);
            let m = mid[k];
            out.extend([[p, q, m], [p, m, r]]);
        }
        _ => {
            // Two split edges: the unsplit one is opposite corner k.
            let k = mid.iter().position(|&m| m == usize::MAX).unwrap_or(0);
            let (p, q, r) = (face[k], face[(k + 1) % 3], face[(k + 2) % 3]);
            let m_rp = mid[(k + 1) % 3]; // on edge r–p
            let m_pq = mid[(k + 2) % 3]; // on edge p–q
            out.push([p, m_pq, m_rp]);
            // The quad m_pq, q, r, m_rp is cut along its shorter diagonal.
            let d1 = edge_length(positions, [m_pq, r]);
            let d2 = edge_length(positions, [q, m_rp]);
            if d1 <= d2 {
                out.extend([[m_pq, q, r], [m_pq, r, m_rp]]);
            } else {
                out.extend([[m_pq, q, m_rp], [q, r, m_rp]]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signed_area(p: &[[f64; 2]], f: [usize; 3]) -> f64 {
        let (a, b, c) = (p[f[0]], p[f[1]], p[f[2]]);
        0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    }

    #[test]
    fn refinement_keeps_area_winding_and_bounds_edges() {
        let positions = vec![[0.0, 0.0], [10.0, 0.0], [10.0, 6.0], [0.0, 7.0]];
        let faces = vec![[0, 1, 2], [0, 2, 3]];
        let mesh = PlateMesh::new(positions, faces).unwrap();
        let area_before: f64 = mesh
            .faces
            .iter()
            .map(|&f| signed_area(&mesh.positions, f))
            .sum();
        let criteria = RefineCriteria {
            max_edge_mm: 1.3,
            max_turn_rad: 10.0,
            min_edge_mm: 0.1,
        };
        let (fine, parents) = refine(mesh, vec![vec![0.0; 4]], criteria).unwrap();
        assert_eq!(parents.len() + 4, fine.positions.len());
        for (k, &[a, b]) in parents.iter().enumerate() {
            let (p, q, m) = (fine.positions[a], fine.positions[b], fine.positions[4 + k]);
            assert!(
                (m[0] - 0.5 * (p[0] + q[0])).abs() + (m[1] - 0.5 * (p[1] + q[1])).abs() < 1e-12
            );
        }
        let area_after: f64 = fine
            .faces
            .iter()
            .map(|&f| signed_area(&fine.positions, f))
            .sum();
        assert!((area_after - area_before).abs() < 1e-9);
        assert!(fine
            .faces
            .iter()
            .all(|&f| signed_area(&fine.positions, f) > 0.0));
        assert!((0..fine.edges.len()).all(|e| fine.edge_length(e) <= 1.3));
        // Conforming: every interior edge has two faces, boundary length unchanged.
        let boundary: f64 = (0..fine.edges.len())
            .filter(|&e| fine.is_boundary_edge(e))
            .map(|e| fine.edge_length(e))
            .sum();
        let expected = 10.0 + 6.0 + (100.0f64 + 1.0).sqrt() + 7.0;
        assert!(
            (boundary - expected).abs() < 1e-9,
            "{boundary} vs {expected}"
        );
    }

    #[test]
    fn turning_field_refines_only_where_it_turns() {
        let positions = vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [8.0, 0.0]];
        let faces = vec![[0, 1, 2], [0, 2, 3], [1, 4, 2]];
        let mesh = PlateMesh::new(positions, faces).unwrap();
        // The field turns by 80° between vertex 4 and the others, nowhere else.
        let angles = vec![0.0, 0.0, 0.0, 0.0, 80f64.to_radians()];
        let criteria = RefineCriteria {
            max_edge_mm: 100.0,
            max_turn_rad: 10f64.to_radians(),
            min_edge_mm: 0.5,
        };
        let (fine, parents) = refine(mesh, vec![angles.clone()], criteria).unwrap();
        let mut fine_angles = angles;
        for &[a, b] in &parents {
            let mid = fine_angles[a] + 0.5 * line_angle_difference(fine_angles[b], fine_angles[a]);
            fine_angles.push(mid);
        }
        for e in 0..fine.edges.len() {
            let [a, b] = fine.edges[e];
            let turn = line_angle_difference(fine_angles[b], fine_angles[a]).abs();
            assert!(turn <= 10f64.to_radians() + 1e-12 || fine.edge_length(e) <= 0.5);
        }
        // The far square (faces 0 and 1) touches the turning region only along edge 1–2.
        assert!(fine.positions.len() > 5);
        let left_vertices = fine.positions.iter().filter(|p| p[0] < 1.0).count();
        assert!(left_vertices <= 4, "left side should stay coarse");
    }

    #[test]
    fn cotangent_weights_of_right_isosceles_pair() {
        // Unit square split along its diagonal: the two angles opposite the diagonal are
        // right angles (weight 0); each side faces one 45° angle (weight 1/2).
        let mesh = PlateMesh::new(
            vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let w = mesh.cotangent_weights(None);
        for (e, &[a, b]) in mesh.edges.iter().enumerate() {
            let expected = if (a, b) == (0, 2) { 0.0 } else { 0.5 };
            assert!((w[e] - expected).abs() < 1e-12, "edge {a}-{b}: {}", w[e]);
        }
        let areas = mesh.vertex_areas();
        assert!((areas.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}
