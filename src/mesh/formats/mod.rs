//! Reading a target mesh in any format users bring: OBJ ([`super::obj`]), STL (ASCII and
//! binary), PLY (ASCII and binary of either byte order), OFF and 3MF.
//!
//! [`read_mesh`] is the one entry point. The format is told by the content, not the name
//! ([`detect`]); the extension only decides that a damaged binary file ending in `.stl` is
//! read, and reported, as binary STL. Every reader returns positions in the file's own
//! numbering and triangles; polygons are fan-triangulated from their first corner, as OBJ
//! polygons are. Vertices no face uses are then dropped, as for OBJ. Positions are in mm:
//! OBJ, STL, PLY and OFF carry no unit and are taken as mm (the design scales the target to
//! `--width` anyway); 3MF coordinates are converted from the model's `unit`.
//!
//! Errors are one line naming the format and the problem; [`read_mesh`] adds the file.

mod error;
mod off;
mod ply;
mod stl;
mod threemf;

use std::path::Path;

use nalgebra::Vector3;

pub use error::MeshFormatError;

use super::{obj, TriMesh};
use crate::{Error, Result};

/// Vertex positions in the file's numbering and triangles indexing them: what a reader gives.
type Indexed = (Vec<Vector3<f64>>, Vec<[usize; 3]>);

/// The file formats [`read_mesh`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// Wavefront OBJ text.
    Obj,
    /// STL text (`solid` … `facet` … `endsolid`).
    AsciiStl,
    /// STL binary (80-byte header, u32 triangle count, 50 bytes a triangle).
    BinaryStl,
    /// Stanford PLY, ASCII or binary.
    Ply,
    /// Geomview OFF text (and its `COFF`, `NOFF`, `STOFF` variants).
    Off,
    /// 3D Manufacturing Format: a zip holding an XML model.
    ThreeMf,
}

impl std::fmt::Display for MeshFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            MeshFormat::Obj => "OBJ",
            MeshFormat::AsciiStl => "ASCII STL",
            MeshFormat::BinaryStl => "binary STL",
            MeshFormat::Ply => "PLY",
            MeshFormat::Off => "OFF",
            MeshFormat::ThreeMf => "3MF",
        })
    }
}

/// What [`read_mesh`] found in the file besides the mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshInfo {
    /// The format the content was read as.
    pub format: MeshFormat,
    /// Vertices the file defines (for STL: after welding the triangles' corners).
    pub file_vertices: usize,
    /// Vertices used by no face, dropped from the mesh.
    pub unreferenced_vertices_dropped: usize,
}

/// Reads the triangle mesh in `path`, whatever its format (see the module docs).
///
/// Fails with an input error naming the file when it cannot be read, when its content is
/// no format listed in [`MeshFormat`], or when it is damaged (truncated, a bad number, a face
/// referring to a vertex that does not exist). The mesh is not validated: see
/// [`load_target`](super::load_target).
pub fn read_mesh(path: &Path) -> Result<(TriMesh, MeshInfo)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
    // A byte-order mark, which some Windows programs put before text, is no content.
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes);
    detect(bytes, path)
        .ok_or(MeshFormatError::UnknownFormat)
        .and_then(|format| parse(format, bytes))
        .map_err(|e| Error::input(path, e.to_string()))
}

/// Parses `bytes` as `format`; errors name neither the file nor, for OBJ, the format.
fn parse(
    format: MeshFormat,
    bytes: &[u8],
) -> std::result::Result<(TriMesh, MeshInfo), MeshFormatError> {
    let (positions, triangles) = match format {
        MeshFormat::Obj => {
            // Invalid UTF-8 (usually in comments) becomes U+FFFD; in a number it fails to parse.
            let (mesh, info) = obj::parse_obj(&String::from_utf8_lossy(bytes))?;
            let info = MeshInfo {
                format,
                file_vertices: info.file_vertices,
                unreferenced_vertices_dropped: info.unreferenced_vertices_dropped,
            };
            return Ok((mesh, info));
        }
        MeshFormat::AsciiStl => stl::weld(&stl::parse_ascii(&String::from_utf8_lossy(bytes))?),
        MeshFormat::BinaryStl => stl::weld(&stl::parse_binary(bytes)?),
        MeshFormat::Ply => ply::parse(bytes)?,
        MeshFormat::Off => off::parse(&String::from_utf8_lossy(bytes))?,
        MeshFormat::ThreeMf => threemf::parse(bytes)?,
    };
    Ok(drop_unreferenced(format, positions, triangles))
}

