//! Edge-based connectivity of a triangle mesh: unique edges, the faces on each side, face
//! neighbours across edges and boundary loops ([`Topology`], which also checks that the faces
//! form an oriented manifold), and the bare edge table ([`EdgeTable`]) for callers that check
//! their meshes themselves. Every stage that needs adjacency (validation, subdivision,
//! bending stencils, stripe patterns) reads it from here.

use std::collections::HashMap;

/// Connectivity of a triangle mesh.
///
/// Conventions: the edge *opposite corner k* of face `[v0, v1, v2]` joins `v[(k+1)%3]` and
/// `v[(k+2)%3]`; `face_edges[f][k]` and `face_neighbors[f][k]` refer to that edge.
#[derive(Debug, Clone)]
pub struct Topology {
    /// Unique undirected edges as `[a, b]` with `a < b`.
    pub edges: Vec<[usize; 2]>,
    /// Faces adjacent to each edge: the first is always present, the second is `None` on
    /// boundary edges.
    pub edge_faces: Vec<[Option<usize>; 2]>,
    /// Edge index opposite each corner of each face.
    pub face_edges: Vec<[usize; 3]>,
    /// Face across the edge opposite each corner (`None` on the boundary).
    pub face_neighbors: Vec<[Option<usize>; 3]>,
    /// Boundary loops as vertex sequences following the faces' orientation, longest first
    /// (by edge length when positions are supplied to [`Topology::sort_loops_by_length`]).
    pub boundary_loops: Vec<Vec<usize>>,
}

/// Why a face list does not form an oriented 2-manifold (with boundary).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TopologyError {
    /// A face repeats a vertex.
    DegenerateFace { face: usize },
    /// More than two faces share the edge `(a, b)`.
    NonManifoldEdge { a: usize, b: usize },
    /// Two faces traverse the edge `(a, b)` in the same direction.
    InconsistentWinding {
        a: usize,
        b: usize,
        faces: [usize; 2],
    },
    /// The faces around vertex `v` do not form a single fan (a "bow-tie" vertex).
    NonManifoldVertex { v: usize },
}

impl std::fmt::Display for TopologyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Indices are printed 1-based, as OBJ files number vertices and faces.
        match self {
            TopologyError::DegenerateFace { face } => {
                write!(f, "face {} uses the same vertex twice", face + 1)
            }
            TopologyError::NonManifoldEdge { a, b } => write!(
                f,
                "non-manifold edge between vertices {} and {} (shared by more than two faces)",
                a + 1,
                b + 1
            ),
            TopologyError::InconsistentWinding { a, b, faces } => write!(
                f,
                "inconsistent winding: faces {} and {} both run edge {}→{} in the same direction",
                faces[0] + 1,
                faces[1] + 1,
                a + 1,
                b + 1
            ),
            TopologyError::NonManifoldVertex { v } => write!(
                f,
                "non-manifold vertex {} (its faces form more than one fan)",
                v + 1
            ),
        }
    }
}

/// Unique edges and which faces use them, without orientation or manifold-vertex checks:
/// what a caller needs that accepts any face list whose edges have at most two faces (the
/// stripe plugin's plates, which it validates itself). Conventions as in [`Topology`].
#[derive(Debug, Clone)]
pub struct EdgeTable {
    /// Unique undirected edges as `[a, b]` with `a < b`, in order of first use.
    pub edges: Vec<[usize; 2]>,
    /// Faces adjacent to each edge, in order of use; the second is `None` on boundary edges.
    pub edge_faces: Vec<[Option<usize>; 2]>,
    /// Edge index opposite each corner of each face.
    pub face_edges: Vec<[usize; 3]>,
}

impl EdgeTable {
    /// Builds the edge table of `faces`. Fails with [`TopologyError::NonManifoldEdge`] when a
    /// third face uses an edge; repeated vertices and winding are not checked.
    pub fn build(faces: &[[usize; 3]]) -> Result<Self, TopologyError> {
        build_edges(faces, Checks::EdgesOnly).map(|(table, _)| table)
    }
}

/// What [`build_edges`] checks beyond "at most two faces per edge".
#[derive(Clone, Copy, PartialEq, Eq)]
enum Checks {
    EdgesOnly,
    /// Also no repeated vertex in a face and opposite directions on shared edges.
    Oriented,
}

