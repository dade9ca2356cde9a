//! OFF (Geomview object file format), text.
//!
//! A header keyword `OFF`, or a variant with per-vertex extras (`COFF`, `NOFF`, `CNOFF`,
//! `STOFF`, …), then the counts `vertices faces [edges]` (on the keyword's line or the
//! next), one vertex a line (the first three numbers are x, y, z; colours, normals and
//! texture coordinates after them are ignored) and one face a line (`n i1 … in`, 0-based,
//! then an optional colour, ignored). Blank lines and `#` comments are skipped anywhere.
//! Binary OFF and the 4-dimensional `4OFF`/`nOFF` are refused with a message.

use nalgebra::Vector3;

use super::{number, push_polygon, Indexed, MeshFormatError};

/// Whether the first word of `text` (after comments) is an OFF header keyword.
pub(super) fn is_off(text: &str) -> bool {
    content_lines(text)
        .next()
        .and_then(|(_, words)| words.first().copied())
        .is_some_and(is_keyword)
}

/// Whether `word` is `[ST][C][N][4][n]OFF`.
fn is_keyword(word: &str) -> bool {
    let Some(prefix) = word.strip_suffix("OFF") else {
        return false;
    };
    let rest = prefix.strip_prefix("ST").unwrap_or(prefix);
    let rest = rest.strip_prefix('C').unwrap_or(rest);
    let rest = rest.strip_prefix('N').unwrap_or(rest);
    let rest = rest.strip_prefix('4').unwrap_or(rest);
    rest.is_empty() || rest == "n"
}

/// The lines with content, as 1-based line numbers and words, comments removed.
fn content_lines(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(i, line)| {
        let content = line.split('#').next().unwrap_or("");
        let words: Vec<&str> = content.split_whitespace().collect();
        (!words.is_empty()).then_some((i + 1, words))
    })
}

/// Reads the vertex positions and the triangles of an OFF file; errors name the line.
pub(super) fn parse(text: &str) -> Result<Indexed, MeshFormatError> {
    let mut lines = content_lines(text);
    let (_, header) = lines
        .next()
        .ok_or_else(|| MeshFormatError::Malformed("OFF: no header".into()))?;
    let keyword = header[0];
    if keyword.contains('4') || keyword.ends_with("nOFF") {
        return Err(MeshFormatError::Unsupported(format!(
            "OFF: `{keyword}` is 4- or n-dimensional; only 3D OFF is read"
        )));
    }
    let mut counts = header[1..].to_vec();
    if counts.first() == Some(&"BINARY") {
        return Err(MeshFormatError::Unsupported(
            "OFF: binary OFF is not read (only text)".into(),
        ));
    }
    let mut counts_line = 1;
    if counts.is_empty() {
        let (line_no, words) = lines.next().ok_or_else(|| {
            MeshFormatError::Truncated("OFF: the file ends before the counts".into())
        })?;
        counts = words;
        counts_line = line_no;
    }
    let count = |k: usize| -> Result<usize, MeshFormatError> {
        let word = counts.get(k).ok_or_else(|| {
            MeshFormatError::Malformed(format!(
                "OFF line {counts_line}: expected the counts `vertices faces edges`"
            ))
        })?;
        word.parse().map_err(|_| {
            MeshFormatError::BadNumber(format!(
                "OFF line {counts_line}: cannot read the count `{word}`"
            ))
        })
    };
    let (vertex_count, face_count) = (count(0)?, count(1)?);
    let ends = |read: usize, of: usize, what: &str| {
        MeshFormatError::Truncated(format!(
            "OFF: the file ends after {read} of its {of} {what}"
        ))
    };
    // Counts come from the file: reserve no more than it can hold.
    let mut positions = Vec::with_capacity(vertex_count.min(text.len()));
    for v in 0..vertex_count {
        let (line_no, words) = lines
            .next()
            .ok_or_else(|| ends(v, vertex_count, "vertices"))?;
        if words.len() < 3 {
            return Err(MeshFormatError::Malformed(format!(
                "OFF line {line_no}: a vertex needs 3 coordinates, found {}",
                words.len()
            )));
        }
        let mut p = Vector3::zeros();
        for k in 0..3 {
            p[k] = number(words[k], "vertex coordinate")
                .map_err(|e| e.context(format_args!("OFF line {line_no}")))?;
        }
        positions.push(p);
    }
    let mut triangles = Vec::with_capacity(face_count.min(text.len()));
    for f in 0..face_count {
        let (line_no, words) = lines.next().ok_or_else(|| ends(f, face_count, "faces"))?;
        let at_line = |e: MeshFormatError| e.context(format_args!("OFF line {line_no}"));
        let corners = face_corners(&words).map_err(at_line)?;
        push_polygon(&mut triangles, f, &corners, vertex_count).map_err(at_line)?;
    }
    Ok((positions, triangles))
}

