//! Reading and writing Wavefront OBJ triangle meshes (METHOD.md §1 "Load and prepare the
//! target"; CONTRACT.md `target.obj`, `simulated.obj`).
//!
//! Reading uses the `tobj` crate for parsing and polygon triangulation (fan), with these
//! conventions:
//! - Vertices are merged by **position index only**: normals and texture coordinates are
//!   ignored, so `f 1/4/1 2/5/2 3/6/3` or `f 1//1 2//2 3//3` gives one vertex per `v` line.
//! - Vertex order is the file's `v` order and face order the file's `f` order, across all
//!   `o`/`g` groups, which are merged into one mesh.
//! - Vertices that no face uses are **dropped** (the remaining ones keep their relative order);
//!   [`read_obj_with_info`] reports how many. Point and line elements are ignored.
//! - Errors name the line where possible (out-of-range face indices, unreadable numbers).
//!
//! Only `v` and `f` lines matter to the geometry, so only they are handed to `tobj`: face
//! corners reduced to their position index (`1/4/1` → `1`), which also means a broken
//! `vt`/`vn` reference or a material line cannot reject a good mesh. `tobj` renumbers
//! vertices in the order faces first use them; to keep the file's numbering, each `v` line
//! goes to `tobj` with its 0-based index in the colour slot, and the index is read back from
//! the parsed vertex colour (exact in f64 up to 2⁵³ vertices). Bytes that are not UTF-8
//! (e.g. Latin-1 comments) are replaced, not rejected.
//!
//! Writing prints every coordinate with Rust's shortest round-trip `{}` formatting, so a
//! write→read cycle reproduces the f64 values exactly, and replaces the file atomically
//! (temporary file in the same directory, then rename).

use std::fmt::Write as _;
use std::io::{self, Write};
use std::path::Path;

use nalgebra::Vector3;

use super::formats::MeshFormatError;
use super::TriMesh;
use crate::{Error, Result};

/// What [`read_obj_with_info`] found in the file besides the mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ObjInfo {
    /// Number of `v` lines in the file.
    pub file_vertices: usize,
    /// Vertices used by no face, dropped from the mesh.
    pub unreferenced_vertices_dropped: usize,
}

/// Reads a triangle mesh from an OBJ file (see the module docs for the conventions).
pub fn read_obj(path: &Path) -> Result<TriMesh> {
    read_obj_with_info(path).map(|(mesh, _)| mesh)
}

/// Reads a triangle mesh from an OBJ file and reports what was dropped.
pub fn read_obj_with_info(path: &Path) -> Result<(TriMesh, ObjInfo)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
    // Invalid UTF-8 (usually in comments) becomes U+FFFD; in a number it fails to parse.
    let text = String::from_utf8_lossy(&bytes);
    parse_obj(&text).map_err(|e| Error::input(path, e.to_string()))
}