/// The edge table of `faces` and, per edge, whether its first face runs it from the lower
/// to the higher vertex index. Errors are reported in face order, as they are met.
fn build_edges(
    faces: &[[usize; 3]],
    checks: Checks,
) -> Result<(EdgeTable, Vec<bool>), TopologyError> {
    let mut edge_index = EdgeIndex::new(faces);
    let mut edges = Vec::with_capacity(faces.len() * 3 / 2 + 1);
    let mut edge_faces: Vec<[Option<usize>; 2]> = Vec::with_capacity(edges.capacity());
    let mut edge_forward: Vec<bool> = Vec::with_capacity(edges.capacity());
    let mut face_edges = vec![[0usize; 3]; faces.len()];
    let oriented = checks == Checks::Oriented;
    for (fi, face) in faces.iter().enumerate() {
        if oriented && (face[0] == face[1] || face[1] == face[2] || face[0] == face[2]) {
            return Err(TopologyError::DegenerateFace { face: fi });
        }
        for k in 0..3 {
            let from = face[(k + 1) % 3];
            let to = face[(k + 2) % 3];
            let key = (from.min(to), from.max(to));
            let forward = from < to;
            let e = match edge_index.find(key, &edges) {
                Some(e) => {
                    let first = edge_faces[e][0].expect("edge has a first face");
                    if edge_faces[e][1].is_some() {
                        return Err(TopologyError::NonManifoldEdge { a: key.0, b: key.1 });
                    }
                    if oriented && edge_forward[e] == forward {
                        return Err(TopologyError::InconsistentWinding {
                            a: from,
                            b: to,
                            faces: [first, fi],
                        });
                    }
                    edge_faces[e][1] = Some(fi);
                    e
                }
                None => {
                    let e = edges.len();
                    edges.push([key.0, key.1]);
                    edge_faces.push([Some(fi), None]);
                    edge_forward.push(forward);
                    edge_index.insert(key.0, e);
                    e
                }
            };
            face_edges[fi][k] = e;
        }
    }
    let table = EdgeTable {
        edges,
        edge_faces,
        face_edges,
    };
    Ok((table, edge_forward))
}

/// Edges by their lower vertex, as singly linked lists threaded through the edge numbers:
/// a lookup scans only the edges of one vertex (a handful), with no hashing.
struct EdgeIndex {
    /// First edge of each lower vertex, `NONE` when it has none yet.
    first: Vec<usize>,
    /// Next edge with the same lower vertex, per edge.
    next: Vec<usize>,
}

impl EdgeIndex {
    const NONE: usize = usize::MAX;

    fn new(faces: &[[usize; 3]]) -> Self {
        let vertices = faces.iter().flatten().max().map_or(0, |&v| v + 1);
        EdgeIndex {
            first: vec![Self::NONE; vertices],
            next: Vec::with_capacity(faces.len() * 3 / 2 + 1),
        }
    }

    /// The number of edge `key` = (lo, hi), lo < hi, among `edges` (numbered as inserted).
    fn find(&self, (lo, hi): (usize, usize), edges: &[[usize; 2]]) -> Option<usize> {
        let mut e = self.first[lo];
        while e != Self::NONE {
            if edges[e][1] == hi {
                return Some(e);
            }
            e = self.next[e];
        }
        None
    }

    /// Records edge `e` (the next number) with lower vertex `lo`.
    fn insert(&mut self, lo: usize, e: usize) {
        debug_assert_eq!(e, self.next.len());
        self.next.push(self.first[lo]);
        self.first[lo] = e;
    }
}

/// Boundary loops as vertex sequences in the direction their faces run them, longest first;
/// fails where a vertex has more than one boundary edge leaving or reaching it.
fn boundary_loops(
    table: &EdgeTable,
    edge_forward: &[bool],
) -> Result<Vec<Vec<usize>>, TopologyError> {
    let mut next_on_boundary: HashMap<usize, usize> = HashMap::new();
    for (e, &[a, b]) in table.edges.iter().enumerate() {
        if table.edge_faces[e][1].is_none() {
            let (from, to) = if edge_forward[e] { (a, b) } else { (b, a) };
            if next_on_boundary.insert(from, to).is_some() {
                return Err(TopologyError::NonManifoldVertex { v: from });
            }
        }
    }
    let mut loops = Vec::new();
    let mut visited: HashMap<usize, bool> = HashMap::with_capacity(next_on_boundary.len());
    let mut starts: Vec<usize> = next_on_boundary.keys().copied().collect();
    starts.sort_unstable();
    for start in starts {
        if visited.contains_key(&start) {
            continue;
        }
        let mut lp = vec![start];
        visited.insert(start, true);
        let mut v = next_on_boundary[&start];
        while v != start {
            if visited.insert(v, true).is_some() {
                return Err(TopologyError::NonManifoldVertex { v });
            }
            lp.push(v);
            v = match next_on_boundary.get(&v) {
                Some(&n) => n,
                None => return Err(TopologyError::NonManifoldVertex { v }),
            };
        }
        loops.push(lp);
    }
    loops.sort_by_key(|l| std::cmp::Reverse(l.len()));
    Ok(loops)
}

