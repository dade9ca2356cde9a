//! `report.html`: one self-contained page that shows a design before it is printed — the
//! target and predicted shapes in 3D, the flat plate's θ1 and θ2 fields, every layer's
//! paths, the numbers of `report.json` and the command line that reproduces them.
//!
//! The page needs no network: its script and style (the files beside this one) and the
//! design's data (base64 little-endian float32/uint32 arrays, laid out in `data.rs`) are
//! inlined, and a strict Content-Security-Policy refuses any request. The page is a pure function of its
//! [`DesignView`], so rebuilding it from a design directory ([`DesignFiles`]) gives the same
//! bytes. When drawn it sets `window.reportReady` and the `data-ready` attribute of `<html>`
//! to the view shown; errors it meets (script errors, `console.error`, refused requests) are
//! listed in the page and counted in `data-errors`. The fragment selects the view:
//! `#view=shape`, `#view=plate`, `#view=layer&layer=N`, `#view=numbers`.

mod data;
mod files;

pub use files::DesignFiles;

use crate::formats::{PathsFile, PlateFile, Report};
use crate::mesh::TriMesh;
use crate::Result;
use nalgebra::Vector3;
use std::path::Path;

/// Name of the page in a design directory.
pub const REPORT_FILE: &str = "report.html";

/// Everything the page shows, borrowed from a design in memory or read from its files.
#[derive(Debug, Clone, Copy)]
pub struct DesignView<'a> {
    /// Title of the page (the design's name).
    pub name: &'a str,
    /// Target at the design's scale; its faces are those of every shape and of the plate.
    pub target: &'a TriMesh,
    /// Predicted shape with the optimized θ2.
    pub simulated: &'a [Vector3<f64>],
    /// Predicted shape with θ2 = 0.
    pub simulated_initial: &'a [Vector3<f64>],
    /// Predicted shape of the plate as printed along its paths, when known.
    pub simulated_as_printed: Option<&'a [Vector3<f64>]>,
    /// The flat plate with θ1 and θ2.
    pub plate: &'a PlateFile,
    /// Every layer's paths in print order.
    pub paths: &'a PathsFile,
    /// The design's report.
    pub report: &'a Report,
}

const PAGE: &str = include_str!("page.html");
const STYLE: &str = include_str!("style.css");
/// Runs first, so that it catches the errors of the scripts after it.
const GUARD: &str = include_str!("guard.js");
/// In dependency order: helpers, then one file per view, then the start-up.
const SCRIPTS: [&str; 6] = [
    include_str!("common.js"),
    include_str!("shape.js"),
    include_str!("plate.js"),
    include_str!("layers.js"),
    include_str!("numbers.js"),
    include_str!("main.js"),
];

/// The page of `view`. Fails only when the plate's boundary cannot be traced.
pub fn render(view: &DesignView) -> Result<String> {
    let json = data::page_data(view)?;
    // Inside <script>, only "</" can end the element early; "<\/" is the same JSON string.
    let json = json.replace("</", "<\\/");
    let script = SCRIPTS.concat();
    let title = escape_html(view.name);
    Ok(fill(
        PAGE,
        &[
            ("title", &title),
            ("style", STYLE),
            ("guard", GUARD),
            ("script", &script),
            ("data", &json),
        ],
    ))
}

/// `template` with each `{{key}}` replaced by its value, in one pass: a value is never
/// searched for markers itself.
fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out =
        String::with_capacity(template.len() + values.iter().map(|v| v.1.len()).sum::<usize>());
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let known = after.find("}}").and_then(|end| {
            let key = &after[..end];
            values.iter().find(|v| v.0 == key).map(|v| (v.1, end))
        });
        match known {
            Some((value, end)) => {
                out.push_str(value);
                rest = &after[end + 2..];
            }
            None => {
                out.push_str("{{");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// Writes the page of `view` to `path` atomically.
pub fn write(path: &Path, view: &DesignView) -> Result<()> {
    let page = render(view)?;
    crate::formats::write_atomic(path, |w| w.write_all(page.as_bytes()))
}

fn escape_html(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::PathLayer;

    #[test]
    fn the_page_inlines_everything_and_refers_to_nothing_outside() {
        let square = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]];
        let faces = vec![[0, 1, 2], [0, 2, 3]];
        let plate = PlateFile::new(
            square.to_vec(),
            faces.clone(),
            vec![0.0; 2],
            vec![0.1; 4],
            None,
        );
        let positions: Vec<Vector3<f64>> = square
            .iter()
            .map(|p| Vector3::new(p[0], p[1], 0.0))
            .collect();
        let target = TriMesh::new(positions.clone(), faces);
        let paths = PathsFile {
            layers: vec![PathLayer {
                index: 1,
                z: 0.08,
                paths: vec![vec![[1.0, 1.0], [9.0, 1.0]], vec![[9.0, 2.0], [1.0, 2.0]]],
            }],
        };
        let report = Report::default();
        let view = DesignView {
            name: "a </script> & b",
            target: &target,
            simulated: &positions,
            simulated_initial: &positions,
            simulated_as_printed: None,
            plate: &plate,
            paths: &paths,
            report: &report,
        };
        let page = render(&view).unwrap();
        assert!(page.starts_with("<!DOCTYPE html>") && page.contains("default-src 'none'"));
        assert!(!page.contains("{{") && page.contains("a &lt;/script&gt; &amp; b"));
        // Nothing to fetch: no external script, style, font or image.
        for reference in ["src=", "http://", "https://", "@import", "url("] {
            assert!(!page.contains(reference), "{reference}");
        }
        // The data is one JSON object, its name escaped out of the <script> element.
        let start = page.find("application/json\">").unwrap() + "application/json\">".len();
        let json = &page[start..start + page[start..].find("</script>").unwrap()];
        let data: serde_json::Value = serde_json::from_str(json).unwrap();
        assert_eq!(data["name"], "a </script> & b");
        assert_eq!(data["layers"][0]["counts"], "AgAAAAIAAAA=");
    }

    #[test]
    fn fill_replaces_known_markers_once_and_keeps_others() {
        let page = fill("<{{a}}|{{b}}|{{c}}>", &[("a", "{{b}}"), ("b", "x")]);
        assert_eq!(page, "<{{b}}|x|{{c}}>");
        assert_eq!(
            escape_html("a<b & \"c\">"),
            "a&lt;b &amp; &quot;c&quot;&gt;"
        );
    }
}
