//! Validation of a target mesh before the pipeline uses it (METHOD.md §1: reject, with a
//! clear message, meshes that are empty, non-manifold, closed, made of several components,
//! or that hold NaN/inf or zero-area faces).
//!
//! Each problem has its own [`MeshError`] variant and one-line message; indices in messages
//! are 1-based, as in OBJ files. Checks run in this order, and the first failure is reported:
//! empty → face index range → non-finite coordinates → repeated vertex in a face →
//! unreferenced vertices → zero-area faces → manifoldness and winding ([`Topology::build`]) →
//! connected components → closed surface → genus (handles).
//!
//! Unreferenced vertices are **rejected** here, because an in-memory mesh with isolated
//! vertices would give singular systems later; [`read_mesh`] already **drops** them from files
//! (counted in [`MeshSummary::unreferenced_vertices_dropped`] by [`load_target`]).
//!
//! Several boundary loops are allowed: the longest by perimeter is the plate outline, the
//! others are holes ([`Topology::boundary_loops`] is sorted that way on success).

use std::path::Path;

use nalgebra::Vector3;

use super::formats::read_mesh;
use super::{Topology, TopologyError, TriMesh};
use crate::Result;

/// Faces with area below this fraction of the squared bounding-box diagonal count as zero.
pub const ZERO_AREA_RELATIVE_TOLERANCE: f64 = 1e-12;

/// What is wrong with a mesh; `Display` gives a precise one-line message.
#[derive(Debug, Clone, PartialEq)]
pub enum MeshError {
    /// No vertices or no faces.
    Empty {
        /// Number of vertices.
        vertices: usize,
        /// Number of faces.
        faces: usize,
    },
    /// Face `face` uses vertex index `index`, but there are only `vertex_count` vertices.
    FaceIndexOutOfRange {
        /// 0-based face.
        face: usize,
        /// 0-based vertex index found.
        index: usize,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// Vertex `vertex` has a NaN or infinite coordinate.
    NonFiniteCoordinate {
        /// 0-based vertex.
        vertex: usize,
        /// Its coordinates.
        position: [f64; 3],
    },
    /// Vertices that no face uses.
    UnreferencedVertices {
        /// 0-based index of the first one.
        first: usize,
        /// How many there are.
        count: usize,
    },
    /// Face `face` has (numerically) zero area.
    ZeroAreaFace {
        /// 0-based face.
        face: usize,
        /// Its area (mm²).
        area: f64,
        /// The threshold it fell below (mm²).
        tolerance: f64,
    },
    /// Not an oriented manifold: repeated vertex, non-manifold edge or vertex, or winding.
    Topology(TopologyError),
    /// The faces form several edge-connected pieces.
    SeveralComponents {
        /// Number of components.
        count: usize,
        /// Faces in each component, largest first.
        sizes: Vec<usize>,
    },
    /// Every edge has two faces: a closed surface cannot be laid flat as a plate.
    NoBoundary,
    /// The surface has handles, so it is not a disc (possibly with holes).
    NotADisc {
        /// Number of handles (genus).
        genus: usize,
        /// Number of boundary loops.
        boundary_loops: usize,
    },
}

impl std::fmt::Display for MeshError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MeshError::Empty { vertices, faces } => write!(
                f,
                "the mesh is empty ({vertices} vertices, {faces} faces): it needs at least one triangle"
            ),
            MeshError::FaceIndexOutOfRange {
                face,
                index,
                vertex_count,
            } => write!(
                f,
                "face {} refers to vertex {}, but the mesh has only {vertex_count} vertices",
                face + 1,
                index + 1
            ),
            MeshError::NonFiniteCoordinate { vertex, position } => write!(
                f,
                "vertex {} has a non-finite coordinate ({}, {}, {})",
                vertex + 1,
                position[0],
                position[1],
                position[2]
            ),
            MeshError::UnreferencedVertices { first, count } => write!(
                f,
                "{count} vertices are not used by any face (the first is vertex {})",
                first + 1
            ),
            MeshError::ZeroAreaFace {
                face,
                area,
                tolerance,
            } => write!(
                f,
                "face {} has zero area ({area:.3e} mm², below {tolerance:.3e} mm²): its corners are collinear or coincide",
                face + 1
            ),
            MeshError::Topology(e) => write!(f, "{e}"),
            MeshError::SeveralComponents { count, sizes } => write!(
                f,
                "the mesh has {count} separate connected components (faces per component: {}); it must be one piece",
                sizes
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            MeshError::NoBoundary => write!(
                f,
                "the mesh is a closed surface (it has no boundary); a plate needs an open shell, so cut it open"
            ),
            MeshError::NotADisc {
                genus,
                boundary_loops,
            } => write!(
                f,
                "the surface has {genus} handle(s) (genus {genus}, {boundary_loops} boundary loop(s)); it must be a disc, possibly with holes"
            ),
        }
    }
}