impl Topology {
    /// Builds the connectivity of `faces` over `vertex_count` vertices, checking that they
    /// form an oriented manifold (each edge used at most twice, in opposite directions).
    /// Faces must index below `vertex_count`.
    pub fn build(vertex_count: usize, faces: &[[usize; 3]]) -> Result<Self, TopologyError> {
        let (table, edge_forward) = build_edges(faces, Checks::Oriented)?;
        let face_neighbors = table
            .face_edges
            .iter()
            .enumerate()
            .map(|(fi, fe)| {
                fe.map(|e| {
                    let [f0, f1] = table.edge_faces[e];
                    if f0 == Some(fi) {
                        f1
                    } else {
                        f0
                    }
                })
            })
            .collect();
        let boundary_loops = boundary_loops(&table, &edge_forward)?;
        let EdgeTable {
            edges,
            edge_faces,
            face_edges,
        } = table;
        let topology = Topology {
            edges,
            edge_faces,
            face_edges,
            face_neighbors,
            boundary_loops,
        };
        if let Some(v) = topology.first_non_manifold_vertex(vertex_count, faces) {
            return Err(TopologyError::NonManifoldVertex { v });
        }
        Ok(topology)
    }

    /// Number of unique edges.
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    /// True when edge `e` has a face on one side only.
    pub fn is_boundary_edge(&self, e: usize) -> bool {
        self.edge_faces[e][1].is_none()
    }

    /// Per vertex: true when it lies on a boundary loop.
    pub fn boundary_vertex_mask(&self, vertex_count: usize) -> Vec<bool> {
        let mut mask = vec![false; vertex_count];
        for lp in &self.boundary_loops {
            for &v in lp {
                mask[v] = true;
            }
        }
        mask
    }

    /// Reorders boundary loops so the one with the largest perimeter under `length` comes
    /// first (the plate outline); the others are holes.
    pub fn sort_loops_by_length(&mut self, length: impl Fn(usize, usize) -> f64) {
        let perimeter = |lp: &Vec<usize>| -> f64 {
            (0..lp.len())
                .map(|i| length(lp[i], lp[(i + 1) % lp.len()]))
                .sum()
        };
        self.boundary_loops
            .sort_by(|a, b| perimeter(b).total_cmp(&perimeter(a)));
    }

    /// Connected components of the faces (through shared edges), as a component id per face
    /// and the number of components.
    pub fn face_components(&self) -> (Vec<usize>, usize) {
        let n = self.face_neighbors.len();
        let mut comp = vec![usize::MAX; n];
        let mut count = 0;
        let mut stack = Vec::new();
        for seed in 0..n {
            if comp[seed] != usize::MAX {
                continue;
            }
            comp[seed] = count;
            stack.push(seed);
            while let Some(f) = stack.pop() {
                for g in self.face_neighbors[f].iter().flatten() {
                    if comp[*g] == usize::MAX {
                        comp[*g] = count;
                        stack.push(*g);
                    }
                }
            }
            count += 1;
        }
        (comp, count)
    }