/// The corner indices of a face line `n i1 … in [colour]`.
fn face_corners(words: &[&str]) -> Result<Vec<i64>, MeshFormatError> {
    let n: usize = words[0].parse().map_err(|_| {
        MeshFormatError::BadNumber(format!("cannot read the corner count `{}`", words[0]))
    })?;
    if words.len() <= n {
        return Err(MeshFormatError::Malformed(format!(
            "the face declares {n} corners but lists {}",
            words.len() - 1
        )));
    }
    words[1..=n]
        .iter()
        .map(|w| {
            w.parse().map_err(|_| {
                MeshFormatError::BadNumber(format!("cannot read the vertex index `{w}`"))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUAD: &str = "# a unit square\nCOFF\n4 1 4\n\n0 0 0 255 0 0 255\n1 0 0 255 0 0 255\n\
        1 1 0 255 0 0 255 # corner\n0 1 0 255 0 0 255\n4 0 1 2 3 0.5 0.5 0.5\n";

    #[test]
    fn reads_variants_comments_and_polygons() {
        assert!(is_off(QUAD) && is_off("OFF 3 1 0") && is_off("STCNOFF"));
        assert!(!is_off("OFFSET 3") && !is_off("v 0 0 0"));
        let (positions, triangles) = parse(QUAD).unwrap();
        assert_eq!(positions[2], Vector3::new(1.0, 1.0, 0.0));
        assert_eq!(triangles, vec![[0, 1, 2], [0, 2, 3]]);
        let same_line = "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        assert_eq!(parse(same_line).unwrap().1, vec![[0, 1, 2]]);
    }

    #[test]
    fn damage_names_the_line() {
        let cut = |text: &str| parse(text).unwrap_err().to_string();
        let cut_at = |at: &str| cut(&QUAD[..QUAD.find(at).unwrap()]);
        assert_eq!(
            cut_at("0 1 0 255"),
            "OFF: the file ends after 3 of its 4 vertices"
        );
        assert_eq!(
            cut_at("4 0 1 2 3"),
            "OFF: the file ends after 0 of its 1 faces"
        );
        for (from, to, message) in [
            (
                "4 0 1 2 3",
                "4 0 1 2 7",
                "OFF line 9: face 0 refers to vertex 7, but the file has 4 vertices (numbered from 0)",
            ),
            ("1 1 0 255", "1 x 0 255", "OFF line 7: cannot read vertex coordinate `x`"),
            ("4 1 4", "4 one 4", "OFF line 3: cannot read the count `one`"),
        ] {
            assert_eq!(parse(&QUAD.replace(from, to)).unwrap_err().to_string(), message);
        }
        let huge = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n18446744073709551615 0 1 2\n";
        assert!(parse(huge)
            .unwrap_err()
            .to_string()
            .contains("declares 18446744073709551615 corners"));
        assert_eq!(
            cut("OFF\n99999999999 1 0\n"),
            "OFF: the file ends after 0 of its 99999999999 vertices"
        );
        assert!(cut("OFF BINARY\n").contains("binary OFF"));
        assert!(cut("4OFF\n1 0 0\n").contains("only 3D OFF"));
    }
}
