//! PLY (Stanford polygon format), ASCII and binary of either byte order.
//!
//! The header declares elements in order, each a count and properties: scalars of the eight
//! PLY types (`char`/`int8` … `double`/`float64`) or lists (a count type and an item type).
//! Vertex positions are the `x`, `y`, `z` properties of the `vertex` element, of any type;
//! faces are the `vertex_indices` (or `vertex_index`) list of the `face` element, with any
//! count and index types. Every other element and property is read past and ignored. A file
//! without a `face` element holds no faces (a point cloud).

use nalgebra::Vector3;

use super::{push_polygon, Indexed, MeshFormatError};

/// A scalar type of a PLY property.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    /// The type of a header name (both the old and the sized spellings).
    fn from_name(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    /// Size in a binary file (bytes).
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

/// A property of an element: a scalar, or a list with its count type.
#[derive(Debug, Clone, PartialEq)]
struct Property {
    name: String,
    /// The list's count type, `None` for a scalar.
    count: Option<Scalar>,
    /// The scalar's or the list items' type.
    item: Scalar,
}

/// An element of the header: its name, number of instances and properties.
#[derive(Debug, Clone, PartialEq)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// How the body is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Binary { big_endian: bool },
}

/// The parsed header and where the body starts.
#[derive(Debug)]
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body_start: usize,
}

/// Whether `bytes` starts with the line `ply`.
pub(super) fn is_ply(bytes: &[u8]) -> bool {
    bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")
}

/// Reads the vertex positions and the triangles of a PLY file.
pub(super) fn parse(bytes: &[u8]) -> Result<Indexed, MeshFormatError> {
    let header = parse_header(bytes).map_err(|e| e.context("PLY header"))?;
    let body = &bytes[header.body_start..];
    let result = match header.encoding {
        Encoding::Ascii => {
            let text = String::from_utf8_lossy(body);
            read_body(
                &header.elements,
                &mut AsciiValues(text.split_ascii_whitespace()),
            )
        }
        Encoding::Binary { big_endian } => read_body(
            &header.elements,
            &mut BinaryValues {
                bytes: body,
                big_endian,
            },
        ),
    };
    result.map_err(|e| e.context("PLY"))
}

/// Parses the header lines up to `end_header`; errors name the line.
fn parse_header(bytes: &[u8]) -> Result<Header, MeshFormatError> {
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut start = 0;
    for line_no in 1.. {
        let Some(length) = bytes[start..].iter().position(|&b| b == b'\n') else {
            return Err(MeshFormatError::Truncated(
                "the file ends before `end_header`".into(),
            ));
        };
        let line = String::from_utf8_lossy(&bytes[start..start + length]);
        start += length + 1;
        let words: Vec<&str> = line.split_whitespace().collect();
        let at = |e: MeshFormatError| e.context(format_args!("line {line_no}"));
        match words.as_slice() {
            ["ply"] if line_no == 1 => {}
            ["format", format, _version] => encoding = Some(encoding_of(format).map_err(at)?),
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| {
                    at(MeshFormatError::BadNumber(format!(
                        "cannot read the count `{count}` of element `{name}`"
                    )))
                })?,
                properties: Vec::new(),
            }),
            ["property", ..] => {
                let property = property_of(&words[1..]).map_err(at)?;
                let element = elements.last_mut().ok_or_else(|| {
                    at(MeshFormatError::Malformed(
                        "a property before any element".into(),
                    ))
                })?;
                element.properties.push(property);
            }
            ["end_header"] => {
                let encoding = encoding
                    .ok_or_else(|| MeshFormatError::Malformed("no `format` line".into()))?;
                return Ok(Header {
                    encoding,
                    elements,
                    body_start: start,
                });
            }
            _ => {
                return Err(at(MeshFormatError::Malformed(format!(
                    "cannot read `{}`",
                    line.trim()
                ))))
            }
        }
    }
    unreachable!("the header loop returns")
}

/// The encoding of a `format` line's name.
fn encoding_of(name: &str) -> Result<Encoding, MeshFormatError> {
    match name {
        "ascii" => Ok(Encoding::Ascii),
        "binary_little_endian" => Ok(Encoding::Binary { big_endian: false }),
        "binary_big_endian" => Ok(Encoding::Binary { big_endian: true }),
        other => Err(MeshFormatError::Unsupported(format!(
            "unknown format `{other}`"
        ))),
    }
}

/// A property from the words after `property`: `TYPE NAME` or `list COUNT ITEM NAME`.
fn property_of(words: &[&str]) -> Result<Property, MeshFormatError> {
    let scalar = |name: &str| {
        Scalar::from_name(name)
            .ok_or_else(|| MeshFormatError::Unsupported(format!("unknown property type `{name}`")))
    };
    match words {
        ["list", count, item, name] => Ok(Property {
            name: name.to_string(),
            count: Some(scalar(count)?),
            item: scalar(item)?,
        }),
        [item, name] if *item != "list" => Ok(Property {
            name: name.to_string(),
            count: None,
            item: scalar(item)?,
        }),
        _ => Err(MeshFormatError::Malformed(format!(
            "cannot read `property {}`",
            words.join(" ")
        ))),
    }
}