/// The format of `bytes`, read from `path`, or `None` when it is none that this module reads.
///
/// By content: a zip is 3MF; a file whose size is exactly that of a binary STL with the
/// count its header declares is binary STL (checked before text, since binary STL headers
/// often begin with `solid`); a first line `ply` is PLY; a first keyword `OFF` (or a variant)
/// is OFF; text beginning with `solid` is ASCII STL; other text is OBJ when it has `v` or `f`
/// lines or nothing but comments. A binary file named `*.stl` that fits nothing else is read
/// as binary STL, so that its damage is reported.
pub fn detect(bytes: &[u8], path: &Path) -> Option<MeshFormat> {
    if bytes.starts_with(b"PK\x03\x04") {
        return Some(MeshFormat::ThreeMf);
    }
    if stl::is_binary(bytes) {
        return Some(MeshFormat::BinaryStl);
    }
    if ply::is_ply(bytes) {
        return Some(MeshFormat::Ply);
    }
    if !is_text(bytes) {
        let named_stl = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("stl"));
        return named_stl.then_some(MeshFormat::BinaryStl);
    }
    let text = String::from_utf8_lossy(bytes);
    if off::is_off(&text) {
        Some(MeshFormat::Off)
    } else if stl::is_ascii(&text) {
        Some(MeshFormat::AsciiStl)
    } else if obj::looks_like_obj(&text) {
        Some(MeshFormat::Obj)
    } else {
        None
    }
}

/// Whether `bytes` can be text: no control characters other than white space. Bytes above
/// 0x7f pass (Latin-1 comments in OBJ files); binary data almost always has a NUL or another
/// control byte.
fn is_text(bytes: &[u8]) -> bool {
    bytes
        .iter()
        .all(|&b| b >= 0x20 || matches!(b, b'\t' | b'\n' | b'\r' | 0x0b | 0x0c))
}

/// Appends polygon number `face` (0-based, for messages) with the file's 0-based `corners`
/// to `triangles`, fan-triangulated from its first corner. Fails when it has fewer than 3
/// corners or refers to a vertex beyond `vertex_count`.
fn push_polygon(
    triangles: &mut Vec<[usize; 3]>,
    face: usize,
    corners: &[i64],
    vertex_count: usize,
) -> std::result::Result<(), MeshFormatError> {
    if corners.len() < 3 {
        return Err(MeshFormatError::BadFace(format!(
            "face {face} has {} corners; a face needs at least 3",
            corners.len()
        )));
    }
    let mut indices = Vec::with_capacity(corners.len());
    for &corner in corners {
        match usize::try_from(corner) {
            Ok(v) if v < vertex_count => indices.push(v),
            _ => {
                return Err(MeshFormatError::BadFace(format!(
                    "face {face} refers to vertex {corner}, but the file has {vertex_count} vertices (numbered from 0)"
                )))
            }
        }
    }
    for pair in indices[1..].windows(2) {
        triangles.push([indices[0], pair[0], pair[1]]);
    }
    Ok(())
}

/// The mesh of `positions` and `triangles` without the vertices no triangle uses (the others
/// keep their order), and what was dropped.
fn drop_unreferenced(
    format: MeshFormat,
    positions: Vec<Vector3<f64>>,
    triangles: Vec<[usize; 3]>,
) -> (TriMesh, MeshInfo) {
    let file_vertices = positions.len();
    let (mesh, dropped) = TriMesh::without_unreferenced(positions, triangles);
    let info = MeshInfo {
        format,
        file_vertices,
        unreferenced_vertices_dropped: dropped,
    };
    (mesh, info)
}

