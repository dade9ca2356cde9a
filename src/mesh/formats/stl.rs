//! STL, ASCII and binary: triangles as three corner positions each, which [`weld`] turns
//! into shared vertices.
//!
//! Binary: an 80-byte header, a little-endian u32 triangle count, then 50 bytes a triangle
//! (normal, three corners as little-endian f32, a u16 attribute); the file must hold exactly
//! the triangles it declares. ASCII: `solid name`, then per facet `facet normal nx ny nz`,
//! `outer loop`, `vertex x y z` lines, `endloop`, `endfacet`, and `endsolid`; keywords in
//! any case, several solids in a row merge, a loop of more than three corners is
//! fan-triangulated, and a missing final `endsolid` is forgiven (a file cut inside a facet
//! is not). Normals are ignored: the corner order gives the orientation.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::{number, Indexed, MeshFormatError};

/// Corners closer than this fraction of the bounding-box diagonal are one vertex. Just
/// above the rounding of f32 coordinates (binary STL) for a model near the origin, so
/// copies of a vertex rounded differently by the writer weld, while distinct vertices of
/// any printable mesh (0.1 mm on a 100 mm shell is 1e-3) stay apart.
pub const WELD_RELATIVE_TOLERANCE: f64 = 1e-7;

/// Size of the header and triangle count of a binary STL (bytes).
const BINARY_HEADER: usize = 84;
/// Size of one triangle record of a binary STL (bytes).
const BINARY_TRIANGLE: usize = 50;

/// One triangle as its three corners.
type Corners = [Vector3<f64>; 3];

/// Whether `bytes` has exactly the size of a binary STL with the count it declares.
pub(super) fn is_binary(bytes: &[u8]) -> bool {
    declared_triangles(bytes)
        .is_some_and(|n| (bytes.len() - BINARY_HEADER) as u64 == n as u64 * BINARY_TRIANGLE as u64)
}

/// Whether `text` starts like an ASCII STL: its first word is `solid`.
pub(super) fn is_ascii(text: &str) -> bool {
    text.split_whitespace()
        .next()
        .is_some_and(|w| w.eq_ignore_ascii_case("solid"))
}

/// The triangle count in the header of a binary STL, if the file is long enough to have one.
fn declared_triangles(bytes: &[u8]) -> Option<u32> {
    let count = bytes.get(BINARY_HEADER - 4..BINARY_HEADER)?;
    Some(u32::from_le_bytes(count.try_into().ok()?))
}

/// Reads the triangles of a binary STL; fails when the size does not match the count.
pub(super) fn parse_binary(bytes: &[u8]) -> Result<Vec<Corners>, MeshFormatError> {
    let Some(declared) = declared_triangles(bytes) else {
        return Err(MeshFormatError::Truncated(format!(
            "binary STL: the file has {} bytes, fewer than the {BINARY_HEADER} of its header and triangle count",
            bytes.len()
        )));
    };
    let body = &bytes[BINARY_HEADER..];
    let held = body.len() / BINARY_TRIANGLE;
    if held as u64 != declared as u64 || !body.len().is_multiple_of(BINARY_TRIANGLE) {
        let rest = body.len() % BINARY_TRIANGLE;
        let partial = if rest > 0 {
            format!(" and {rest} bytes of another")
        } else {
            String::new()
        };
        return Err(MeshFormatError::Truncated(format!(
            "binary STL: {declared} triangles declared, file holds {held}{partial}"
        )));
    }
    let f32_at = |record: &[u8], k: usize| {
        let b = &record[4 * k..4 * k + 4];
        f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    Ok(body
        .chunks_exact(BINARY_TRIANGLE)
        .map(|record| {
            // Skip the normal (3 floats); the corners are the next 9.
            [0, 1, 2].map(|c| {
                let k = 3 + 3 * c;
                Vector3::new(
                    f32_at(record, k),
                    f32_at(record, k + 1),
                    f32_at(record, k + 2),
                )
            })
        })
        .collect())
}

/// Where an ASCII STL reader is: what it expects next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// Before a solid or after `endsolid`.
    Outside,
    /// In a solid, between facets.
    Solid,
    /// After `facet`, before `outer loop`.
    Facet,
    /// In a loop, reading `vertex` lines.
    Loop,
    /// After `endloop`, before `endfacet`.
    LoopDone,
}

