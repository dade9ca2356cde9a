//! The design's data as the page reads it: one JSON object whose arrays are base64 strings of
//! little-endian float32 (coordinates in mm, angles in radians) or uint32 (indices, counts),
//! about a third of the size of JSON numbers and decoded by the browser without parsing.

use super::DesignView;
use crate::formats::base64::base64;
use crate::formats::Report;
use crate::Result;
use nalgebra::Vector3;
use serde::Serialize;

#[derive(Serialize)]
struct PageData<'a> {
    name: &'a str,
    report: &'a Report,
    /// uint32 × 3 per face, shared by every shape and the plate.
    faces: String,
    shapes: Shapes,
    plate: Plate,
    layers: Vec<Layer>,
}

/// float32 × 3 per vertex each.
#[derive(Serialize)]
struct Shapes {
    target: String,
    simulated: String,
    simulated_initial: String,
    simulated_as_printed: Option<String>,
}

#[derive(Serialize)]
struct Plate {
    /// float32 × 2 per vertex.
    vertices: String,
    /// float32 per face.
    theta1: String,
    /// float32 per vertex.
    theta2: String,
    /// The boundary loops, outline first: float32 × 2 per point each.
    outline: Vec<String>,
}

#[derive(Serialize)]
struct Layer {
    index: u32,
    z: f64,
    /// float32 × 2 per point, the paths one after the other in print order.
    points: String,
    /// uint32 per path: its number of points.
    counts: String,
}

/// The JSON text of the page's data.
pub(super) fn page_data(view: &DesignView) -> Result<String> {
    let plate = view.plate;
    let outline = crate::toolpaths::plate_outlines(plate)?;
    let data = PageData {
        name: view.name,
        report: view.report,
        faces: base64_u32(view.target.faces.iter().flatten().map(|&i| i as u32)),
        shapes: Shapes {
            target: points3(&view.target.positions),
            simulated: points3(view.simulated),
            simulated_initial: points3(view.simulated_initial),
            simulated_as_printed: view.simulated_as_printed.map(points3),
        },
        plate: Plate {
            vertices: base64_f32(plate.vertices.iter().flatten().copied()),
            theta1: base64_f32(plate.theta1.iter().copied()),
            theta2: base64_f32(plate.theta2.iter().copied()),
            outline: outline
                .iter()
                .map(|l| base64_f32(l.iter().flatten().copied()))
                .collect(),
        },
        layers: view
            .paths
            .layers
            .iter()
            .map(|layer| Layer {
                index: layer.index,
                z: layer.z,
                points: base64_f32(layer.paths.iter().flatten().flatten().copied()),
                counts: base64_u32(layer.paths.iter().map(|p| p.len() as u32)),
            })
            .collect(),
    };
    Ok(serde_json::to_string(&data).expect("the page data serializes"))
}

fn points3(points: &[Vector3<f64>]) -> String {
    base64_f32(points.iter().flat_map(|p| [p.x, p.y, p.z]))
}

fn base64_f32(values: impl Iterator<Item = f64>) -> String {
    let bytes: Vec<u8> = values.flat_map(|v| (v as f32).to_le_bytes()).collect();
    base64(&bytes)
}

fn base64_u32(values: impl Iterator<Item = u32>) -> String {
    let bytes: Vec<u8> = values.flat_map(u32::to_le_bytes).collect();
    base64(&bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_are_little_endian_f32() {
        // 1.0f32 is 00 00 80 3f little-endian.
        assert_eq!(base64_f32([1.0].into_iter()), "AACAPw==");
    }
}