/// Reads a decimal number token; the message names `what` and the token.
fn number(token: &str, what: &str) -> std::result::Result<f64, MeshFormatError> {
    token
        .parse()
        .map_err(|_| MeshFormatError::BadNumber(format!("cannot read {what} `{token}`")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn content_decides_the_format() {
        let p = Path::new("mesh.obj");
        let f = |bytes: &[u8]| detect(bytes, p);
        assert_eq!(f(b"PK\x03\x04rest"), Some(MeshFormat::ThreeMf));
        assert_eq!(f(b"ply\nformat ascii 1.0\n"), Some(MeshFormat::Ply));
        assert_eq!(f(b"ply\r\nformat ascii 1.0\r\n"), Some(MeshFormat::Ply));
        assert_eq!(f(b"# comment\nCOFF\n3 1 0\n"), Some(MeshFormat::Off));
        assert_eq!(f(b"OFF 3 1 0\n"), Some(MeshFormat::Off));
        assert_eq!(
            f(b"solid x\n facet normal 0 0 1\n"),
            Some(MeshFormat::AsciiStl)
        );
        assert_eq!(f(b"v 0 0 0\nf 1 2 3\n"), Some(MeshFormat::Obj));
        assert_eq!(f(b"# nothing\n"), Some(MeshFormat::Obj));
        assert_eq!(f(b""), Some(MeshFormat::Obj));
        assert_eq!(f(b"Hello, world.\nNot a mesh.\n"), None);
        assert_eq!(f(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR"), None);
        // A binary STL whose header begins with `solid`, as many exporters write it.
        let mut stl = b"solid exported".to_vec();
        stl.resize(80, b' ');
        stl.extend_from_slice(&1u32.to_le_bytes());
        stl.extend_from_slice(&[0u8; 50]);
        assert_eq!(f(&stl), Some(MeshFormat::BinaryStl));
        // Truncated, it is still binary STL when named so, and unknown otherwise.
        stl.truncate(100);
        assert_eq!(
            detect(&stl, Path::new("x.STL")),
            Some(MeshFormat::BinaryStl)
        );
        assert_eq!(f(&stl), None);
    }

    #[test]
    fn polygons_fan_from_the_first_corner_and_indices_are_checked() {
        let mut triangles = Vec::new();
        push_polygon(&mut triangles, 0, &[4, 1, 2, 3], 5).unwrap();
        assert_eq!(triangles, vec![[4, 1, 2], [4, 2, 3]]);
        let message = push_polygon(&mut triangles, 7, &[0, 1, 5], 5).unwrap_err();
        assert_eq!(
            message.to_string(),
            "face 7 refers to vertex 5, but the file has 5 vertices (numbered from 0)"
        );
        assert!(push_polygon(&mut triangles, 1, &[0, -1, 2], 5).is_err());
        let message = push_polygon(&mut triangles, 2, &[0, 1], 5).unwrap_err();
        assert_eq!(
            message.to_string(),
            "face 2 has 2 corners; a face needs at least 3"
        );
    }

    #[test]
    fn unused_vertices_are_dropped_keeping_order() {
        let p = |x: f64| Vector3::new(x, 0.0, 0.0);
        let (mesh, info) = drop_unreferenced(
            MeshFormat::Ply,
            vec![p(0.), p(1.), p(2.), p(3.)],
            vec![[3, 1, 2]],
        );
        assert_eq!(mesh.positions, vec![p(1.), p(2.), p(3.)]);
        assert_eq!(mesh.faces, vec![[2, 0, 1]]);
        assert_eq!(
            (info.file_vertices, info.unreferenced_vertices_dropped),
            (4, 1)
        );
    }
}