impl std::error::Error for MeshError {}

impl MeshError {
    /// The library error for this problem in the file `path` (exit code 2).
    pub fn into_input_error(self, path: impl AsRef<Path>) -> crate::Error {
        crate::Error::input(path, self.to_string())
    }
}

/// Facts about a valid mesh, for reports and logs.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSummary {
    /// Number of vertices.
    pub vertices: usize,
    /// Number of faces.
    pub faces: usize,
    /// Number of unique edges.
    pub edges: usize,
    /// Number of boundary loops (outline plus holes), at least 1.
    pub boundary_loops: usize,
    /// Boundary loops other than the outline.
    pub holes: usize,
    /// Perimeter of the outline, the longest boundary loop (mm).
    pub outline_perimeter_mm: f64,
    /// Sum of face areas (mm²).
    pub total_area_mm2: f64,
    /// Bounding box minimum corner (mm).
    pub bbox_min: Vector3<f64>,
    /// Bounding box maximum corner (mm).
    pub bbox_max: Vector3<f64>,
    /// Vertices used by no face that were dropped when reading the file (0 from [`validate`]).
    pub unreferenced_vertices_dropped: usize,
}

impl MeshSummary {
    /// Length of the bounding-box diagonal (mm).
    pub fn bbox_diagonal_mm(&self) -> f64 {
        (self.bbox_max - self.bbox_min).norm()
    }
}

impl std::fmt::Display for MeshSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let size = self.bbox_max - self.bbox_min;
        write!(
            f,
            "{} vertices, {} faces, {} edges, {} boundary loop(s) ({} hole(s)), area {:.1} mm², size {:.1} × {:.1} × {:.1} mm",
            self.vertices,
            self.faces,
            self.edges,
            self.boundary_loops,
            self.holes,
            self.total_area_mm2,
            size.x,
            size.y,
            size.z
        )
    }
}

/// Checks `mesh` (see the module docs for the checks and their order).
pub fn validate(mesh: &TriMesh) -> std::result::Result<MeshSummary, MeshError> {
    validate_with_topology(mesh).map(|(_, summary)| summary)
}

/// Checks `mesh` and returns its connectivity too, with boundary loops sorted by perimeter
/// (outline first).
pub fn validate_with_topology(
    mesh: &TriMesh,
) -> std::result::Result<(Topology, MeshSummary), MeshError> {
    check_indices_and_coordinates(mesh)?;
    check_all_vertices_used(mesh)?;
    check_face_areas(mesh)?;
    let mut topology =
        Topology::build(mesh.vertex_count(), &mesh.faces).map_err(MeshError::Topology)?;
    let boundary_loops = check_disc(mesh, &topology)?;
    let summary = summarize(mesh, &mut topology, boundary_loops);
    Ok((topology, summary))
}

/// Not empty, face indices in range, finite coordinates, three distinct vertices per face.
fn check_indices_and_coordinates(mesh: &TriMesh) -> std::result::Result<(), MeshError> {
    let vertex_count = mesh.vertex_count();
    if vertex_count == 0 || mesh.faces.is_empty() {
        return Err(MeshError::Empty {
            vertices: vertex_count,
            faces: mesh.face_count(),
        });
    }
    for (face, corners) in mesh.faces.iter().enumerate() {
        if let Some(&index) = corners.iter().find(|&&v| v >= vertex_count) {
            return Err(MeshError::FaceIndexOutOfRange {
                face,
                index,
                vertex_count,
            });
        }
    }
    if let Some(vertex) = mesh
        .positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        let p = mesh.positions[vertex];
        return Err(MeshError::NonFiniteCoordinate {
            vertex,
            position: [p.x, p.y, p.z],
        });
    }
    // A repeated vertex is a topological defect, reported as such rather than as zero area.
    if let Some(face) = mesh
        .faces
        .iter()
        .position(|f| f[0] == f[1] || f[1] == f[2] || f[0] == f[2])
    {
        return Err(MeshError::Topology(TopologyError::DegenerateFace { face }));
    }
    Ok(())
}

