//! G-code for real printers (METHOD.md §8; CONTRACT.md `toolpaths`, `design`).
//!
//! Turns ordered layers (`paths.json`, plate coordinates) into a G-code file driven only by
//! the printer and material profiles: [`plan`] checks and lays the plate (and its copies) out
//! on the bed with a skirt, [`body`] writes the layers for the firmware flavor (`flavor`)
//! with the comments viewers read and the time estimate of [`estimate`], and this module
//! wraps the body in a header and the profile's start and end templates ([`template`]).
//! [`write_gcode`] builds the text; [`write_gcode_file`] also writes it atomically;
//! [`run_stage`] is the stage as `toolpaths` and `design` run it (file + report). Slicer
//! post-processing uses [`plan::plan_print`] and [`body::write_body`] with its own settings.

mod binary;
pub(crate) mod body;
pub mod estimate;
mod flavor;
pub mod format;
pub(crate) mod geometry;
pub(crate) mod plan;
pub(crate) mod template;

pub use binary::to_binary;
pub use body::{
    write_body, BodyOutput, BodySettings, EMode, PlannedLayer, PrintPlan, RetractionSetup,
};
pub use plan::{plan_print, Placement};

use crate::formats::report::LayerReport;
use crate::formats::{PathsFile, PlateFile, Report};
use crate::profiles::{GcodeFormat, Material, Printer};
use crate::Result;
use format::num;
use std::path::Path;

/// Choices of a G-code run that are not in the profiles.
#[derive(Debug, Clone, PartialEq)]
pub struct GcodeOptions {
    /// Number of plates printed together (`--copies`), laid out in a grid.
    pub copies: u32,
    /// Columns of the grid of copies; `None` picks the grid that fits the bed best.
    pub columns: Option<u32>,
    /// Gap between the bounding boxes of neighbouring copies (mm).
    pub copy_gap_mm: f64,
    /// Bed position of the centre of the grid of copies (mm); `None` is the bed's centre.
    /// Slicer post-processing puts the plate where the user placed the placeholder.
    pub center_mm: Option<[f64; 2]>,
    /// Skirt loops around the plate on the first layer (reference: 3).
    pub skirt_loops: u32,
    /// Distance of the innermost skirt loop from the plate (mm; reference: 3).
    pub skirt_distance_mm: f64,
    /// Model name for the header (e.g. the target's file stem).
    pub model_name: String,
    /// Printer profile as given (shipped name or path), for the header and errors.
    pub printer_profile: String,
    /// Material profile as given (shipped name or path), for the header and errors.
    pub material_profile: String,
    /// Version written in the header.
    pub tool_version: String,
    /// File format of [`write_gcode_file`]; `None` is the printer profile's `gcode_format`.
    pub format: Option<GcodeFormat>,
}

impl Default for GcodeOptions {
    fn default() -> Self {
        GcodeOptions {
            copies: 1,
            columns: None,
            copy_gap_mm: 5.0,
            center_mm: None,
            skirt_loops: 3,
            skirt_distance_mm: 3.0,
            model_name: "plate".to_string(),
            printer_profile: crate::profiles::DEFAULT_PRINTER.to_string(),
            material_profile: crate::profiles::DEFAULT_MATERIAL.to_string(),
            tool_version: env!("CARGO_PKG_VERSION").to_string(),
            format: None,
        }
    }
}

/// What the G-code stage measured, for `report.json` and the header.
#[derive(Debug, Clone, PartialEq)]
pub struct GcodeStats {
    /// Per-layer statistics; paths, lengths and retractions include the skirt and copies.
    pub layers: Vec<LayerReport>,
    /// Filament length (mm).
    pub filament_mm: f64,
    /// Filament mass (g).
    pub filament_g: f64,
    /// Estimated print time (s), heating and start/end G-code excluded.
    pub print_time_s: f64,
}

impl GcodeStats {
    /// Copies the layers, filament and time into a report.
    pub fn apply_to(&self, report: &mut Report) {
        report.layers = self.layers.clone();
        report.filament_mm = self.filament_mm;
        report.filament_g = self.filament_g;
        report.print_time_s = self.print_time_s;
    }
}

/// A written G-code program.
#[derive(Debug, Clone, PartialEq)]
pub struct GcodeOutput {
    /// The whole file.
    pub text: String,
    /// Its statistics.
    pub stats: GcodeStats,
    /// Where the copies went on the bed.
    pub placement: Placement,
}

/// Builds the G-code of `paths` (ordered layers in plate coordinates, mm) for `printer` and
/// `material`. `plate_outline` is any set of points whose convex hull is the plate (its
/// vertices, or its boundary); the skirt goes around it. Every refusal (plate or copies
/// not fitting, layer too high for the nozzle, temperature out of range, unknown template
/// placeholder) is an error before any text exists.
pub fn write_gcode(
    paths: &PathsFile,
    plate_outline: &[[f64; 2]],
    printer: &Printer,
    material: &Material,
    options: &GcodeOptions,
) -> Result<GcodeOutput> {
    let (plan, placement) = plan_print(paths, plate_outline, printer, material, options)?;
    let values = template::TemplateValues::new(
        printer,
        material,
        plan.layers[0].height_mm,
        &placement.print_area,
    );
    let label = &options.printer_profile;
    let start = template::fill(&printer.gcode.start, &values, label, "gcode.start")?;
    let end = template::fill(&printer.gcode.end, &values, label, "gcode.end")?;
    let heating = template::missing_heating(&printer.gcode.start, material);

    let settings = BodySettings::from_profiles(printer, material);
    let body = write_body(&plan, &settings)?;
    let filament_g = body.filament_mm
        * body::filament_area_mm2(printer.extruder.filament_diameter_mm)
        * material.print.density_g_cm3
        / 1000.0;
    let stats = GcodeStats {
        layers: body.layers.clone(),
        filament_mm: body.filament_mm,
        filament_g,
        print_time_s: body.print_time_s,
    };

    let mut text = header(printer, material, options, &plan, &placement, &stats);
    push_program(&mut text, &heating, &start, &body.text, &end);
    Ok(GcodeOutput {
        text,
        stats,
        placement,
    })
}