/// Parses OBJ text; errors are one-line messages without the file name.
pub fn parse_obj(text: &str) -> std::result::Result<(TriMesh, ObjInfo), MeshFormatError> {
    let (tagged, file_vertices) = geometry_lines_for_tobj(text)?;
    // `..Default::default()` keeps this compiling if another crate enables the tobj features
    // (`merging`, `reordering`) that add fields.
    #[allow(clippy::needless_update)]
    let options = tobj::LoadOptions {
        single_index: false,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    // Materials are irrelevant to the geometry: refuse to open any .mtl file.
    let (models, _materials) = tobj::load_obj_buf(&mut tagged.as_bytes(), &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| describe_load_error(text, file_vertices, e))?;

    // Gather faces in file numbering; `position_of[i]` is set for vertices faces use.
    let mut position_of: Vec<Option<Vector3<f64>>> = vec![None; file_vertices];
    let mut faces_in_file_numbering = Vec::new();
    for model in &models {
        let m = &model.mesh;
        let file_index: Vec<usize> = m
            .vertex_color
            .chunks_exact(3)
            .map(|c| c[0] as usize)
            .collect();
        for (local, p) in m.positions.chunks_exact(3).enumerate() {
            position_of[file_index[local]] = Some(Vector3::new(p[0], p[1], p[2]));
        }
        for tri in m.indices.chunks_exact(3) {
            faces_in_file_numbering.push([0, 1, 2].map(|k| file_index[tri[k] as usize]));
        }
    }

    // Only vertices faces use have a position; the others are dropped.
    let positions = position_of
        .iter()
        .map(|p| p.unwrap_or_else(Vector3::zeros))
        .collect();
    let (mesh, dropped) = TriMesh::without_unreferenced(positions, faces_in_file_numbering);
    let info = ObjInfo {
        file_vertices,
        unreferenced_vertices_dropped: dropped,
    };
    Ok((mesh, info))
}

/// Whether `text` reads as OBJ: it has a `v` or `f` line, or no statement at all (only
/// comments and blank lines: an empty OBJ).
pub fn looks_like_obj(text: &str) -> bool {
    let mut keywords = text.lines().filter_map(|line| tokens(line).0).peekable();
    keywords.peek().is_none() || keywords.any(|k| k == "v" || k == "f")
}

/// Splits an OBJ line into its keyword and value tokens, without a trailing `#` comment.
fn tokens(line: &str) -> (Option<&str>, Vec<&str>) {
    let content = line.split('#').next().unwrap_or("");
    let mut words = content.split_whitespace();
    (words.next(), words.collect())
}

/// Keeps only the geometry for tobj: every `v` line as `v x y z <index> 0 0` (see the
/// module docs) and every `f` line with position indices only. Returns the text and the
/// number of vertices. Checks the vertex lines' shape on the way so errors name the line.
fn geometry_lines_for_tobj(text: &str) -> std::result::Result<(String, usize), MeshFormatError> {
    let mut out = String::with_capacity(text.len() + text.len() / 4);
    let mut count = 0usize;
    for (line_no, line) in text.lines().enumerate() {
        let (keyword, values) = tokens(line);
        if keyword == Some("f") {
            if values.len() < 3 {
                return Err(MeshFormatError::BadFace(format!(
                    "line {}: a face needs at least 3 vertices, found {}",
                    line_no + 1,
                    values.len()
                )));
            }
            out.push('f');
            for corner in values {
                let position = corner.split('/').next().unwrap_or("");
                if position.is_empty() {
                    return Err(MeshFormatError::BadFace(format!(
                        "line {}: face corner `{corner}` has no vertex index",
                        line_no + 1
                    )));
                }
                out.push(' ');
                out.push_str(position);
            }
            out.push('\n');
            continue;
        }
        if keyword != Some("v") {
            continue;
        }
        let line_no = line_no + 1;
        match values.len() {
            3 | 6 => {}
            4 => {
                // A homogeneous weight w ≠ 1 would rescale x, y, z; such files are not meshes
                // in mm any more, and the weight slot is needed for the index tag.
                let w: f64 = values[3].parse().map_err(|_| {
                    MeshFormatError::BadNumber(format!(
                        "line {line_no}: cannot read vertex weight `{}`",
                        values[3]
                    ))
                })?;
                if w != 1.0 {
                    return Err(MeshFormatError::Unsupported(format!(
                        "line {line_no}: homogeneous vertex weight w = {w} is not supported (only w = 1)"
                    )));
                }
            }
            n => {
                return Err(MeshFormatError::Malformed(format!(
                    "line {line_no}: a vertex needs 3 coordinates `v x y z` (optionally a colour r g b), found {n} values"
                )))
            }
        }
        for value in &values[..3] {
            if value.parse::<f64>().is_err() {
                return Err(MeshFormatError::BadNumber(format!(
                    "line {line_no}: cannot read vertex coordinate `{value}`"
                )));
            }
        }
        let _ = writeln!(
            out,
            "v {} {} {} {} 0 0",
            values[0], values[1], values[2], count
        );
        count += 1;
    }
    Ok((out, count))
}

/// Turns a `tobj` error into one of ours, locating the offending line when it can.
fn describe_load_error(text: &str, vertex_count: usize, error: tobj::LoadError) -> MeshFormatError {
    if matches!(
        error,
        tobj::LoadError::FaceVertexOutOfBounds | tobj::LoadError::FaceParseError
    ) {
        if let Some(found) = find_bad_face_index(text, vertex_count) {
            return found;
        }
    }
    match error {
        tobj::LoadError::FaceVertexOutOfBounds => MeshFormatError::BadFace(format!(
            "a face refers to a vertex that does not exist (the file defines {vertex_count} vertices)"
        )),
        tobj::LoadError::FaceParseError => {
            MeshFormatError::Malformed("a face line could not be read".to_string())
        }
        other => MeshFormatError::Malformed(format!("cannot read OBJ: {other}")),
    }
}

/// The error of the first face corner whose vertex index is unreadable or out of range.
fn find_bad_face_index(text: &str, vertex_count: usize) -> Option<MeshFormatError> {
    let mut defined_so_far = 0usize;
    for (line_no, line) in text.lines().enumerate() {
        let line_no = line_no + 1;
        let (keyword, values) = tokens(line);
        match keyword {
            Some("v") => defined_so_far += 1,
            Some("f") => {
                for value in values {
                    let index_text = value.split('/').next().unwrap_or("");
                    let Ok(index) = index_text.parse::<i64>() else {
                        return Some(MeshFormatError::BadNumber(format!(
                            "line {line_no}: cannot read face vertex index `{value}`"
                        )));
                    };
                    if index == 0 {
                        return Some(MeshFormatError::BadFace(format!(
                            "line {line_no}: face vertex index 0 is invalid (OBJ indices start at 1)"
                        )));
                    }
                    // Negative indices count back from the last vertex defined so far.
                    let resolved = if index < 0 {
                        defined_so_far as i64 + index + 1
                    } else {
                        index
                    };
                    if resolved < 1 || resolved > vertex_count as i64 {
                        return Some(MeshFormatError::BadFace(format!(
                            "line {line_no}: face refers to vertex {index}, but the file defines only {vertex_count} vertices"
                        )));
                    }
                }
            }
            _ => {}
        }
    }
    None
}

/// Writes `mesh` as OBJ text (`v x y z` lines, then 1-based `f a b c` lines) to any writer.
pub fn write_obj_to(writer: &mut impl Write, mesh: &TriMesh) -> io::Result<()> {
    writeln!(
        writer,
        "# shrink-morph mesh: {} vertices, {} faces, units mm",
        mesh.vertex_count(),
        mesh.face_count()
    )?;
    for p in &mesh.positions {
        // `{}` on f64 prints the shortest decimal that parses back to the same value.
        writeln!(writer, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for f in &mesh.faces {
        writeln!(writer, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
    }
    Ok(())
}

/// Writes `mesh` to `path` atomically: a temporary file in the same directory is written,
/// synced and renamed over `path`, so readers never see a half-written file.
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<()> {
    crate::formats::write_atomic(path, |mut writer| write_obj_to(&mut writer, mesh))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_file_vertex_order_and_ignores_normals() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvn 0 0 1\n\
                    f 3//1 4//2 1//1\nf 1//2 2//1 3//2\n";
        let (mesh, info) = parse_obj(text).unwrap();
        assert_eq!(mesh.vertex_count(), 4);
        assert_eq!(mesh.faces, vec![[2, 3, 0], [0, 1, 2]]);
        assert_eq!(mesh.positions[1], Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(info.unreferenced_vertices_dropped, 0);
    }

    #[test]
    fn texcoords_do_not_duplicate_vertices() {
        // Vertex 1 appears with two different texture coordinates (a UV seam).
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n\
                    f 1/1 2/2 3/3\nf 2/4 4/1 3/2\n";
        let (mesh, _) = parse_obj(text).unwrap();
        assert_eq!(mesh.vertex_count(), 4);
        assert_eq!(mesh.faces, vec![[0, 1, 2], [1, 3, 2]]);
    }

    #[test]
    fn quads_and_polygons_are_triangulated_and_groups_merged() {
        let text = "o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nf 1 2 3 4\n\
                    g b\nf 2 5 6 3\n";
        let (mesh, _) = parse_obj(text).unwrap();
        assert_eq!(mesh.face_count(), 4);
        assert_eq!(mesh.vertex_count(), 6);
        assert!((mesh.total_area() - 2.0).abs() < 1e-15);
        // Both groups share vertices 2 and 3 (1-based): no duplicates at the seam.
        let uses_v1 = mesh.faces.iter().filter(|f| f.contains(&1)).count();
        assert_eq!(uses_v1, 3);
    }

    #[test]
    fn broken_texture_and_normal_references_do_not_matter() {
        // vt 9 and vn 7 do not exist, and the material line is empty: geometry is fine.
        let text = "usemtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/9/7 2/9/7 3/9/7\nl 1 2\n";
        let (mesh, _) = parse_obj(text).unwrap();
        assert_eq!(mesh.faces, vec![[0, 1, 2]]);
    }

    #[test]
    fn negative_indices_and_comments_are_understood() {
        let text = "v 0 0 0 # origin\nv 1 0 0\nv 0 1 0\nf -3 -2 -1 # last three\n";
        let (mesh, _) = parse_obj(text).unwrap();
        assert_eq!(mesh.faces, vec![[0, 1, 2]]);
    }

    #[test]
    fn unreferenced_vertices_are_dropped_keeping_order() {
        let text = "v 9 9 9\nv 0 0 0\nv 1 0 0\nv 8 8 8\nv 0 1 0\nf 2 3 5\n";
        let (mesh, info) = parse_obj(text).unwrap();
        assert_eq!(info.file_vertices, 5);
        assert_eq!(info.unreferenced_vertices_dropped, 2);
        assert_eq!(mesh.faces, vec![[0, 1, 2]]);
        assert_eq!(mesh.positions[2], Vector3::new(0.0, 1.0, 0.0));
    }

    #[test]
    fn bad_indices_name_the_line() {
        let message = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
            .unwrap_err()
            .to_string();
        assert_eq!(
            message,
            "line 4: face refers to vertex 7, but the file defines only 3 vertices"
        );
        let message = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n")
            .unwrap_err()
            .to_string();
        assert!(
            message.starts_with("line 4: face vertex index 0 is invalid"),
            "{message}"
        );
        let message = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n")
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("line 4") && message.contains("`x`"),
            "{message}"
        );
        let message = parse_obj("v 0 0 0\nv 1 zero 0\n").unwrap_err().to_string();
        assert_eq!(message, "line 2: cannot read vertex coordinate `zero`");
        let message = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2\n")
            .unwrap_err()
            .to_string();
        assert_eq!(message, "line 3: a face needs at least 3 vertices, found 2");
        let message = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 /3\n")
            .unwrap_err()
            .to_string();
        assert_eq!(message, "line 4: face corner `/3` has no vertex index");
        let message = parse_obj("v 0 0\n").unwrap_err().to_string();
        assert!(
            message.starts_with("line 1: a vertex needs 3 coordinates"),
            "{message}"
        );
    }

    #[test]
    fn coordinates_round_trip_exactly() {
        let positions = vec![
            Vector3::new(0.1, -1.0 / 3.0, 1e-300),
            Vector3::new(std::f64::consts::PI * 1e7, 2.0f64.sqrt(), -0.0),
            Vector3::new(123456.78901234568, f64::MIN_POSITIVE, 5e-324),
        ];
        let mesh = TriMesh::new(positions, vec![[0, 1, 2]]);
        let mut buffer = Vec::new();
        write_obj_to(&mut buffer, &mesh).unwrap();
        let (back, _) = parse_obj(std::str::from_utf8(&buffer).unwrap()).unwrap();
        assert_eq!(back, mesh);
        for (a, b) in back.positions.iter().zip(&mesh.positions) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
    }

    #[test]
    fn write_replaces_the_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("shrink-morph-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.obj");
        std::fs::write(&path, "old contents").unwrap();
        let mesh = TriMesh::new(
            vec![Vector3::zeros(), Vector3::x(), Vector3::y()],
            vec![[0, 1, 2]],
        );
        write_obj(&path, &mesh).unwrap();
        assert_eq!(read_obj(&path).unwrap(), mesh);
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name() != "out.obj")
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
        // A directory that does not exist is an input error naming the path.
        let missing = dir.join("no-such-dir").join("x.obj");
        let err = write_obj(&missing, &mesh).unwrap_err().to_string();
        assert!(
            err.contains("no-such-dir") && err.contains("no such file"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