/// Every vertex is a corner of some face. Face indices must be in range.
fn check_all_vertices_used(mesh: &TriMesh) -> std::result::Result<(), MeshError> {
    let mut used = vec![false; mesh.vertex_count()];
    for f in &mesh.faces {
        for &v in f {
            used[v] = true;
        }
    }
    let unused = used.iter().filter(|&&u| !u).count();
    if unused > 0 {
        let first = used.iter().position(|&u| !u).unwrap_or(0);
        return Err(MeshError::UnreferencedVertices {
            first,
            count: unused,
        });
    }
    Ok(())
}

/// No face's area is below [`ZERO_AREA_RELATIVE_TOLERANCE`] of the squared bounding-box
/// diagonal.
fn check_face_areas(mesh: &TriMesh) -> std::result::Result<(), MeshError> {
    let diagonal = mesh.bounding_box_diagonal();
    let tolerance = ZERO_AREA_RELATIVE_TOLERANCE * diagonal * diagonal;
    for face in 0..mesh.face_count() {
        let area = mesh.face_area(face);
        // `<= 0` catches the all-coincident case, where the tolerance itself is 0.
        if area.is_nan() || area < tolerance || area <= 0.0 {
            return Err(MeshError::ZeroAreaFace {
                face,
                area,
                tolerance,
            });
        }
    }
    Ok(())
}

/// One piece, open, without handles; returns the number of boundary loops.
fn check_disc(mesh: &TriMesh, topology: &Topology) -> std::result::Result<usize, MeshError> {
    let (component_of_face, components) = topology.face_components();
    if components > 1 {
        let mut sizes = vec![0usize; components];
        for &c in &component_of_face {
            sizes[c] += 1;
        }
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        return Err(MeshError::SeveralComponents {
            count: components,
            sizes,
        });
    }
    let boundary_loops = topology.boundary_loops.len();
    if boundary_loops == 0 {
        return Err(MeshError::NoBoundary);
    }
    // Euler characteristic of a connected orientable surface: χ = 2 − 2g − b.
    let euler =
        mesh.vertex_count() as i64 - topology.edge_count() as i64 + mesh.face_count() as i64;
    let twice_genus = 2 - boundary_loops as i64 - euler;
    if twice_genus != 0 {
        return Err(MeshError::NotADisc {
            genus: (twice_genus.max(0) / 2) as usize,
            boundary_loops,
        });
    }
    Ok(boundary_loops)
}

/// The summary of a valid mesh; sorts `topology`'s boundary loops by perimeter, outline
/// first.
fn summarize(mesh: &TriMesh, topology: &mut Topology, boundary_loops: usize) -> MeshSummary {
    let positions = &mesh.positions;
    topology.sort_loops_by_length(|a, b| (positions[a] - positions[b]).norm());
    let outline = &topology.boundary_loops[0];
    let outline_perimeter_mm = (0..outline.len())
        .map(|i| (positions[outline[i]] - positions[outline[(i + 1) % outline.len()]]).norm())
        .sum();
    let (bbox_min, bbox_max) = mesh.bounding_box();
    MeshSummary {
        vertices: mesh.vertex_count(),
        faces: mesh.face_count(),
        edges: topology.edge_count(),
        boundary_loops,
        holes: boundary_loops - 1,
        outline_perimeter_mm,
        total_area_mm2: mesh.total_area(),
        bbox_min,
        bbox_max,
        unreferenced_vertices_dropped: 0,
    }
}