/// Reads the triangles of an ASCII STL; errors name the line.
pub(super) fn parse_ascii(text: &str) -> Result<Vec<Corners>, MeshFormatError> {
    let mut triangles = Vec::new();
    let mut corners: Vec<Vector3<f64>> = Vec::new();
    let mut place = Place::Outside;
    let mut last_line = 0;
    for (line_no, line) in text.lines().enumerate() {
        let line_no = line_no + 1;
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        last_line = line_no;
        let keyword = keyword.to_ascii_lowercase();
        let next = match (place, keyword.as_str()) {
            (Place::Outside, "solid") => Place::Solid,
            (Place::Solid, "facet") => Place::Facet,
            (Place::Solid, "endsolid") => Place::Outside,
            (Place::Facet, "outer") => Place::Loop,
            (Place::Loop, "vertex") => {
                corners.push(vertex(words, line_no)?);
                Place::Loop
            }
            (Place::Loop, "endloop") if corners.len() >= 3 => Place::LoopDone,
            (Place::Loop, "endloop") => {
                return Err(MeshFormatError::BadFace(format!(
                    "ASCII STL line {line_no}: a facet needs at least 3 vertices, found {}",
                    corners.len()
                )))
            }
            (Place::LoopDone, "endfacet") => {
                for pair in corners[1..].windows(2) {
                    triangles.push([corners[0], pair[0], pair[1]]);
                }
                corners.clear();
                Place::Solid
            }
            (_, found) => {
                return Err(MeshFormatError::Malformed(format!(
                    "ASCII STL line {line_no}: `{found}` where {} was expected",
                    expected(place)
                )))
            }
        };
        place = next;
    }
    if !matches!(place, Place::Outside | Place::Solid) {
        return Err(MeshFormatError::Truncated(format!(
            "ASCII STL: the file ends inside a facet (line {last_line})"
        )));
    }
    Ok(triangles)
}

/// What may come next at `place`, for messages.
fn expected(place: Place) -> &'static str {
    match place {
        Place::Outside => "`solid`",
        Place::Solid => "`facet` or `endsolid`",
        Place::Facet => "`outer loop`",
        Place::Loop => "`vertex` or `endloop`",
        Place::LoopDone => "`endfacet`",
    }
}

/// The position of a `vertex x y z` line from its words after the keyword.
fn vertex<'a>(
    words: impl Iterator<Item = &'a str>,
    line_no: usize,
) -> Result<Vector3<f64>, MeshFormatError> {
    let words: Vec<&str> = words.collect();
    if words.len() != 3 {
        return Err(MeshFormatError::Malformed(format!(
            "ASCII STL line {line_no}: a vertex needs 3 coordinates, found {}",
            words.len()
        )));
    }
    let mut p = Vector3::zeros();
    for (k, word) in words.iter().enumerate() {
        p[k] = number(word, "vertex coordinate")
            .map_err(|e| e.context(format_args!("ASCII STL line {line_no}")))?;
    }
    Ok(p)
}

