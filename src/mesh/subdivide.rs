//! Loop subdivision (C. Loop, "Smooth subdivision surfaces based on triangles", 1987) with
//! its sparse subdivision matrix, so per-vertex data follows the refinement
//! (METHOD.md §1: "Loop-subdivide until it has at least `min_faces` faces"; §6 refines the
//! plate the same way).
//!
//! Rules, per new vertex:
//! - old interior vertex of valence n: `(1 − nβ)·v + β·Σ neighbours`, with
//!   `β = (1/n)·(5/8 − (3/8 + ¼·cos(2π/n))²)` (Loop's original weights);
//! - old boundary vertex: `¾·v + ⅛·(previous + next boundary neighbour)`;
//! - interior edge ab with opposite corners c, d: `⅜·(a + b) + ⅛·(c + d)`;
//! - boundary edge ab: `½·(a + b)`.
//!
//! Boundary points only depend on boundary points, so the outline and holes stay curves of
//! their own. New vertex numbering: the old vertices first (same indices), then one vertex
//! per old edge in [`Topology::edges`] order. Every face splits into four with the parent's
//! orientation.

use faer::sparse::{SparseColMat, Triplet};
use faer::Par;

use super::operators::{sparse_from_triplets, sparse_times_points};
use super::{Topology, TriMesh};
use crate::{Error, Result};

/// Subdivision never builds meshes larger than this many faces: more would exhaust memory
/// long before it helped the simulation.
pub const MAX_SUBDIVIDED_FACES: usize = 50_000_000;

/// Weight of each neighbour of an interior vertex of valence `n` (Loop 1987).
fn loop_beta(valence: usize) -> f64 {
    let n = valence as f64;
    let c = 0.375 + 0.25 * (std::f64::consts::TAU / n).cos();
    (0.625 - c * c) / n
}

/// One step of Loop subdivision of `mesh`, whose connectivity is `topology`. Returns the
/// refined mesh (4× the faces) and the subdivision matrix S (new vertices × old vertices),
/// with `new_positions = S · old_positions`; each row of S sums to 1.
pub fn loop_subdivide(mesh: &TriMesh, topology: &Topology) -> (TriMesh, SparseColMat<usize, f64>) {
    let old_count = mesh.vertex_count();
    let new_count = old_count + topology.edge_count();

    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); old_count];
    let mut boundary_neighbours: Vec<Vec<usize>> = vec![Vec::new(); old_count];
    for (e, &[a, b]) in topology.edges.iter().enumerate() {
        neighbours[a].push(b);
        neighbours[b].push(a);
        if topology.is_boundary_edge(e) {
            boundary_neighbours[a].push(b);
            boundary_neighbours[b].push(a);
        }
    }

    let mut triplets: Vec<Triplet<usize, usize, f64>> =
        Vec::with_capacity(old_count * 7 + topology.edge_count() * 4);
    for v in 0..old_count {
        if !boundary_neighbours[v].is_empty() {
            // A manifold boundary vertex has exactly two boundary neighbours.
            triplets.push(Triplet::new(v, v, 0.75));
            for &u in &boundary_neighbours[v] {
                triplets.push(Triplet::new(v, u, 0.125));
            }
        } else if neighbours[v].is_empty() {
            // A vertex no face uses stays where it is (validated meshes have none).
            triplets.push(Triplet::new(v, v, 1.0));
        } else {
            let beta = loop_beta(neighbours[v].len());
            triplets.push(Triplet::new(v, v, 1.0 - beta * neighbours[v].len() as f64));
            for &u in &neighbours[v] {
                triplets.push(Triplet::new(v, u, beta));
            }
        }
    }
    for (e, &[a, b]) in topology.edges.iter().enumerate() {
        let row = old_count + e;
        match topology.edge_faces[e] {
            [Some(f0), Some(f1)] => {
                triplets.push(Triplet::new(row, a, 0.375));
                triplets.push(Triplet::new(row, b, 0.375));
                for f in [f0, f1] {
                    let k = (0..3)
                        .find(|&k| topology.face_edges[f][k] == e)
                        .expect("a face lists each of its edges");
                    triplets.push(Triplet::new(row, mesh.faces[f][k], 0.125));
                }
            }
            _ => {
                triplets.push(Triplet::new(row, a, 0.5));
                triplets.push(Triplet::new(row, b, 0.5));
            }
        }
    }
    let subdivision = sparse_from_triplets(new_count, old_count, &triplets);

    let faces = split_faces(&mesh.faces, &topology.face_edges, old_count);
    let positions = sparse_times_points(&subdivision, &mesh.positions);
    (TriMesh::new(positions, faces), subdivision)
}