/// Reads (in any format [`read_mesh`] reads) and validates a target mesh: the file's problems
/// become [`crate::Error::Input`] errors naming `path` and the specific problem. Boundary
/// loops come sorted by perimeter.
pub fn load_target(path: &Path) -> Result<(TriMesh, Topology, MeshSummary)> {
    let (mesh, info) = read_mesh(path)?;
    if mesh.faces.is_empty() {
        // Reading dropped the unused vertices: report what the file held.
        let error = MeshError::Empty {
            vertices: info.file_vertices,
            faces: 0,
        };
        return Err(error.into_input_error(path));
    }
    let (topology, mut summary) =
        validate_with_topology(&mesh).map_err(|e| e.into_input_error(path))?;
    summary.unreferenced_vertices_dropped = info.unreferenced_vertices_dropped;
    Ok((mesh, topology, summary))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_support::jittered_grid;

    fn square() -> TriMesh {
        jittered_grid(3, 0.2, 11, |x, y| 0.1 * x * y)
    }

    #[test]
    fn a_grid_is_valid_and_summarized() {
        let mesh = square();
        let summary = validate(&mesh).unwrap();
        assert_eq!(summary.vertices, 16);
        assert_eq!(summary.faces, 18);
        assert_eq!(summary.edges, 33);
        assert_eq!((summary.boundary_loops, summary.holes), (1, 0));
        assert!((summary.outline_perimeter_mm - 4.0).abs() < 0.01);
        assert!((summary.total_area_mm2 - mesh.total_area()).abs() < 1e-15);
    }

    #[test]
    fn each_problem_is_reported_by_its_own_variant() {
        let mut mesh = square();
        assert!(matches!(
            validate(&TriMesh::default()),
            Err(MeshError::Empty { .. })
        ));
        mesh.positions[5].y = f64::NAN;
        let err = validate(&mesh).unwrap_err();
        assert!(
            matches!(err, MeshError::NonFiniteCoordinate { vertex: 5, position } if position[1].is_nan()),
            "{err:?}"
        );
        assert!(err
            .to_string()
            .starts_with("vertex 6 has a non-finite coordinate"));

        let mut mesh = square();
        mesh.faces[2][1] = 99;
        assert_eq!(
            validate(&mesh).unwrap_err().to_string(),
            "face 3 refers to vertex 100, but the mesh has only 16 vertices"
        );

        let mut mesh = square();
        mesh.positions.push(Vector3::zeros());
        assert_eq!(
            validate(&mesh).unwrap_err(),
            MeshError::UnreferencedVertices {
                first: 16,
                count: 1
            }
        );

        // Move vertex 6 (1-based, interior) onto the segment between the other corners of face 1.
        let mut mesh = jittered_grid(3, 0.0, 1, |_, _| 0.0);
        assert_eq!(mesh.faces[1], [0, 5, 4]);
        mesh.positions[5] = 0.5 * (mesh.positions[0] + mesh.positions[4]);
        let err = validate(&mesh).unwrap_err();
        assert!(
            matches!(err, MeshError::ZeroAreaFace { face: 1, .. }),
            "{err}"
        );
        assert!(err.to_string().starts_with("face 2 has zero area"), "{err}");
    }

    #[test]
    fn closed_and_handled_surfaces_are_rejected() {
        // Tetrahedron, outward oriented: closed.
        let p = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
        ];
        let tet = TriMesh::new(p, vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]);
        assert_eq!(validate(&tet).unwrap_err(), MeshError::NoBoundary);

        // A torus grid (periodic in both directions) with one face removed: one boundary
        // loop, but genus 1.
        let (n, m) = (6, 5);
        let mut positions = Vec::new();
        for j in 0..m {
            for i in 0..n {
                let u = i as f64 / n as f64 * std::f64::consts::TAU;
                let v = j as f64 / m as f64 * std::f64::consts::TAU;
                let r = 3.0 + v.cos();
                positions.push(Vector3::new(r * u.cos(), r * u.sin(), v.sin()));
            }
        }
        let idx = |i: usize, j: usize| (j % m) * n + (i % n);
        let mut faces = Vec::new();
        for j in 0..m {
            for i in 0..n {
                faces.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
                faces.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
            }
        }
        faces.pop();
        let err = validate(&TriMesh::new(positions, faces)).unwrap_err();
        assert_eq!(
            err,
            MeshError::NotADisc {
                genus: 1,
                boundary_loops: 1
            }
        );
    }

    #[test]
    fn the_longest_loop_is_the_outline() {
        // A 6×6 grid without cells (2, 2) and (3, 2) (faces 2·(6j + i) and the next): one
        // hole of 6 edges, inside an outline of 24.
        let mut mesh = jittered_grid(6, 0.0, 1, |_, _| 0.0);
        let removed = [
            2 * (6 * 2 + 2),
            2 * (6 * 2 + 2) + 1,
            2 * (6 * 2 + 3),
            2 * (6 * 2 + 3) + 1,
        ];
        mesh.faces = (0..mesh.faces.len())
            .filter(|f| !removed.contains(f))
            .map(|f| mesh.faces[f])
            .collect();
        let (topology, summary) = validate_with_topology(&mesh).unwrap();
        assert_eq!((summary.boundary_loops, summary.holes), (2, 1));
        assert_eq!(topology.boundary_loops[0].len(), 24);
        assert_eq!(topology.boundary_loops[1].len(), 6);
        assert!((summary.outline_perimeter_mm - 4.0).abs() < 1e-12);
    }
}