/// Why a value could not be read.
enum Fault {
    /// The body ended.
    End,
    /// A word of an ASCII body is no number.
    Unreadable(String),
}

/// The values of a body, one after the other.
trait Values {
    /// The next value, stored as `ty`.
    fn next(&mut self, ty: Scalar) -> Result<f64, Fault>;
}

/// The values of an ASCII body: its words.
struct AsciiValues<'a>(std::str::SplitAsciiWhitespace<'a>);

impl Values for AsciiValues<'_> {
    fn next(&mut self, _ty: Scalar) -> Result<f64, Fault> {
        let word = self.0.next().ok_or(Fault::End)?;
        word.parse()
            .map_err(|_| Fault::Unreadable(word.to_string()))
    }
}

/// The values of a binary body.
struct BinaryValues<'a> {
    bytes: &'a [u8],
    big_endian: bool,
}

impl Values for BinaryValues<'_> {
    fn next(&mut self, ty: Scalar) -> Result<f64, Fault> {
        let n = ty.size();
        if self.bytes.len() < n {
            return Err(Fault::End);
        }
        let (value, rest) = self.bytes.split_at(n);
        self.bytes = rest;
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(value);
        if self.big_endian {
            b[..n].reverse();
        }
        // Little-endian from here on.
        Ok(match ty {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}

/// Reads every element of the body in header order, keeping vertex positions and faces.
fn read_body(elements: &[Element], values: &mut dyn Values) -> Result<Indexed, MeshFormatError> {
    let vertex = elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or_else(|| MeshFormatError::Malformed("no `vertex` element".into()))?;
    let mut position = [0; 3];
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        position[k] = vertex
            .properties
            .iter()
            .position(|p| p.name == *axis && p.count.is_none())
            .ok_or_else(|| {
                MeshFormatError::Malformed(format!(
                    "the `vertex` element has no scalar property `{axis}`"
                ))
            })?;
    }
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut scalars = Vec::new();
    let mut list = Vec::new();
    let mut corners = Vec::new();
    for element in elements {
        let kept_list = match element.name.as_str() {
            "face" => Some(face_list(element)?),
            _ => None,
        };
        // An element without properties takes no bytes, whatever its count says.
        let count = if element.properties.is_empty() {
            0
        } else {
            element.count
        };
        for i in 0..count {
            read_instance(element, values, kept_list, &mut scalars, &mut list).map_err(
                |fault| match fault {
                    Fault::End => MeshFormatError::Truncated(format!(
                        "the file ends after {i} of its {} `{}` elements",
                        element.count, element.name
                    )),
                    Fault::Unreadable(word) => MeshFormatError::BadNumber(format!(
                        "{} {i}: cannot read the number `{word}`",
                        element.name
                    )),
                },
            )?;
            match element.name.as_str() {
                "vertex" => positions.push(Vector3::from(position.map(|k| scalars[k]))),
                "face" => {
                    corners.clear();
                    for &c in &list {
                        corners.push(integer(c).ok_or_else(|| {
                            MeshFormatError::BadNumber(format!(
                                "face {i}: the vertex index {c} is not a whole number"
                            ))
                        })?);
                    }
                    push_polygon(&mut triangles, i, &corners, vertex.count)?;
                }
                _ => {}
            }
        }
    }
    Ok((positions, triangles))
}

/// The index of the face list property of the `face` element.
fn face_list(face: &Element) -> Result<usize, MeshFormatError> {
    face.properties
        .iter()
        .position(|p| p.count.is_some() && (p.name == "vertex_indices" || p.name == "vertex_index"))
        .ok_or_else(|| {
            MeshFormatError::Malformed(
                "the `face` element has no list `vertex_indices` (or `vertex_index`)".into(),
            )
        })
}

/// Reads one instance of `element`: its scalar values into `scalars` (one a property, 0 for
/// lists) and the items of the list property `kept_list`, if any, into `list`.
fn read_instance(
    element: &Element,
    values: &mut dyn Values,
    kept_list: Option<usize>,
    scalars: &mut Vec<f64>,
    list: &mut Vec<f64>,
) -> Result<(), Fault> {
    scalars.clear();
    list.clear();
    for (k, property) in element.properties.iter().enumerate() {
        let Some(count_type) = property.count else {
            scalars.push(values.next(property.item)?);
            continue;
        };
        scalars.push(0.0);
        let count = values.next(count_type)?;
        let Some(count) = integer(count).and_then(|c| usize::try_from(c).ok()) else {
            return Err(Fault::Unreadable(format!("{count} (as a list length)")));
        };
        for _ in 0..count {
            let item = values.next(property.item)?;
            if kept_list == Some(k) {
                list.push(item);
            }
        }
    }
    Ok(())
}

/// `value` as an integer, if it is a whole number in the range of i64.
fn integer(value: f64) -> Option<i64> {
    (value.fract() == 0.0 && value.abs() < 9.2e18).then_some(value as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "ply\nformat FORMAT 1.0\ncomment made by hand\n\
        element vertex 4\nproperty float x\nproperty double y\nproperty int z\nproperty uchar red\n\
        element face 1\nproperty list uchar uint vertex_indices\nproperty int flags\n\
        element edge 1\nproperty list int short vertex_index\nend_header\n";

    /// The header with `format`, then `body`.
    fn file(format: &str, body: &[u8]) -> Vec<u8> {
        let mut bytes = HEADER.replace("FORMAT", format).into_bytes();
        bytes.extend_from_slice(body);
        bytes
    }

    /// A quad, as in [`HEADER`], in binary of the given byte order.
    fn binary_quad(big: bool) -> Vec<u8> {
        let mut body = Vec::new();
        let mut put = |le: &[u8]| {
            let mut b = le.to_vec();
            if big {
                b.reverse();
            }
            body.extend_from_slice(&b);
        };
        for (x, y, z) in [(0f32, 0f64, 0i32), (1., 0., 0), (1., 1., 0), (0., 1., 2)] {
            put(&x.to_le_bytes());
            put(&y.to_le_bytes());
            put(&z.to_le_bytes());
            put(&[200]);
        }
        put(&[4]);
        for v in [3u32, 0, 1, 2] {
            put(&v.to_le_bytes());
        }
        put(&7i32.to_le_bytes());
        put(&2i32.to_le_bytes());
        put(&0i16.to_le_bytes());
        put(&1i16.to_le_bytes());
        let format = if big {
            "binary_big_endian"
        } else {
            "binary_little_endian"
        };
        file(format, &body)
    }

    #[test]
    fn ascii_and_both_binaries_read_the_same() {
        let ascii = file(
            "ascii",
            b"0 0 0 200\n1 0 0 200\n1 1 0 200\n0 1 2 200\n4 3 0 1 2 7\n2 0 1\n",
        );
        let expected = parse(&ascii).unwrap();
        assert_eq!(expected.1, vec![[3, 0, 1], [3, 1, 2]]);
        assert_eq!(expected.0[3], Vector3::new(0.0, 1.0, 2.0));
        for big in [false, true] {
            assert_eq!(
                parse(&binary_quad(big)).unwrap(),
                expected,
                "big endian {big}"
            );
        }
    }

    #[test]
    fn damage_is_named() {
        let mut cut = binary_quad(true);
        cut.truncate(cut.len() - 13);
        assert_eq!(
            parse(&cut).unwrap_err().to_string(),
            "PLY: the file ends after 0 of its 1 `face` elements"
        );
        let ascii = file(
            "ascii",
            b"0 0 0 200\n1 0 0 200\n1 1 0 200\n0 1 2 200\n3 0 1 9 7\n",
        );
        assert_eq!(
            parse(&ascii).unwrap_err().to_string(),
            "PLY: face 0 refers to vertex 9, but the file has 4 vertices (numbered from 0)"
        );
        let ascii = file("ascii", b"0 0 0 200\n1 zero 0 200\n");
        assert_eq!(
            parse(&ascii).unwrap_err().to_string(),
            "PLY: vertex 1: cannot read the number `zero`"
        );
        let bad = HEADER.replace("property int z", "property integer z");
        assert_eq!(
            parse(bad.replace("FORMAT", "ascii").as_bytes())
                .unwrap_err()
                .to_string(),
            "PLY header: line 7: unknown property type `integer`"
        );
        let no_z = HEADER.replace("property int z\n", "");
        assert_eq!(
            parse(no_z.replace("FORMAT", "ascii").as_bytes())
                .unwrap_err()
                .to_string(),
            "PLY: the `vertex` element has no scalar property `z`"
        );
        // Counts from the header reserve nothing and loop over nothing they cannot read.
        let huge = b"ply\nformat ascii 1.0\nelement vertex 99999999999999\nproperty float x\n\
            property float y\nproperty float z\nelement nothing 99999999999999\nend_header\n0 0 0\n";
        assert_eq!(
            parse(huge).unwrap_err().to_string(),
            "PLY: the file ends after 1 of its 99999999999999 `vertex` elements"
        );
        let empty = String::from_utf8_lossy(huge).replace("vertex 99999999999999", "vertex 1");
        assert_eq!(
            parse(empty.as_bytes()).unwrap(),
            (vec![Vector3::zeros()], vec![])
        );
        assert_eq!(
            parse(b"ply\nformat ascii 1.0\nelement vertex 3\n")
                .unwrap_err()
                .to_string(),
            "PLY header: the file ends before `end_header`"
        );
    }
}