/// Every face of `faces` split into four (its corners' three, then the middle one, each
/// counter-clockwise when the face is), with the midpoint of edge `e` numbered
/// `vertex_count + e`; `face_edges[f][k]` is the edge opposite corner k ([`Topology`]).
pub(crate) fn split_faces(
    faces: &[[usize; 3]],
    face_edges: &[[usize; 3]],
    vertex_count: usize,
) -> Vec<[usize; 3]> {
    faces
        .iter()
        .zip(face_edges)
        .flat_map(|(&[v0, v1, v2], fe)| {
            let [m0, m1, m2] = fe.map(|e| vertex_count + e);
            [[v0, m2, m1], [v1, m0, m2], [v2, m1, m0], [m0, m1, m2]]
        })
        .collect()
}

/// The `n × n` identity as a sparse matrix (zero subdivision steps).
pub fn sparse_identity(n: usize) -> SparseColMat<usize, f64> {
    let triplets: Vec<_> = (0..n).map(|i| Triplet::new(i, i, 1.0)).collect();
    sparse_from_triplets(n, n, &triplets)
}

/// Number of Loop steps needed to reach at least `min_faces` faces from `faces` faces.
pub fn steps_to_min_faces(faces: usize, min_faces: usize) -> usize {
    let mut steps = 0;
    let mut count = faces;
    while count < min_faces && count > 0 {
        count = count.saturating_mul(4);
        steps += 1;
    }
    steps
}