/// Turns triangles given by their corners into positions and indexed triangles: corners
/// within [`WELD_RELATIVE_TOLERANCE`] of the bounding-box diagonal of an earlier vertex
/// become that vertex (vertices numbered in order of first appearance). Triangles whose
/// corners weld together are dropped: they are slivers thinner than the tolerance.
pub(super) fn weld(triangles: &[Corners]) -> Indexed {
    let corners = triangles.iter().flatten();
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in corners.clone().filter(|p| p.iter().all(|c| c.is_finite())) {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let tolerance = WELD_RELATIVE_TOLERANCE * (hi - lo).norm();
    let mut grid = WeldGrid::new(tolerance);
    let mut positions = Vec::new();
    let mut faces = Vec::with_capacity(triangles.len());
    for triangle in triangles {
        let face = triangle.map(|p| grid.vertex(p, &mut positions));
        if face[0] != face[1] && face[1] != face[2] && face[2] != face[0] {
            faces.push(face);
        }
    }
    (positions, faces)
}

/// The vertices welded so far, hashed by cells of the tolerance's size, so that a vertex
/// within the tolerance of a point lies in the point's cell or a neighbouring one.
struct WeldGrid {
    tolerance: f64,
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl WeldGrid {
    fn new(tolerance: f64) -> Self {
        WeldGrid {
            // A zero (or non-finite) tolerance welds exact copies only.
            tolerance: if tolerance.is_finite() {
                tolerance
            } else {
                0.0
            },
            cells: HashMap::new(),
        }
    }

    /// The cell of `p`; with no tolerance, the bits of the coordinates.
    fn cell(&self, p: &Vector3<f64>) -> [i64; 3] {
        if self.tolerance > 0.0 {
            // `as` saturates, and NaN goes to 0: such points are rejected later anyway.
            [0, 1, 2].map(|k| (p[k] / self.tolerance).floor() as i64)
        } else {
            [0, 1, 2].map(|k| p[k].to_bits() as i64)
        }
    }

    /// The index of the vertex `p` welds to, adding it to `positions` if there is none.
    fn vertex(&mut self, p: Vector3<f64>, positions: &mut Vec<Vector3<f64>>) -> usize {
        let cell = self.cell(&p);
        let reach = if self.tolerance > 0.0 { 1 } else { 0 };
        for dx in -reach..=reach {
            for dy in -reach..=reach {
                for dz in -reach..=reach {
                    let near = [
                        cell[0].saturating_add(dx),
                        cell[1].saturating_add(dy),
                        cell[2].saturating_add(dz),
                    ];
                    let found = self.cells.get(&near).and_then(|ids| {
                        ids.iter()
                            .copied()
                            .find(|&v| (positions[v] - p).norm() <= self.tolerance)
                    });
                    if let Some(v) = found {
                        return v;
                    }
                }
            }
        }
        positions.push(p);
        self.cells
            .entry(cell)
            .or_default()
            .push(positions.len() - 1);
        positions.len() - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = "solid square\n\
        facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 1 1 0\n endloop\nendfacet\n\
        FACET NORMAL 0 0 1\n OUTER LOOP\n  VERTEX 0 0 0\n  VERTEX 1 1 0\n  VERTEX 0 1 1e-12\n ENDLOOP\nENDFACET\n\
        endsolid square\n";

    #[test]
    fn ascii_facets_weld_into_shared_vertices() {
        let triangles = parse_ascii(SQUARE).unwrap();
        assert_eq!(triangles.len(), 2);
        let (positions, faces) = weld(&triangles);
        // 4 vertices: the ends of the diagonal are shared.
        assert_eq!(positions.len(), 4);
        assert_eq!(faces, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn corners_within_the_tolerance_weld_and_collapsed_triangles_go() {
        let v = |x: f64, y: f64| Vector3::new(x, y, 0.0);
        let eps = 0.5 * WELD_RELATIVE_TOLERANCE * 2f64.sqrt();
        let triangles = [
            [v(0., 0.), v(1., 0.), v(1., 1.)],
            [v(eps, 0.), v(1., 1. + eps), v(0., 1.)],
            // A sliver thinner than the tolerance: two corners weld, so it is dropped.
            [v(1., 0.), v(1. + eps, 0.), v(1., 1.)],
        ];
        let (positions, faces) = weld(&triangles);
        assert_eq!(positions.len(), 4);
        assert_eq!(faces, vec![[0, 1, 2], [0, 2, 3]]);
        // Three times the tolerance apart: distinct.
        let far = 3.0 * WELD_RELATIVE_TOLERANCE * 2f64.sqrt();
        let (positions, _) = weld(&[triangles[0], [v(far, 0.), v(1., 1.), v(0., 1.)]]);
        assert_eq!(positions.len(), 5);
    }

    #[test]
    fn ascii_damage_names_the_line() {
        let cut = &SQUARE[..SQUARE.find("ENDLOOP").unwrap()];
        assert_eq!(
            parse_ascii(cut).unwrap_err().to_string(),
            "ASCII STL: the file ends inside a facet (line 13)"
        );
        for (from, to, message) in [
            (
                "1e-12",
                "1e-1x",
                "ASCII STL line 13: cannot read vertex coordinate `1e-1x`",
            ),
            (
                "OUTER LOOP",
                "VERTEX 0 0 0",
                "ASCII STL line 10: `vertex` where `outer loop` was expected",
            ),
        ] {
            assert_eq!(
                parse_ascii(&SQUARE.replace(from, to))
                    .unwrap_err()
                    .to_string(),
                message
            );
        }
        let two = SQUARE.replacen("  vertex 1 1 0\n", "", 1);
        assert!(parse_ascii(&two)
            .unwrap_err()
            .to_string()
            .contains("at least 3 vertices, found 2"));
        // No final `endsolid`: forgiven.
        let open = &SQUARE[..SQUARE.find("endsolid").unwrap()];
        assert_eq!(parse_ascii(open).unwrap().len(), 2);
    }

    #[test]
    fn binary_counts_must_match_the_size() {
        let mut bytes = vec![0u8; 80];
        bytes.extend_from_slice(&2u32.to_le_bytes());
        bytes.extend_from_slice(&[0u8; 12]);
        for c in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
        bytes.extend_from_slice(&[0u8; 2]);
        assert_eq!(bytes.len(), 134);
        assert_eq!(
            parse_binary(&bytes).unwrap_err().to_string(),
            "binary STL: 2 triangles declared, file holds 1"
        );
        bytes[80] = 1;
        let triangles = parse_binary(&bytes).unwrap();
        assert_eq!(triangles[0][1], Vector3::new(1.0, 0.0, 0.0));
        assert!(is_binary(&bytes));
        bytes.truncate(120);
        assert_eq!(
            parse_binary(&bytes).unwrap_err().to_string(),
            "binary STL: 1 triangles declared, file holds 0 and 36 bytes of another"
        );
        assert!(parse_binary(&bytes[..50])
            .unwrap_err()
            .to_string()
            .contains("fewer than the 84"));
    }
}
