//! 3MF (3D Manufacturing Format): a zip archive whose model part (named by the package
//! relationships `_rels/.rels`, usually `3D/3dmodel.model`) is XML.
//!
//! The mesh read is that of the first object of the build (`<build><item objectid>`), or,
//! without build items, of the first object that has a mesh. An object made of components
//! is followed to its first component, in the same part or, with the production
//! extension's `path` attribute, in another part of the archive. Transforms of build items
//! and components are ignored: the design scales and places the shape itself. Coordinates
//! are converted to mm from the `unit` of the part's `<model>` (millimeter by default,
//! micron, centimeter, inch, foot, meter).

use std::io::{Cursor, Read};

use nalgebra::Vector3;
use roxmltree::{Document, Node};
use zip::ZipArchive;

use super::{number, push_polygon, Indexed, MeshFormatError};

/// The model part when the relationships do not name one.
const DEFAULT_MODEL: &str = "3D/3dmodel.model";
/// The relationship type of the 3MF model part.
const MODEL_RELATIONSHIP: &str = "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel";
/// How many components deep an object may be followed.
const MAX_DEPTH: usize = 16;

type Archive<'a> = ZipArchive<Cursor<&'a [u8]>>;

/// Reads the vertex positions (mm) and triangles of the first object of a 3MF file.
pub(super) fn parse(bytes: &[u8]) -> Result<Indexed, MeshFormatError> {
    let mut archive = ZipArchive::new(Cursor::new(bytes)).map_err(|e| {
        MeshFormatError::Archive(format!(
            "3MF: the zip archive is truncated or damaged ({e})"
        ))
    })?;
    let start = model_part(&mut archive)?;
    mesh_in_part(&mut archive, &start, None, 0).map_err(|e| e.context("3MF"))
}

/// The name of the model part, from the package relationships.
fn model_part(archive: &mut Archive) -> Result<String, MeshFormatError> {
    if archive.index_for_name("_rels/.rels").is_none() {
        return Ok(DEFAULT_MODEL.into());
    }
    let text = read_part(archive, "_rels/.rels").map_err(|e| e.context("3MF"))?;
    let doc = xml(&text, "_rels/.rels").map_err(|e| e.context("3MF"))?;
    let target = doc
        .descendants()
        .find(|n| n.has_tag_name("Relationship") && n.attribute("Type") == Some(MODEL_RELATIONSHIP))
        .and_then(|n| n.attribute("Target"));
    Ok(target.map_or(DEFAULT_MODEL.into(), |t| {
        t.trim_start_matches('/').to_string()
    }))
}

/// The text of the archive's part `name`.
fn read_part(archive: &mut Archive, name: &str) -> Result<String, MeshFormatError> {
    let mut file = archive
        .by_name(name)
        .map_err(|_| MeshFormatError::Archive(format!("the archive has no model part `{name}`")))?;
    let mut text = String::new();
    file.read_to_string(&mut text).map_err(|e| {
        MeshFormatError::Archive(format!("cannot read `{name}` from the archive ({e})"))
    })?;
    Ok(text)
}

/// `text` as an XML document; the message names the part.
fn xml<'a>(text: &'a str, part: &str) -> Result<Document<'a>, MeshFormatError> {
    Document::parse(text)
        .map_err(|e| MeshFormatError::Archive(format!("`{part}` is not well-formed XML ({e})")))
}