/// Loop-subdivides `mesh` until it has at least `min_faces` faces (4× per step; no step when
/// it already has enough) and returns the result with the composed subdivision matrix S
/// (final vertices × original vertices; identity for zero steps), `final = S · original`.
///
/// Errors: the mesh has no faces while `min_faces > 0`, `min_faces` above
/// [`MAX_SUBDIVIDED_FACES`], or the mesh is not an oriented manifold (validate it first).
pub fn subdivide_to_min_faces(
    mesh: &TriMesh,
    min_faces: usize,
) -> Result<(TriMesh, SparseColMat<usize, f64>)> {
    if min_faces > MAX_SUBDIVIDED_FACES {
        return Err(Error::usage(format!(
            "min_faces = {min_faces} is too large (at most {MAX_SUBDIVIDED_FACES})"
        )));
    }
    if mesh.faces.is_empty() && min_faces > 0 {
        return Err(Error::computation(
            "subdivide",
            "the mesh has no faces to subdivide",
        ));
    }
    let mut current = mesh.clone();
    let mut composed = sparse_identity(mesh.vertex_count());
    for _ in 0..steps_to_min_faces(mesh.face_count(), min_faces) {
        let topology = Topology::build(current.vertex_count(), &current.faces)
            .map_err(|e| Error::computation("subdivide", e.to_string()))?;
        let (finer, step) = loop_subdivide(&current, &topology);
        composed = faer::sparse::linalg::matmul::sparse_sparse_matmul(
            step.as_ref(),
            composed.as_ref(),
            1.0,
            Par::Seq,
        )
        .map_err(|e| Error::computation("subdivide", format!("{e:?}")))?;
        current = finer;
    }
    Ok((current, composed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::obj::read_obj;
    use crate::mesh::test_support::jittered_grid;
    use crate::mesh::validate::validate;
    use nalgebra::Vector3;

    fn row_sums(matrix: &SparseColMat<usize, f64>) -> Vec<f64> {
        crate::numerics::mul_vec(matrix, &vec![1.0; matrix.ncols()])
    }

    fn entries(matrix: &SparseColMat<usize, f64>, row: usize) -> Vec<(usize, f64)> {
        let mut out: Vec<_> = matrix
            .as_ref()
            .triplet_iter()
            .filter(|t| t.row == row)
            .map(|t| (t.col, *t.val))
            .collect();
        out.sort_by_key(|e| e.0);
        out
    }

    fn curved_grid() -> TriMesh {
        jittered_grid(5, 0.25, 21, |x, y| 0.4 * x * x - 0.3 * y * y + 0.1 * x * y)
    }

    #[test]
    fn one_step_quadruples_faces_and_keeps_validity() {
        let mesh = curved_grid();
        let topology = Topology::build(mesh.vertex_count(), &mesh.faces).unwrap();
        let (finer, s) = loop_subdivide(&mesh, &topology);
        assert_eq!(finer.face_count(), 4 * mesh.face_count());
        assert_eq!(
            finer.vertex_count(),
            mesh.vertex_count() + topology.edge_count()
        );
        assert_eq!(
            (s.nrows(), s.ncols()),
            (finer.vertex_count(), mesh.vertex_count())
        );
        let summary = validate(&finer).unwrap();
        assert_eq!(summary.boundary_loops, 1);
        for sum in row_sums(&s) {
            assert!((sum - 1.0).abs() < 1e-14, "row sum {sum}");
        }
    }

    #[test]
    fn positions_and_matrix_follow_loop_weights() {
        let mesh = curved_grid();
        let topology = Topology::build(mesh.vertex_count(), &mesh.faces).unwrap();
        let (finer, s) = loop_subdivide(&mesh, &topology);
        let p = &mesh.positions;
        // Positions from the geometric rules, independently of the matrix.
        for (e, &[a, b]) in topology.edges.iter().enumerate() {
            let expected = match topology.edge_faces[e] {
                [Some(f0), Some(f1)] => {
                    let opposite = |f: usize| {
                        let c = *mesh.faces[f].iter().find(|&&c| c != a && c != b).unwrap();
                        p[c]
                    };
                    0.375 * (p[a] + p[b]) + 0.125 * (opposite(f0) + opposite(f1))
                }
                _ => 0.5 * (p[a] + p[b]),
            };
            assert!((finer.positions[mesh.vertex_count() + e] - expected).norm() < 1e-14);
        }
        // Vertex (2, 2) of the 6×6-vertex grid is interior with valence 6: β = 1/16.
        let v = 2 * 6 + 2;
        let row = entries(&s, v);
        assert_eq!(row.len(), 7);
        let mut expected_position = 10.0 / 16.0 * p[v];
        for &(col, w) in &row {
            let expected = if col == v { 10.0 / 16.0 } else { 1.0 / 16.0 };
            assert!((w - expected).abs() < 1e-15, "column {col}: {w}");
            if col != v {
                expected_position += p[col] / 16.0;
            }
        }
        assert!((finer.positions[v] - expected_position).norm() < 1e-14);
        // Corner vertex 0 is on the boundary: ¾ itself, ⅛ for vertices 1 and 6.
        assert_eq!(entries(&s, 0), vec![(0, 0.75), (1, 0.125), (6, 0.125)]);
        // Every edge vertex: boundary ½-½, interior ⅜-⅜-⅛-⅛ with the opposite corners.
        for (e, &[a, b]) in topology.edges.iter().enumerate() {
            let row = entries(&s, mesh.vertex_count() + e);
            if topology.is_boundary_edge(e) {
                assert_eq!(row, vec![(a, 0.5), (b, 0.5)]);
            } else {
                assert_eq!(row.len(), 4);
                let weight_of = |v| row.iter().find(|r| r.0 == v).unwrap().1;
                assert_eq!((weight_of(a), weight_of(b)), (0.375, 0.375));
                for f in topology.edge_faces[e].iter().flatten() {
                    let c = *mesh.faces[*f].iter().find(|&&c| c != a && c != b).unwrap();
                    assert_eq!(weight_of(c), 0.125);
                }
            }
        }
        // Boundary vertices only use boundary vertices.
        let on_boundary = topology.boundary_vertex_mask(mesh.vertex_count());
        for v in (0..mesh.vertex_count()).filter(|&v| on_boundary[v]) {
            assert!(entries(&s, v).iter().all(|&(c, _)| on_boundary[c]));
        }
    }

    #[test]
    fn faces_keep_their_orientation() {
        let mesh = curved_grid();
        let topology = Topology::build(mesh.vertex_count(), &mesh.faces).unwrap();
        let (finer, _) = loop_subdivide(&mesh, &topology);
        let normal = |m: &TriMesh, f: usize| {
            let [a, b, c] = m.faces[f].map(|v| m.positions[v]);
            (b - a).cross(&(c - a)).normalize()
        };
        for f in 0..mesh.face_count() {
            for child in 4 * f..4 * f + 4 {
                assert!(normal(&mesh, f).dot(&normal(&finer, child)) > 0.8);
            }
        }
    }

    #[test]
    fn a_planar_mesh_stays_in_its_plane() {
        // The plane z = 0.3x − 0.7y + 2, tilted so every coordinate is involved.
        let mut mesh = jittered_grid(4, 0.3, 22, |x, y| 0.3 * x - 0.7 * y + 2.0);
        let rotate = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.9);
        for p in &mut mesh.positions {
            *p = rotate * *p;
        }
        let normal = rotate * Vector3::new(-0.3, 0.7, 1.0).normalize();
        let offset = normal.dot(&mesh.positions[0]);
        let (finer, _) = subdivide_to_min_faces(&mesh, 16 * mesh.face_count()).unwrap();
        assert_eq!(finer.face_count(), 16 * mesh.face_count());
        for p in &finer.positions {
            assert!((normal.dot(p) - offset).abs() < 1e-12);
        }
    }

    #[test]
    fn composed_matrix_maps_original_to_final_positions() {
        let mesh = curved_grid();
        let (two_steps, s) = subdivide_to_min_faces(&mesh, 4 * mesh.face_count() + 1).unwrap();
        assert_eq!(two_steps.face_count(), 16 * mesh.face_count());
        assert_eq!(
            (s.nrows(), s.ncols()),
            (two_steps.vertex_count(), mesh.vertex_count())
        );
        let mapped = sparse_times_points(&s, &mesh.positions);
        for (a, b) in mapped.iter().zip(&two_steps.positions) {
            assert!((a - b).norm() < 1e-13);
        }
        for sum in row_sums(&s) {
            assert!((sum - 1.0).abs() < 1e-13);
        }
        // Exactly 4× the faces is enough: one step, not two.
        let (one_step, _) = subdivide_to_min_faces(&mesh, 4 * mesh.face_count()).unwrap();
        assert_eq!(one_step.face_count(), 4 * mesh.face_count());
    }

    #[test]
    fn zero_steps_give_the_mesh_and_the_identity() {
        let mesh = curved_grid();
        let (same, s) = subdivide_to_min_faces(&mesh, mesh.face_count()).unwrap();
        assert_eq!(same, mesh);
        assert_eq!(entries(&s, 3), vec![(3, 1.0)]);
        assert_eq!(s.compute_nnz(), mesh.vertex_count());
        assert!(subdivide_to_min_faces(&TriMesh::default(), 10).is_err());
        assert!(subdivide_to_min_faces(&mesh, usize::MAX).is_err());
    }

    include!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/common/paper_meshes.rs"
    ));

    #[test]
    fn shared_saddle_subdivides_to_8192_faces() {
        let Some(dir) = paper_meshes_or_skip() else {
            return;
        };
        let saddle = read_obj(&dir.join("saddle.obj")).unwrap();
        assert_eq!(saddle.face_count(), 2048);
        let (finer, s) = subdivide_to_min_faces(&saddle, 8000).unwrap();
        assert_eq!(finer.face_count(), 8192);
        assert_eq!(s.ncols(), saddle.vertex_count());
        let before = validate(&saddle).unwrap();
        let after = validate(&finer).unwrap();
        assert_eq!(after.boundary_loops, before.boundary_loops);
        // Loop subdivision smooths towards the limit surface: the area changes only slightly.
        let change = (after.total_area_mm2 - before.total_area_mm2).abs() / before.total_area_mm2;
        assert!(change < 0.02, "relative area change {change}");
    }
}
