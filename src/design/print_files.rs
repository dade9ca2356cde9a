//! The files a printer and a maker read: G-code (text, and binary beside it where asked for),
//! `paths.json` and the layer pictures (METHOD.md §7–8).

use crate::formats::{PathsFile, PlateFile, Report};
use crate::gcode::{self, GcodeOptions};
use crate::profiles::{GcodeFormat, Material, Printer};
use crate::Result;
use std::path::Path;

/// The profiles a print uses, with the names they were given by (the G-code header names them).
pub struct PrintProfiles<'a> {
    /// The printer.
    pub printer: &'a Printer,
    /// The material.
    pub material: &'a Material,
    /// Printer name or path as given.
    pub printer_name: &'a str,
    /// Material name or path as given.
    pub material_name: &'a str,
}

/// Where the print files go.
pub struct PrintFiles<'a> {
    /// G-code file.
    pub gcode: &'a Path,
    /// `paths.json`, if wanted.
    pub paths_json: Option<&'a Path>,
    /// Directory for `layers/layer-NN.svg`, if wanted.
    pub pictures_dir: Option<&'a Path>,
    /// Format of `gcode`; `None` is the printer profile's.
    pub format: Option<GcodeFormat>,
    /// Also the same program as binary G-code here, if wanted.
    pub binary_copy: Option<&'a Path>,
}

/// What is printed: the ordered paths on their plate.
pub struct PrintJob<'a> {
    /// Ordered paths per layer, in plate coordinates.
    pub paths: &'a PathsFile,
    /// The plate they were traced on.
    pub plate: &'a PlateFile,
    /// Copies of the plate on the bed (≥ 1).
    pub copies: u32,
    /// The model's name, for the G-code header and object labels.
    pub model_name: &'a str,
}

/// Writes the G-code of `job` with `profiles` and, when `files` asks, its binary copy,
/// `paths.json` and the layer pictures, filling `report` (filament, print time, layers). The
/// G-code's checks (bed, temperatures, heights) refuse before any file is written; each file
/// is written atomically.
pub fn write_print_files(
    job: &PrintJob,
    profiles: &PrintProfiles,
    files: &PrintFiles,
    report: &mut Report,
) -> Result<()> {
    let options = GcodeOptions {
        copies: job.copies,
        model_name: job.model_name.to_string(),
        printer_profile: profiles.printer_name.to_string(),
        material_profile: profiles.material_name.to_string(),
        format: files.format,
        ..GcodeOptions::default()
    };
    let output = gcode::run_stage(
        files.gcode,
        job.paths,
        job.plate,
        profiles.printer,
        profiles.material,
        &options,
        report,
    )?;
    if let Some(path) = files.binary_copy {
        let bytes = gcode::to_binary(&output, profiles.printer, profiles.material, &options)?;
        crate::formats::write_atomic(path, |w| w.write_all(&bytes))?;
    }
    if let Some(path) = files.paths_json {
        crate::formats::write_json(path, job.paths)?;
    }
    if let Some(dir) = files.pictures_dir {
        crate::toolpaths::write_layer_pictures(dir, job.plate, job.paths)?;
    }
    Ok(())
}