/// The mesh of object `id` (or the first object of the build) of the model part `part`.
fn mesh_in_part(
    archive: &mut Archive,
    part: &str,
    id: Option<String>,
    depth: usize,
) -> Result<Indexed, MeshFormatError> {
    let text = read_part(archive, part)?;
    let doc = xml(&text, part)?;
    let model = doc.root_element();
    if model.tag_name().name() != "model" {
        return Err(MeshFormatError::Malformed(format!(
            "`{part}` is not a 3MF model (its root is `{}`)",
            model.tag_name().name()
        )));
    }
    let scale = unit_scale(model)?;
    let mut id = id.or_else(|| {
        let item = model.descendants().find(|n| n.tag_name().name() == "item");
        item.and_then(|n| n.attribute("objectid"))
            .map(str::to_string)
    });
    for level in depth..MAX_DEPTH {
        let object = find_object(model, id.as_deref())?;
        if let Some(mesh) = child(object, "mesh") {
            return read_mesh(mesh, scale);
        }
        let component = child(object, "components")
            .and_then(|c| child(c, "component"))
            .ok_or_else(|| {
                MeshFormatError::Malformed(format!(
                    "object {} has neither a mesh nor components",
                    object.attribute("id").unwrap_or("?")
                ))
            })?;
        let target = component
            .attribute("objectid")
            .ok_or_else(|| MeshFormatError::Malformed("a component has no `objectid`".into()))?
            .to_string();
        // The production extension's `p:path` names the part that holds the object.
        let path = component.attributes().find(|a| a.name() == "path");
        match path.map(|a| a.value().trim_start_matches('/')) {
            Some(other) if other != part => {
                return mesh_in_part(archive, other, Some(target), level + 1)
            }
            _ => id = Some(target),
        }
    }
    Err(MeshFormatError::Unsupported(format!(
        "objects nest more than {MAX_DEPTH} components deep"
    )))
}

/// The object with `id`, or without one the first object that has a mesh.
fn find_object<'a, 'i>(
    model: Node<'a, 'i>,
    id: Option<&str>,
) -> Result<Node<'a, 'i>, MeshFormatError> {
    let mut objects = child(model, "resources")
        .into_iter()
        .flat_map(|r| r.children())
        .filter(|n| n.tag_name().name() == "object");
    match id {
        Some(id) => objects
            .find(|n| n.attribute("id") == Some(id))
            .ok_or_else(|| MeshFormatError::Malformed(format!("no object with id {id}"))),
        None => objects
            .find(|n| child(*n, "mesh").is_some())
            .ok_or_else(|| {
                MeshFormatError::Malformed("the model has no object with a mesh".to_string())
            }),
    }
}

/// The first child element of `node` named `name` (any namespace).
fn child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    node.children().find(|n| n.tag_name().name() == name)
}

/// Millimetres per unit of the `unit` attribute of `<model>`.
fn unit_scale(model: Node) -> Result<f64, MeshFormatError> {
    Ok(match model.attribute("unit").unwrap_or("millimeter") {
        "micron" => 1e-3,
        "millimeter" => 1.0,
        "centimeter" => 10.0,
        "inch" => 25.4,
        "foot" => 304.8,
        "meter" => 1000.0,
        other => {
            return Err(MeshFormatError::Unsupported(format!(
                "unknown unit `{other}` (micron, millimeter, centimeter, inch, foot or meter)"
            )))
        }
    })
}

/// The vertices (scaled to mm) and triangles of a `<mesh>` element.
fn read_mesh(mesh: Node, scale: f64) -> Result<Indexed, MeshFormatError> {
    let elements = |list: &str, item: &'static str| {
        child(mesh, list)
            .into_iter()
            .flat_map(|l| l.children())
            .filter(move |n| n.tag_name().name() == item)
    };
    let mut positions = Vec::new();
    for (i, vertex) in elements("vertices", "vertex").enumerate() {
        let mut p = Vector3::zeros();
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let value = attribute(vertex, axis, || format!("vertex {i}"))?;
            let coordinate = number(value, &format!("coordinate {axis}"));
            p[k] = scale * coordinate.map_err(|e| e.context(format_args!("vertex {i}")))?;
        }
        positions.push(p);
    }
    let mut triangles = Vec::new();
    for (i, triangle) in elements("triangles", "triangle").enumerate() {
        let mut corners = [0i64; 3];
        for (k, name) in ["v1", "v2", "v3"].iter().enumerate() {
            let value = attribute(triangle, name, || format!("triangle {i}"))?;
            corners[k] = value.parse().map_err(|_| {
                MeshFormatError::BadNumber(format!(
                    "triangle {i}: cannot read vertex index {name} `{value}`"
                ))
            })?;
        }
        push_polygon(&mut triangles, i, &corners, positions.len())?;
    }
    Ok((positions, triangles))
}