    /// A vertex whose incident faces do not form one edge-connected fan, if any.
    fn first_non_manifold_vertex(
        &self,
        vertex_count: usize,
        faces: &[[usize; 3]],
    ) -> Option<usize> {
        let mut incident: Vec<Vec<usize>> = vec![Vec::new(); vertex_count];
        for (fi, face) in faces.iter().enumerate() {
            for &v in face {
                incident[v].push(fi);
            }
        }
        let mut seen: HashMap<usize, bool> = HashMap::new();
        for (v, fan) in incident.iter().enumerate() {
            if fan.len() <= 1 {
                continue;
            }
            seen.clear();
            let mut stack = vec![fan[0]];
            seen.insert(fan[0], true);
            while let Some(f) = stack.pop() {
                for (k, g) in self.face_neighbors[f].iter().enumerate() {
                    // Only walk across edges that contain v (those not opposite v's corner).
                    if faces[f][k] == v {
                        continue;
                    }
                    if let Some(g) = g {
                        if faces[*g].contains(&v) && seen.insert(*g, true).is_none() {
                            stack.push(*g);
                        }
                    }
                }
            }
            if seen.len() != fan.len() {
                return Some(v);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_triangles_share_one_interior_edge() {
        let faces = [[0, 1, 2], [0, 2, 3]];
        let t = Topology::build(4, &faces).unwrap();
        assert_eq!(t.edge_count(), 5);
        assert_eq!(t.boundary_loops.len(), 1);
        assert_eq!(t.boundary_loops[0].len(), 4);
        // Edge opposite corner 1 of face 0 is (0, 2), shared with face 1.
        assert_eq!(t.face_neighbors[0][1], Some(1));
        assert_eq!(t.face_neighbors[0][0], None);
        // The boundary follows the faces' counter-clockwise order 0→1→2→3.
        let lp = &t.boundary_loops[0];
        let i = lp.iter().position(|&v| v == 0).unwrap();
        assert_eq!(lp[(i + 1) % 4], 1);
    }

    #[test]
    fn flipped_face_is_inconsistent_winding() {
        let faces = [[0, 1, 2], [0, 3, 2]];
        assert!(matches!(
            Topology::build(4, &faces),
            Err(TopologyError::InconsistentWinding { .. })
        ));
    }

    #[test]
    fn three_faces_on_an_edge_are_non_manifold() {
        let faces = [[0, 1, 2], [1, 0, 3], [0, 1, 4]];
        assert!(matches!(
            Topology::build(5, &faces),
            Err(TopologyError::NonManifoldEdge { .. } | TopologyError::InconsistentWinding { .. })
        ));
    }

    #[test]
    fn bow_tie_vertex_is_non_manifold() {
        let faces = [[0, 1, 2], [0, 3, 4]];
        assert!(matches!(
            Topology::build(5, &faces),
            Err(TopologyError::NonManifoldVertex { v: 0 })
        ));
    }

    #[test]
    fn edges_are_numbered_in_order_of_first_use() {
        // A 4 × 3 grid of squares, each cut in two: vertices with up to six edges, met in
        // every order.
        let mut faces = Vec::new();
        for j in 0..3 {
            for i in 0..4 {
                let v = j * 5 + i;
                faces.push([v, v + 1, v + 6]);
                faces.push([v, v + 6, v + 5]);
            }
        }
        let table = EdgeTable::build(&faces).unwrap();
        let mut expected: Vec<[usize; 2]> = Vec::new();
        for face in &faces {
            for k in 0..3 {
                let (a, b) = (face[(k + 1) % 3], face[(k + 2) % 3]);
                let key = [a.min(b), a.max(b)];
                let e = expected.iter().position(|&x| x == key).unwrap_or_else(|| {
                    expected.push(key);
                    expected.len() - 1
                });
                assert_eq!(table.edges[e], key);
            }
        }
        assert_eq!(table.edges, expected);
        for (f, face) in faces.iter().enumerate() {
            for k in 0..3 {
                let [a, b] = table.edges[table.face_edges[f][k]];
                let (p, q) = (face[(k + 1) % 3], face[(k + 2) % 3]);
                assert_eq!([a, b], [p.min(q), p.max(q)]);
            }
        }
    }

    #[test]
    fn edge_table_accepts_any_winding_but_not_a_third_face() {
        // Same numbering as `Topology` (edges in order of first use, faces in order of use).
        let faces = [[0, 1, 2], [0, 2, 3]];
        let table = EdgeTable::build(&faces).unwrap();
        let topology = Topology::build(4, &faces).unwrap();
        assert_eq!(table.edges, topology.edges);
        assert_eq!(table.face_edges, topology.face_edges);
        assert_eq!(table.edge_faces, topology.edge_faces);
        // The flipped face that `Topology` rejects is fine for the bare edge table.
        let flipped = EdgeTable::build(&[[0, 1, 2], [0, 3, 2]]).unwrap();
        assert_eq!(
            flipped.edge_faces[flipped.face_edges[0][1]],
            [Some(0), Some(1)]
        );
        assert_eq!(
            EdgeTable::build(&[[0, 1, 2], [1, 0, 3], [0, 1, 4]]).unwrap_err(),
            TopologyError::NonManifoldEdge { a: 0, b: 1 }
        );
    }
}
