//! A triangle mesh under local edits (edge split, collapse and flip) that keep it an
//! oriented manifold with the same boundary loops and holes.

use nalgebra::Vector3;

type Point = Vector3<f64>;

/// Cosine of the largest turn of a face normal an edit may cause: more would fold the
/// surface over itself.
const MIN_NORMAL_COSINE: f64 = 0.3;

/// Faces with one slot per face ever made (dead ones marked), and the live faces at each
/// vertex.
pub(super) struct EditableMesh {
    pub(super) positions: Vec<Point>,
    pub(super) faces: Vec<[usize; 3]>,
    face_alive: Vec<bool>,
    pub(super) vertex_alive: Vec<bool>,
    /// Live faces around each vertex.
    pub(super) vertex_faces: Vec<Vec<usize>>,
    /// On a boundary loop.
    pub(super) boundary: Vec<bool>,
    /// A sharp corner of the outline or a hole: never moved nor removed.
    pub(super) corner: Vec<bool>,
}

/// Cosine of the largest angle between two faces an angle-improving flip may join: beyond
/// it the flip would change the surface's shape, not only its triangles.
const COPLANAR_COSINE: f64 = 0.95;

/// Smallest angle (radians, 5°) a smoothing move may leave in a face, unless the face was
/// already narrower and the move does not narrow it further; and below which
/// [`EditableMesh::flip_toward_wider_angles`] flips faces that are not nearly coplanar.
const MIN_EDITED_ANGLE: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// Whether a move that changes a face's smallest angle from `before` to `after` (radians)
/// makes a needle ([`MIN_EDITED_ANGLE`]).
fn narrows(before: f64, after: f64) -> bool {
    after < before.min(MIN_EDITED_ANGLE)
}

/// The smallest corner angle of a triangle (radians).
fn min_angle(p: [Point; 3]) -> f64 {
    (0..3)
        .map(|k| (p[(k + 1) % 3] - p[k]).angle(&(p[(k + 2) % 3] - p[k])))
        .fold(f64::INFINITY, f64::min)
}

/// Two faces across an interior edge a–b: `faces` run a→b and b→a, `corners` are a, b and
/// the corners c, d opposite the edge in them.
struct Quad {
    faces: [usize; 2],
    corners: [usize; 4],
}

/// The two faces of an edge a–b: the one running a→b and the one running b→a.
struct EdgeFaces {
    forward: Option<usize>,
    backward: Option<usize>,
}

impl EditableMesh {
    /// `faces` over `positions` (an oriented manifold), with its boundary and corner marks.
    pub(super) fn new(
        positions: Vec<Point>,
        faces: Vec<[usize; 3]>,
        boundary: Vec<bool>,
        corner: Vec<bool>,
    ) -> Self {
        let mut vertex_faces = vec![Vec::new(); positions.len()];
        for (f, face) in faces.iter().enumerate() {
            for &v in face {
                vertex_faces[v].push(f);
            }
        }
        EditableMesh {
            vertex_alive: vertex_faces.iter().map(|fs| !fs.is_empty()).collect(),
            face_alive: vec![true; faces.len()],
            positions,
            faces,
            vertex_faces,
            boundary,
            corner,
        }
    }

    /// The live faces, and the live vertices renumbered in order.
    pub(super) fn compact(&self) -> (Vec<Point>, Vec<[usize; 3]>) {
        let mut index = vec![usize::MAX; self.positions.len()];
        let mut positions = Vec::new();
        for (v, p) in self.positions.iter().enumerate() {
            if self.vertex_alive[v] {
                index[v] = positions.len();
                positions.push(*p);
            }
        }
        let faces = (0..self.faces.len())
            .filter(|&f| self.face_alive[f])
            .map(|f| self.faces[f].map(|v| index[v]))
            .collect();
        (positions, faces)
    }

    /// The live faces whose smallest angle is below [`MIN_EDITED_ANGLE`].
    pub(super) fn needles(&self) -> Vec<[usize; 3]> {
        (0..self.faces.len())
            .filter(|&f| self.face_alive[f])
            .map(|f| self.faces[f])
            .filter(|face| min_angle(face.map(|v| self.positions[v])) < MIN_EDITED_ANGLE)
            .collect()
    }

