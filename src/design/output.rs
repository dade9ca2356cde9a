//! The files of a design (CONTRACT.md "Files"), written into one directory.

use super::Design;
use crate::formats::{ply, report::distances};
use crate::mesh::{self, TriMesh};
use crate::{Error, Result};
use std::path::Path;

/// Writes `plate.json`, `target.obj`, the simulated shapes (OBJ, and PLY coloured by distance
/// to the target on one scale) and `report.json` of `design` into `dir`, creating it; each
/// file is written atomically. Fails when a file cannot be written.
pub fn write_outputs(dir: &Path, design: &Design) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, &e))?;
    design.plate.write(&dir.join("plate.json"))?;
    mesh::write_obj(&dir.join("target.obj"), &design.target)?;
    let faces = &design.target.faces;
    let shape =
        |positions: &[nalgebra::Vector3<f64>]| TriMesh::new(positions.to_vec(), faces.clone());
    let initial = shape(&design.simulated_initial);
    let simulated = shape(&design.simulated);
    mesh::write_obj(&dir.join("simulated_initial.obj"), &initial)?;
    mesh::write_obj(&dir.join("simulated.obj"), &simulated)?;
    let (d, _) = distances(&design.target, &design.simulated);
    let (d0, _) = distances(&design.target, &design.simulated_initial);
    // One colour scale for both shapes, so the pictures compare.
    let top = d0.iter().chain(&d).copied().fold(0.0, f64::max);
    ply::write_colored_ply(
        &dir.join("simulated.ply"),
        &simulated,
        &d,
        (0.0, top),
        "shrink-morph simulated shape, colour = distance to target (mm)",
    )?;
    ply::write_colored_ply(
        &dir.join("simulated_initial.ply"),
        &initial,
        &d0,
        (0.0, top),
        "shrink-morph simulated shape with theta2 = 0, colour = distance to target (mm)",
    )?;
    if let Some(printed) = &design.simulated_as_printed {
        let printed_shape = shape(printed);
        mesh::write_obj(&dir.join("simulated_as_printed.obj"), &printed_shape)?;
        let (dp, _) = distances(&design.target, printed);
        ply::write_colored_ply(
            &dir.join("simulated_as_printed.ply"),
            &printed_shape,
            &dp,
            (0.0, top),
            "shrink-morph simulated shape as printed, colour = distance to target (mm)",
        )?;
    }
    crate::formats::write_json(&dir.join("report.json"), &design.report)
}