/// Appends the sections after the header, in the order every program of ours has them: the
/// heating and start G-code (one custom block), the body, the end G-code (another).
pub(crate) fn push_program(text: &mut String, heating: &str, start: &str, body: &str, end: &str) {
    text.push_str(";TYPE:Custom\n");
    text.push_str(heating);
    text.push_str(start);
    text.push_str(body);
    text.push_str(";TYPE:Custom\n");
    text.push_str(end);
}

/// [`write_gcode`], then writes the file atomically, as text or as binary G-code
/// ([`GcodeOptions::format`]): on any error nothing is created or changed at `out_path`.
/// This is the G-code stage of `toolpaths` and `design`.
pub fn write_gcode_file(
    out_path: &Path,
    paths: &PathsFile,
    plate_outline: &[[f64; 2]],
    printer: &Printer,
    material: &Material,
    options: &GcodeOptions,
) -> Result<GcodeOutput> {
    let output = write_gcode(paths, plate_outline, printer, material, options)?;
    let bytes = match options.format.unwrap_or(printer.gcode_format) {
        GcodeFormat::Text => output.text.as_bytes().to_vec(),
        GcodeFormat::Binary => binary::to_binary(&output, printer, material, options)?,
    };
    crate::formats::write_atomic(out_path, |w| w.write_all(&bytes))?;
    Ok(output)
}

/// The G-code stage of `toolpaths` and `design`: writes `out_path` (atomically) from the
/// ordered layers of `plate`, with the skirt around the plate's vertices, then records the
/// statistics and the stage's wall time (`timings_s.gcode`) in `report`.
pub fn run_stage(
    out_path: &Path,
    paths: &PathsFile,
    plate: &PlateFile,
    printer: &Printer,
    material: &Material,
    options: &GcodeOptions,
    report: &mut Report,
) -> Result<GcodeOutput> {
    let started = std::time::Instant::now();
    let output = write_gcode_file(out_path, paths, &plate.vertices, printer, material, options)?;
    output.stats.apply_to(report);
    report.timings_s.gcode = started.elapsed().as_secs_f64();
    Ok(output)
}

/// The comment block slicers write first: tool, model, profiles, layout, estimates, and the
/// keys printer hosts and viewers read (PrusaSlicer's `; estimated printing time`,
/// `; filament used`, Cura's `;FLAVOR:`, `;TIME:`, `;Filament used:`, `;LAYER_COUNT:`).
fn header(
    printer: &Printer,
    material: &Material,
    options: &GcodeOptions,
    plan: &PrintPlan,
    placement: &Placement,
    stats: &GcodeStats,
) -> String {
    let area = placement.print_area;
    let first = &plan.layers[0];
    let copies = options.copies;
    let relative = if printer.extruder.relative_e {
        "relative E (M83)"
    } else {
        "absolute E (M82)"
    };
    let filament_cm3 =
        stats.filament_mm * body::filament_area_mm2(printer.extruder.filament_diameter_mm) / 1000.0;
    let lines = [
        format!("; generated by shrink-morph {}", options.tool_version),
        format!("; model: {}", options.model_name),
        format!(
            "; printer profile: {} ({}), {}, {relative}",
            options.printer_profile,
            printer.name,
            flavor::display_name(printer.firmware)
        ),
        format!(
            "; material profile: {} ({})",
            options.material_profile, material.name
        ),
        format!(
            "; layers: {}, first layer {} mm, top at {} mm",
            plan.layers.len(),
            num(first.height_mm, 3),
            num(plan.layers[plan.layers.len() - 1].z_mm, 3)
        ),
        format!(
            "; temperatures: nozzle {} °C (first layer {} °C), bed {} °C",
            num(material.print.nozzle_temperature_c, 1),
            num(material.print.first_layer_nozzle_temperature_c, 1),
            num(material.print.bed_temperature_c, 1)
        ),
        format!(
            "; plate: {} x {} mm, {copies} {} in {} column(s) x {} row(s)",
            num(placement.plate_size_mm[0], 2),
            num(placement.plate_size_mm[1], 2),
            if copies == 1 { "copy" } else { "copies" },
            placement.columns,
            placement.rows
        ),
        format!(
            "; print area: X {}..{} Y {}..{} mm (skirt: {} loops, {} mm away)",
            num(area.min[0], 2),
            num(area.max[0], 2),
            num(area.min[1], 2),
            num(area.max[1], 2),
            options.skirt_loops,
            num(options.skirt_distance_mm, 2)
        ),
        format!(
            "; estimated printing time (normal mode) = {}",
            format::duration(stats.print_time_s)
        ),
        "; (the estimate leaves out heating and the start and end G-code)".to_string(),
        format!("; filament used [mm] = {}", num(stats.filament_mm, 2)),
        format!("; filament used [cm3] = {}", num(filament_cm3, 3)),
        format!("; filament used [g] = {}", num(stats.filament_g, 3)),
        format!(";FLAVOR:{}", flavor::cura_flavor(printer.firmware)),
        format!(";TIME:{}", num(stats.print_time_s.round(), 0)),
        format!(";Filament used: {}m", num(stats.filament_mm / 1000.0, 5)),
        format!(";Layer height: {}", num(material.print.layer_height_mm, 3)),
        format!(";LAYER_COUNT:{}", plan.layers.len()),
    ];
    let mut text = lines.join("\n");
    text.push('\n');
    text
}