    /// Whether `face` is still a live face (with its corners in this order).
    pub(super) fn has_face(&self, face: [usize; 3]) -> bool {
        self.vertex_faces[face[0]]
            .iter()
            .any(|&f| self.faces[f] == face)
    }

    /// Number of live faces.
    pub(super) fn face_count(&self) -> usize {
        self.face_alive.iter().filter(|&&a| a).count()
    }

    /// Every edge of the live faces once, as `[a, b]` with `a < b`, sorted.
    pub(super) fn edges(&self) -> Vec<[usize; 2]> {
        let mut edges: Vec<[usize; 2]> = (0..self.faces.len())
            .filter(|&f| self.face_alive[f])
            .flat_map(|f| {
                let [a, b, c] = self.faces[f];
                [[a, b], [b, c], [c, a]].map(|[u, v]| [u.min(v), u.max(v)])
            })
            .collect();
        edges.sort_unstable();
        edges.dedup();
        edges
    }

    /// The vertices sharing an edge with `v`, sorted.
    pub(super) fn neighbours(&self, v: usize) -> Vec<usize> {
        let mut n: Vec<usize> = self.vertex_faces[v]
            .iter()
            .flat_map(|&f| self.faces[f])
            .filter(|&u| u != v)
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    /// The boundary neighbours of boundary vertex `v` (two on a manifold boundary).
    pub(super) fn boundary_neighbours(&self, v: usize) -> Vec<usize> {
        self.neighbours(v)
            .into_iter()
            .filter(|&u| {
                let e = self.edge_faces(v, u);
                e.forward.is_none() != e.backward.is_none()
            })
            .collect()
    }

    fn edge_faces(&self, a: usize, b: usize) -> EdgeFaces {
        let mut sides = EdgeFaces {
            forward: None,
            backward: None,
        };
        for &f in &self.vertex_faces[a] {
            let face = self.faces[f];
            for k in 0..3 {
                if face[k] == a && face[(k + 1) % 3] == b {
                    sides.forward = Some(f);
                } else if face[k] == b && face[(k + 1) % 3] == a {
                    sides.backward = Some(f);
                }
            }
        }
        sides
    }

    /// Number of edges at `v`, and the number it should have in a regular mesh.
    fn valence_excess(&self, v: usize) -> i64 {
        let valence = self.neighbours(v).len() as i64;
        valence - if self.boundary[v] { 4 } else { 6 }
    }

    fn face_normal(&self, face: [usize; 3]) -> Point {
        let [a, b, c] = face.map(|v| self.positions[v]);
        (b - a).cross(&(c - a))
    }

    /// Area-weighted normal at `v` (not normalized).
    pub(super) fn vertex_normal(&self, v: usize) -> Point {
        self.vertex_faces[v]
            .iter()
            .map(|&f| self.face_normal(self.faces[f]))
            .sum()
    }

    fn third(&self, f: usize, a: usize, b: usize) -> usize {
        *self.faces[f]
            .iter()
            .find(|&&v| v != a && v != b)
            .expect("a face has three distinct corners")
    }

    fn rotate_to(&self, f: usize, a: usize) -> [usize; 3] {
        let face = self.faces[f];
        let k = face.iter().position(|&v| v == a).expect("a is a corner");
        [face[k], face[(k + 1) % 3], face[(k + 2) % 3]]
    }

    fn add_face(&mut self, face: [usize; 3]) -> usize {
        let f = self.faces.len();
        self.faces.push(face);
        self.face_alive.push(true);
        for v in face {
            self.vertex_faces[v].push(f);
        }
        f
    }

    fn unlink(&mut self, v: usize, f: usize) {
        self.vertex_faces[v].retain(|&g| g != f);
    }

    /// Splits edge a–b at `point`; false when a–b is no longer an edge.
    pub(super) fn split(&mut self, a: usize, b: usize, point: Point) -> bool {
        let sides = self.edge_faces(a, b);
        if sides.forward.is_none() && sides.backward.is_none() {
            return false;
        }
        let m = self.positions.len();
        self.positions.push(point);
        self.vertex_faces.push(Vec::new());
        self.vertex_alive.push(true);
        self.boundary
            .push(sides.forward.is_none() || sides.backward.is_none());
        self.corner.push(false);
        // Face [u, w, x] with the split edge u→w becomes [u, m, x] and [m, w, x].
        for (f, u) in [(sides.forward, a), (sides.backward, b)] {
            let Some(f) = f else { continue };
            let [u, w, x] = self.rotate_to(f, u);
            self.faces[f] = [u, m, x];
            self.unlink(w, f);
            self.vertex_faces[m].push(f);
            self.add_face([m, w, x]);
        }
        true
    }

    /// Whether collapsing a into b keeps the mesh a manifold with the same loops: the link
    /// condition (a and b share only the corners opposite their edge), no interior edge
    /// between two boundary vertices, and no hole reduced to a triangle.
    fn collapse_keeps_topology(&self, a: usize, b: usize) -> bool {
        let sides = self.edge_faces(a, b);
        let opposite: Vec<usize> = [(sides.forward, a, b), (sides.backward, b, a)]
            .iter()
            .filter_map(|&(f, u, w)| f.map(|f| self.third(f, u, w)))
            .collect();
        if opposite.is_empty() {
            return false;
        }
        let nb = self.neighbours(b);
        let shared = self
            .neighbours(a)
            .into_iter()
            .filter(|u| nb.binary_search(u).is_ok())
            .count();
        if shared != opposite.len() {
            return false;
        }
        let boundary_edge = opposite.len() == 1;
        if self.boundary[a] && self.boundary[b] && !boundary_edge {
            return false;
        }
        if boundary_edge {
            let na = self.boundary_neighbours(a);
            let nb = self.boundary_neighbours(b);
            let far_a = na.iter().find(|&&u| u != b);
            let far_b = nb.iter().find(|&&u| u != a);
            if far_a == far_b {
                return false;
            }
        }
        true
    }

    /// Collapses a into b, b moving to `point`, when that keeps the topology, turns no face
    /// normal by much and makes no edge longer than `max_edge`. Returns whether it did.
    pub(super) fn collapse(&mut self, a: usize, b: usize, point: Point, max_edge: f64) -> bool {
        if !self.collapse_keeps_topology(a, b) {
            return false;
        }
        for v in self.neighbours(a).into_iter().chain(self.neighbours(b)) {
            if v != a && v != b && (self.positions[v] - point).norm() > max_edge {
                return false;
            }
        }
        let moved: Vec<usize> = self.vertex_faces[a]
            .iter()
            .chain(&self.vertex_faces[b])
            .copied()
            .filter(|&f| !(self.faces[f].contains(&a) && self.faces[f].contains(&b)))
            .collect();
        for &f in &moved {
            let before = self.face_normal(self.faces[f]);
            let after_face = self.faces[f].map(|v| if v == a { b } else { v });
            let [p, q, r] = after_face.map(|v| if v == b { point } else { self.positions[v] });
            let after = (q - p).cross(&(r - p));
            if after.dot(&before) <= MIN_NORMAL_COSINE * after.norm() * before.norm() {
                return false;
            }
        }
        self.apply_collapse(a, b, point);
        true
    }

    fn apply_collapse(&mut self, a: usize, b: usize, point: Point) {
        let incident = std::mem::take(&mut self.vertex_faces[a]);
        for f in incident {
            if self.faces[f].contains(&b) {
                self.face_alive[f] = false;
                for v in self.faces[f] {
                    if v != a {
                        self.unlink(v, f);
                    }
                }
            } else {
                for v in self.faces[f].iter_mut() {
                    if *v == a {
                        *v = b;
                    }
                }
                self.vertex_faces[b].push(f);
            }
        }
        self.vertex_alive[a] = false;
        self.positions[b] = point;
    }

    /// Flips interior edge a–b when that brings the four vertices' valences closer to
    /// regular and the two new faces keep the surface's orientation. Returns whether it did.
    pub(super) fn flip_toward_regular(&mut self, a: usize, b: usize) -> bool {
        let Some(quad) = self.flippable(a, b) else {
            return false;
        };
        let [_, _, c, d] = quad.corners;
        let excess = [a, b, c, d].map(|v| self.valence_excess(v));
        let before: i64 = excess.iter().map(|e| e * e).sum();
        let after: i64 = [excess[0] - 1, excess[1] - 1, excess[2] + 1, excess[3] + 1]
            .iter()
            .map(|e| e * e)
            .sum();
        if after >= before || !self.flip_keeps_orientation(&quad, MIN_NORMAL_COSINE) {
            return false;
        }
        self.apply_flip(&quad);
        true
    }

    /// Flips interior edge a–b when that raises the smallest angle of its two faces and the
    /// faces are nearly coplanar (so the surface keeps its shape). Returns whether it did.
    pub(super) fn flip_toward_wider_angles(&mut self, a: usize, b: usize) -> bool {
        let Some(quad) = self.flippable(a, b) else {
            return false;
        };
        let [a, b, c, d] = quad.corners;
        let smallest = |faces: [[usize; 3]; 2]| {
            faces
                .iter()
                .map(|f| min_angle(f.map(|v| self.positions[v])))
                .fold(f64::INFINITY, f64::min)
        };
        let before = smallest([[a, b, c], [b, a, d]]);
        // A needle goes even where the surface is rough: it costs the design more than the
        // flip's change of shape does.
        let cosine = if before < MIN_EDITED_ANGLE {
            MIN_NORMAL_COSINE
        } else {
            COPLANAR_COSINE
        };
        let (n1, n2) = (self.face_normal([a, b, c]), self.face_normal([b, a, d]));
        if n1.dot(&n2) <= cosine * n1.norm() * n2.norm() {
            return false;
        }
        let gain = smallest([[a, d, c], [b, c, d]]) - before;
        if gain <= 1e-6 || !self.flip_keeps_orientation(&quad, cosine) {
            return false;
        }
        self.apply_flip(&quad);
        true
    }

    /// Moves `v` to `point` unless that turns one of its faces' normals by much or
    /// [`narrows`] one (projecting onto a noisy surface, or three boundary vertices onto one
    /// straight piece of the outline, would otherwise fold or flatten a face). Returns
    /// whether it did.
    pub(super) fn move_vertex(&mut self, v: usize, point: Point) -> bool {
        let keeps_faces = self.vertex_faces[v].iter().all(|&f| {
            let face = self.faces[f];
            let before = face.map(|u| self.positions[u]);
            let after = face.map(|u| if u == v { point } else { self.positions[u] });
            let (n0, n1) = (
                (before[1] - before[0]).cross(&(before[2] - before[0])),
                (after[1] - after[0]).cross(&(after[2] - after[0])),
            );
            n1.dot(&n0) > MIN_NORMAL_COSINE * n0.norm() * n1.norm()
                && !narrows(min_angle(before), min_angle(after))
        });
        if keeps_faces {
            self.positions[v] = point;
        }
        keeps_faces
    }

    /// The two faces of interior edge a–b and their corners a, b, c (opposite in the face
    /// running a→b), d, when c–d is not already an edge.
    fn flippable(&self, a: usize, b: usize) -> Option<Quad> {
        let sides = self.edge_faces(a, b);
        let (f1, f2) = (sides.forward?, sides.backward?);
        let c = self.third(f1, a, b);
        let d = self.third(f2, b, a);
        if c == d || self.neighbours(c).binary_search(&d).is_ok() {
            return None;
        }
        Some(Quad {
            faces: [f1, f2],
            corners: [a, b, c, d],
        })
    }

    /// Whether both flipped faces turn by less than the angle of cosine `cosine` from the
    /// two faces' mean normal.
    fn flip_keeps_orientation(&self, quad: &Quad, cosine: f64) -> bool {
        let [a, b, c, d] = quad.corners;
        let [f1, f2] = quad.faces;
        let old = self.face_normal(self.faces[f1]) + self.face_normal(self.faces[f2]);
        [[a, d, c], [b, c, d]].iter().all(|&face| {
            let n = self.face_normal(face);
            n.dot(&old) > cosine * n.norm() * old.norm()
        })
    }

    fn apply_flip(&mut self, quad: &Quad) {
        let [a, b, c, d] = quad.corners;
        let [f1, f2] = quad.faces;
        self.faces[f1] = [a, d, c];
        self.faces[f2] = [b, c, d];
        self.unlink(b, f1);
        self.vertex_faces[d].push(f1);
        self.unlink(a, f2);
        self.vertex_faces[c].push(f2);
    }
}