/// The attribute `name` of `node`; `what` names the node in the message when it is missing.
fn attribute<'a>(
    node: Node<'a, '_>,
    name: &str,
    what: impl Fn() -> String,
) -> Result<&'a str, MeshFormatError> {
    node.attribute(name)
        .ok_or_else(|| MeshFormatError::Malformed(format!("{} has no attribute `{name}`", what())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// A zip of the given parts, deflated.
    fn archive(parts: &[(&str, &str)]) -> Vec<u8> {
        let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
        for (name, text) in parts {
            zip.start_file(*name, zip::write::SimpleFileOptions::default())
                .unwrap();
            zip.write_all(text.as_bytes()).unwrap();
        }
        zip.finish().unwrap().into_inner()
    }

    const MODEL: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<model unit="UNIT" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">
 <resources>
  <object id="3" type="model"><mesh>
   <vertices><vertex x="0" y="0" z="0"/><vertex x="1" y="0" z="0"/><vertex x="0" y="1" z="0.5"/></vertices>
   <triangles><triangle v1="0" v2="1" v3="2"/></triangles>
  </mesh></object>
  <object id="4" type="model"><components><component objectid="3"/></components></object>
 </resources>
 <build><item objectid="4"/></build>
</model>"#;

    #[test]
    fn reads_the_build_object_in_mm() {
        for (unit, scale) in [("millimeter", 1.0), ("inch", 25.4), ("meter", 1000.0)] {
            let bytes = archive(&[(DEFAULT_MODEL, &MODEL.replace("UNIT", unit))]);
            let (positions, triangles) = parse(&bytes).unwrap();
            assert_eq!(triangles, vec![[0, 1, 2]]);
            assert_eq!(positions[2], Vector3::new(0.0, scale, 0.5 * scale));
        }
    }

    #[test]
    fn follows_the_relationships_and_other_parts() {
        let rels = format!(
            r#"<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
 <Relationship Target="/3D/main.model" Id="rel0" Type="{MODEL_RELATIONSHIP}"/></Relationships>"#
        );
        let main = r#"<model xmlns:p="http://schemas.microsoft.com/3dmanufacturing/production/2015/06">
 <resources><object id="1"><components><component p:path="/3D/Objects/part.model" objectid="3"/></components></object></resources>
 <build><item objectid="1"/></build></model>"#;
        let part = MODEL.replace("UNIT", "centimeter");
        let bytes = archive(&[
            ("_rels/.rels", &rels),
            ("3D/main.model", main),
            ("3D/Objects/part.model", &part),
        ]);
        let (positions, _) = parse(&bytes).unwrap();
        assert_eq!(positions[1], Vector3::new(10.0, 0.0, 0.0));
    }

    #[test]
    fn damage_is_named() {
        let good = archive(&[(DEFAULT_MODEL, &MODEL.replace("UNIT", "millimeter"))]);
        let message = parse(&good[..good.len() / 2]).unwrap_err().to_string();
        assert!(
            message.starts_with("3MF: the zip archive is truncated or damaged"),
            "{message}"
        );
        let case = |model: String| {
            parse(&archive(&[(DEFAULT_MODEL, &model)]))
                .unwrap_err()
                .to_string()
        };
        let model = MODEL.replace("UNIT", "millimeter");
        assert_eq!(
            case(MODEL.replace("UNIT", "furlong")),
            "3MF: unknown unit `furlong` (micron, millimeter, centimeter, inch, foot or meter)"
        );
        assert_eq!(
            case(model.replace(r#"v3="2""#, r#"v3="3""#)),
            "3MF: face 0 refers to vertex 3, but the file has 3 vertices (numbered from 0)"
        );
        assert_eq!(
            case(model.replace(r#"y="1""#, r#"y="one""#)),
            "3MF: vertex 2: cannot read coordinate y `one`"
        );
        assert_eq!(
            case(model.replace(r#" z="0.5""#, "")),
            "3MF: vertex 2 has no attribute `z`"
        );
        assert!(case(model.replace("</model>", "")).contains("is not well-formed XML"));
        let other = archive(&[("3D/other.model", &model)]);
        assert_eq!(
            parse(&other).unwrap_err().to_string(),
            "3MF: the archive has no model part `3D/3dmodel.model`"
        );
    }
}
