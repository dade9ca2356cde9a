//! Triangle meshes: the target shell and the flat plate (METHOD.md §1).
//!
//! Owns reading target meshes in every format users bring ([`formats`]), reading and writing
//! OBJ files ([`obj`]), validation with precise messages
//! ([`validate`](mod@validate)), connectivity ([`Topology`]), Loop subdivision with its sparse
//! subdivision matrix ([`subdivide`]), isotropic remeshing to a face count
//! ([`remesh`](mod@remesh)), the discrete operators (cotangent Laplacian, lumped
//! mass) the later stages assemble from ([`operators`]) and analytic example surfaces
//! ([`shapes`]).

pub(crate) mod formats;
pub mod obj;
pub(crate) mod operators;
pub mod remesh;
pub mod shapes;
pub(crate) mod subdivide;
#[cfg(test)]
pub(crate) mod test_support;
pub(crate) mod topology;
pub mod validate;

pub use formats::{read_mesh, MeshFormat, MeshInfo};
pub use obj::{read_obj, write_obj};
pub use remesh::{remesh, RemeshError, RemeshOptions, RemeshReport};
pub use subdivide::subdivide_to_min_faces;
pub use topology::{Topology, TopologyError};
pub use validate::{load_target, validate, MeshError, MeshSummary};

use nalgebra::Vector3;

/// A triangle mesh in 3D, positions in mm.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions (mm).
    pub positions: Vec<Vector3<f64>>,
    /// Triangles as 0-based vertex indices, counter-clockwise seen from the front.
    pub faces: Vec<[usize; 3]>,
}

impl TriMesh {
    /// Creates a mesh from positions and faces without validating them.
    pub fn new(positions: Vec<Vector3<f64>>, faces: Vec<[usize; 3]>) -> Self {
        TriMesh { positions, faces }
    }

    /// The mesh of `positions` and `faces` without the vertices no face uses (the others
    /// keep their order), and how many were dropped. Faces index `positions`.
    pub fn without_unreferenced(
        positions: Vec<Vector3<f64>>,
        mut faces: Vec<[usize; 3]>,
    ) -> (Self, usize) {
        let mut new_index = vec![None; positions.len()];
        for &v in faces.iter().flatten() {
            new_index[v] = Some(0);
        }
        let mut kept = Vec::with_capacity(positions.len());
        for (slot, p) in new_index.iter_mut().zip(&positions) {
            if slot.is_some() {
                *slot = Some(kept.len());
                kept.push(*p);
            }
        }
        for v in faces.iter_mut().flatten() {
            *v = new_index[*v].expect("every corner was marked");
        }
        let dropped = positions.len() - kept.len();
        (TriMesh::new(kept, faces), dropped)
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Area of face `f` (mm²).
    pub fn face_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.faces[f].map(|v| self.positions[v]);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Sum of face areas (mm²).
    pub fn total_area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// Axis-aligned bounding box as (min, max) corners.
    pub fn bounding_box(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in &self.positions {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }

    /// Length of the bounding-box diagonal (mm): the unit of the reported distances.
    pub fn bounding_box_diagonal(&self) -> f64 {
        let (lo, hi) = self.bounding_box();
        (hi - lo).norm()
    }
}
