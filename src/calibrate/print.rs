//! Test bars for calibration (METHOD.md "Calibration", paper §4; `calibrate print`): flat
//! rectangular bars with parallel paths along their long side, one set of print settings
//! (layer height, nozzle temperature) per bar, laid out on the bed and printed one bar after
//! the other, and the measurement sheet `calibrate fit` reads once the bars are measured.
//!
//! The paths come from the built-in `raster` trajectory plugin through the plugin host, on
//! a rectangle plate with a zero direction field (θ1 = θ2 = 0: every layer along the bar).
//! The plate is shortened by one line width so the beads, not their centre lines, span the
//! requested length. Each bar's layers are written by the G-code body writer; between bars
//! the nozzle rises above the tallest bar before it travels, waits for the next bar's
//! temperature (`M109`, heating or cooling) and primes.
//! Bar number k is also printed into the bar: k notches cut into its +X end (the paths of
//! two adjacent lines stop short there), when every bar's notches fit in its width.

use super::{fnum, toml_string};
use crate::gcode::format::{duration, num};
use crate::gcode::geometry::{convex_hull, offset_convex, BoundingBox};
use crate::gcode::plan::MIN_NOZZLE_TEMPERATURE_C;
use crate::gcode::{template, write_body, BodySettings, PlannedLayer, PrintPlan, RetractionSetup};
use crate::mesh::shapes::rectangle;
use crate::plugin_host::{PluginRegistry, TrajectoryRequest};
use crate::profiles::{BedOrigin, Firmware, Material, Printer};
use crate::{Error, Result};
use std::fmt::Write as _;

/// Depth of the notches that number a bar (mm), cut into its +X end.
pub const NOTCH_DEPTH_MM: f64 = 3.0;
/// Lines (paths) left out per notch; notches are one such gap apart.
const NOTCH_LINES: usize = 2;
/// Full lines kept between the bar's side edges and the first or last notch.
const NOTCH_EDGE_LINES: usize = 3;
/// Skirt loops around all bars on the first layer of bar 1, and the distance of the
/// innermost loop from the bars (mm), as for plates.
const SKIRT_LOOPS: u32 = 3;
const SKIRT_DISTANCE_MM: f64 = 3.0;
/// Clearance of the nozzle over the tallest bar on travels between bars (mm).
const SAFE_CLEARANCE_MM: f64 = 1.0;

/// What to print: the choices of `calibrate print` beyond the profiles.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationRequest {
    /// Number of bars (≥ 1).
    pub bars: u32,
    /// Layer height per bar (mm): one per bar, one for all, or none (the material's).
    pub layer_heights_mm: Vec<f64>,
    /// Nozzle temperature per bar (°C): one per bar, one for all, or none (the material's).
    /// The first layer of a bar keeps the material's first-layer offset.
    pub temperatures_c: Vec<f64>,
    /// Bar length along the paths (mm).
    pub length_mm: f64,
    /// Bar width across the paths (mm).
    pub width_mm: f64,
    /// Bar thickness (mm); `None`: the material's layers × layer height. Each bar prints
    /// round(thickness / layer height) layers.
    pub thickness_mm: Option<f64>,
    /// Gap between neighbouring bars on the bed (mm).
    pub gap_mm: f64,
    /// Number the bars with notches (when they fit).
    pub notches: bool,
    /// Printer profile as given (for the header).
    pub printer_profile: String,
    /// Material profile as given (for the header and the sheet's `base_material`).
    pub material_profile: String,
    /// Name of the G-code file, for the sheet's instructions.
    pub gcode_name: String,
}

/// One bar as printed.
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    /// 1-based number, the print order.
    pub number: u32,
    /// Layer height (mm).
    pub layer_height_mm: f64,
    /// Number of layers.
    pub layers: u32,
    /// Nozzle temperature after the first layer (°C).
    pub nozzle_temperature_c: f64,
    /// Nozzle temperature of the first layer (°C).
    pub first_layer_nozzle_temperature_c: f64,
    /// Footprint of the deposited material on the bed: path extents plus half a line
    /// width on every side (bed mm).
    pub footprint: BoundingBox,
    /// Notches cut into the +X end (0 when the bars are not notched).
    pub notches: u32,
}

impl Bar {
    /// Printed thickness (mm): layers × layer height.
    pub fn thickness_mm(&self) -> f64 {
        f64::from(self.layers) * self.layer_height_mm
    }

    /// Length (along X, the paths) and width of the footprint (mm).
    pub fn size_mm(&self) -> [f64; 2] {
        self.footprint.size()
    }

    /// The `; bar k: …` comment naming the bar's settings.
    pub fn label(&self) -> String {
        let first =
            if (self.first_layer_nozzle_temperature_c - self.nozzle_temperature_c).abs() > 1e-9 {
                format!(
                    " (first layer {} °C)",
                    num(self.first_layer_nozzle_temperature_c, 1)
                )
            } else {
                String::new()
            };
        let [w, d] = self.size_mm();
        format!(
            "bar {}: layer height {} mm, {} °C{first}, {} layers = {} mm, {} × {} mm at X {}..{} Y {}..{}, {} notch{}",
            self.number,
            num(self.layer_height_mm, 3),
            num(self.nozzle_temperature_c, 1),
            self.layers,
            num(self.thickness_mm(), 3),
            num(w, 2),
            num(d, 2),
            num(self.footprint.min[0], 2),
            num(self.footprint.max[0], 2),
            num(self.footprint.min[1], 2),
            num(self.footprint.max[1], 2),
            self.notches,
            if self.notches == 1 { "" } else { "es" }
        )
    }
}

/// The calibration print: G-code, measurement sheet and what they hold.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationPrint {
    /// The bars in print order.
    pub bars: Vec<Bar>,
    /// The whole G-code file.
    pub gcode: String,
    /// The measurement sheet: a `calibrate fit` input whose measured values are still
    /// commented out.
    pub sheet: String,
    /// Filament fed (mm), retractions excluded.
    pub filament_mm: f64,
    /// Estimated print time (s), heating and start/end G-code excluded.
    pub print_time_s: f64,
}

/// Settings of one bar before it is placed.
#[derive(Debug, Clone, Copy)]
struct BarSettings {
    layer_height_mm: f64,
    layers: u32,
    nozzle_c: f64,
    first_layer_c: f64,
}

/// One value per bar from a list that has one per bar, one for all, or none (`default`).
fn per_bar(values: &[f64], bars: u32, default: f64, option: &str) -> Result<Vec<f64>> {
    let n = bars as usize;
    match values.len() {
        0 => Ok(vec![default; n]),
        1 => Ok(vec![values[0]; n]),
        k if k == n => Ok(values.to_vec()),
        k => Err(Error::usage(format!(
            "{option} has {k} values for {bars} bars: give one per bar, one for all bars, or none"
        ))),
    }
}

/// Checks the request and works out every bar's settings.
fn bar_settings(
    request: &CalibrationRequest,
    printer: &Printer,
    material: &Material,
) -> Result<Vec<BarSettings>> {
    let thickness_mm = checked_thickness(request, material)?;
    let heights = per_bar(
        &request.layer_heights_mm,
        request.bars,
        material.print.layer_height_mm,
        "--layer-heights",
    )?;
    let temperatures = per_bar(
        &request.temperatures_c,
        request.bars,
        material.print.nozzle_temperature_c,
        "--temperatures",
    )?;
    let first_layer_offset =
        material.print.first_layer_nozzle_temperature_c - material.print.nozzle_temperature_c;
    heights
        .iter()
        .zip(&temperatures)
        .enumerate()
        .map(|(k, (&h, &t))| {
            let requested = BarSettings {
                layer_height_mm: h,
                layers: 0,
                nozzle_c: t,
                first_layer_c: t + first_layer_offset,
            };
            one_bar_settings(k + 1, requested, thickness_mm, printer)
        })
        .collect()
}

/// Checks the request's number of bars, their size and gap; returns the bars' thickness
/// (mm).
fn checked_thickness(request: &CalibrationRequest, material: &Material) -> Result<f64> {
    if request.bars == 0 {
        return Err(Error::usage("--bars must be at least 1"));
    }
    let width_mm = material.print.path_spacing_mm;
    for (option, value, minimum) in [
        ("--length", request.length_mm, 4.0 * width_mm),
        ("--width", request.width_mm, 2.0 * width_mm),
    ] {
        if !(value.is_finite() && value >= minimum) {
            return Err(Error::usage(format!(
                "{option} must be at least {} mm (a few line widths), got {value}",
                num(minimum, 3)
            )));
        }
    }
    if !(request.gap_mm.is_finite() && request.gap_mm >= 0.0) {
        return Err(Error::usage(format!(
            "--gap must be zero or a positive number of mm, got {}",
            request.gap_mm
        )));
    }
    let thickness_mm = request
        .thickness_mm
        .unwrap_or_else(|| material.printed_thickness_mm());
    if !(thickness_mm.is_finite() && thickness_mm > 0.0) {
        return Err(Error::usage(format!(
            "--thickness must be a positive number of mm, got {thickness_mm}"
        )));
    }
    Ok(thickness_mm)
}

/// Bar `bar`'s settings: `requested` (its `layers` unset) checked against `printer`, with the
/// layers a `thickness_mm` thick bar has.
fn one_bar_settings(
    bar: usize,
    requested: BarSettings,
    thickness_mm: f64,
    printer: &Printer,
) -> Result<BarSettings> {
    let h = requested.layer_height_mm;
    let max_height = printer.extruder.max_layer_height_mm;
    let max_nozzle = printer.extruder.max_nozzle_temperature_c;
    if !(h.is_finite() && h > 0.0 && h <= max_height + 1e-9) {
        return Err(Error::usage(format!(
            "bar {bar}: layer height {h} mm is outside what printer `{}` prints: \
             more than 0 and at most {max_height} mm (extruder.max_layer_height_mm)",
            printer.name
        )));
    }
    let layers = (thickness_mm / h).round();
    if layers < 2.0 {
        return Err(Error::usage(format!(
            "bar {bar}: a {} mm thick bar at layer height {h} mm has fewer than 2 layers",
            num(thickness_mm, 3)
        )));
    }
    if layers > 10_000.0 {
        return Err(Error::usage(format!(
            "bar {bar}: a {} mm thick bar at layer height {h} mm would have {layers} layers",
            num(thickness_mm, 3)
        )));
    }
    for (what, temp) in [
        ("nozzle temperature", requested.nozzle_c),
        ("first-layer nozzle temperature", requested.first_layer_c),
    ] {
        if !(temp.is_finite() && (MIN_NOZZLE_TEMPERATURE_C..=max_nozzle).contains(&temp)) {
            return Err(Error::usage(format!(
                "bar {bar}: {what} {temp} °C is outside what printer `{}` allows: \
                 {MIN_NOZZLE_TEMPERATURE_C}–{max_nozzle} °C (extruder.max_nozzle_temperature_c)",
                printer.name
            )));
        }
    }
    Ok(BarSettings {
        layers: layers as u32,
        ..requested
    })
}

/// Bed coordinates of the bed's lowest corner and its centre.
fn bed_frame(printer: &Printer) -> ([f64; 2], [f64; 2]) {
    let (sx, sy) = (printer.bed.size_x_mm, printer.bed.size_y_mm);
    match printer.bed.origin {
        BedOrigin::Corner => ([0.0, 0.0], [0.5 * sx, 0.5 * sy]),
        BedOrigin::Center => ([-0.5 * sx, -0.5 * sy], [0.0, 0.0]),
    }
}

/// Centres of the bars on the bed: a grid centred on the bed, filled column by column
/// from the front (−Y), with as few columns as fit. Refuses when the bars do not fit.
fn layout(request: &CalibrationRequest, printer: &Printer, line_mm: f64) -> Result<Vec<[f64; 2]>> {
    let (l, w, gap) = (request.length_mm, request.width_mm, request.gap_mm);
    let margin = SKIRT_DISTANCE_MM + f64::from(SKIRT_LOOPS - 1) * line_mm + 0.5 * line_mm;
    let bed = [printer.bed.size_x_mm, printer.bed.size_y_mm];
    let fitting = |bed_mm: f64, size: f64| ((bed_mm - 2.0 * margin + gap) / (size + gap)).floor();
    let (max_columns, max_rows) = (fitting(bed[0], l).max(0.0), fitting(bed[1], w).max(0.0));
    let n = f64::from(request.bars);
    if max_columns * max_rows < n {
        return Err(Error::usage(format!(
            "{} bar{} of {} × {} mm with {} mm gaps and the skirt do not fit on the {} × {} mm \
             bed of printer `{}` (at most {} fit); ask for fewer bars, smaller bars or a \
             smaller --gap",
            request.bars,
            if request.bars == 1 { "" } else { "s" },
            num(l, 2),
            num(w, 2),
            num(gap, 2),
            num(bed[0], 1),
            num(bed[1], 1),
            printer.name,
            max_columns * max_rows
        )));
    }
    let columns = (n / max_rows).ceil();
    let rows = (n / columns).ceil();
    let (_, centre) = bed_frame(printer);
    let (pitch_x, pitch_y) = (l + gap, w + gap);
    Ok((0..request.bars)
        .map(|i| {
            let (c, r) = ((f64::from(i) / rows).floor(), f64::from(i) % rows);
            [
                centre[0] + (c - 0.5 * (columns - 1.0)) * pitch_x,
                centre[1] + (r - 0.5 * (rows - 1.0)) * pitch_y,
            ]
        })
        .collect())
}

/// The part of `path` with x ≤ `x_max` from its start (the path shortened at its +X end).
fn clip_at_x(path: &[[f64; 2]], x_max: f64) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(path.len());
    for (k, &p) in path.iter().enumerate() {
        if p[0] <= x_max {
            out.push(p);
            continue;
        }
        if let Some(&q) = k.checked_sub(1).map(|j| &path[j]) {
            if q[0] < x_max {
                let t = (x_max - q[0]) / (p[0] - q[0]);
                out.push([x_max, q[1] + t * (p[1] - q[1])]);
            }
        }
        break;
    }
    out
}

/// Most notches a bar with `line_count` lines can hold.
fn notch_capacity(line_count: usize) -> usize {
    let usable = line_count.saturating_sub(2 * NOTCH_EDGE_LINES);
    // k notches take k·NOTCH_LINES lines plus (k − 1)·NOTCH_LINES lines between them.
    (usable + NOTCH_LINES) / (2 * NOTCH_LINES)
}

/// The raster lines of one layer of a bar, in bar coordinates (centred at the origin), each
/// oriented along +X, sorted from −Y to +Y.
fn bar_lines(
    plugin: &crate::plugin_host::TrajectoryPlugin,
    plate: &(Vec<[f64; 2]>, Vec<[usize; 3]>),
    settings: &BarSettings,
    line_mm: f64,
    layer: u32,
) -> Result<Vec<Vec<[f64; 2]>>> {
    let field = vec![0.0; plate.0.len()];
    let mut lines = plugin.generate(&TrajectoryRequest {
        plate_vertices: &plate.0,
        faces: &plate.1,
        field_angle_rad: &field,
        spacing_mm: line_mm,
        layer_index: layer,
        layer_count: settings.layers,
        layer_height_mm: settings.layer_height_mm,
        layer_z_mm: f64::from(layer) * settings.layer_height_mm,
        options: "",
        seed: u64::from(layer),
    })?;
    for line in &mut lines {
        if line.first().map(|p| p[0]) > line.last().map(|p| p[0]) {
            line.reverse();
        }
    }
    let mean_y = |l: &Vec<[f64; 2]>| l.iter().map(|p| p[1]).sum::<f64>() / l.len() as f64;
    lines.sort_by(|a, b| mean_y(a).total_cmp(&mean_y(b)));
    if lines.is_empty() {
        return Err(Error::computation(
            "calibrate print",
            "the raster plugin gave no lines for a bar",
        ));
    }
    Ok(lines)
}

/// Builds the calibration print: every check first (settings, bed, heights), then the
/// G-code and the sheet. Nothing is written here.
pub fn calibration_print(
    request: &CalibrationRequest,
    printer: &Printer,
    material: &Material,
) -> Result<CalibrationPrint> {
    let settings = bar_settings(request, printer, material)?;
    let line_mm = material.print.path_spacing_mm;
    let centres = layout(request, printer, line_mm)?;
    let safe_z = travel_z(&settings, printer)?;
    let rasters = BarRasters::new(request, &settings, line_mm)?;
    let mut bars = Vec::with_capacity(settings.len());
    let mut plans = Vec::with_capacity(settings.len());
    for (i, (s, &centre)) in settings.iter().zip(&centres).enumerate() {
        let (bar, plan) = rasters.place(i, s, centre)?;
        bars.push(bar);
        plans.push(plan);
    }
    // Skirt around every bar, printed with the first layer of bar 1.
    plans[0].layers[0].skirt = skirt(&bars, line_mm);
    check_on_bed(printer, &bars, &plans)?;
    let program = write_program(request, printer, material, &bars, &plans, safe_z)?;
    let sheet = measurement_sheet(request, material, &bars);
    Ok(CalibrationPrint {
        bars,
        gcode: program.text,
        sheet,
        filament_mm: program.filament_mm,
        print_time_s: program.print_time_s,
    })
}

/// The height of travels between bars: the tallest bar plus a clearance (at least the
/// z-hop); refused above what the printer reaches.
fn travel_z(settings: &[BarSettings], printer: &Printer) -> Result<f64> {
    let tallest = settings
        .iter()
        .map(|s| f64::from(s.layers) * s.layer_height_mm)
        .fold(0.0, f64::max);
    let safe_z = tallest + SAFE_CLEARANCE_MM.max(printer.retraction.z_hop_mm);
    if safe_z > printer.bed.max_z_mm {
        return Err(Error::usage(format!(
            "travels between bars at z = {} mm are above the {} mm printer `{}` reaches \
             (bed.max_z_mm)",
            num(safe_z, 3),
            printer.bed.max_z_mm,
            printer.name
        )));
    }
    Ok(safe_z)
}

/// Every bar's raster lines and how the bars are numbered.
struct BarRasters {
    /// Per bar, per layer: the lines in bar coordinates (see [`bar_lines`]).
    layers: Vec<Vec<Vec<Vec<[f64; 2]>>>>,
    /// The +X end of the bar plate, where notches are cut.
    x_end: f64,
    /// Every bar is notched with its number (all numbers fit).
    notched: bool,
    line_mm: f64,
}

impl BarRasters {
    /// The raster plugin's lines for every layer of every bar in `settings`.
    fn new(request: &CalibrationRequest, settings: &[BarSettings], line_mm: f64) -> Result<Self> {
        // The bar plate, shortened by a line width so the beads span the requested length.
        let mesh = rectangle(request.length_mm - line_mm, request.width_mm, 8)?;
        let plate: (Vec<[f64; 2]>, Vec<[usize; 3]>) = (
            mesh.positions.iter().map(|p| [p.x, p.y]).collect(),
            mesh.faces.clone(),
        );
        let plugin = PluginRegistry::builtins_only().trajectory("raster")?;
        let x_end = plate
            .0
            .iter()
            .map(|p| p[0])
            .fold(f64::NEG_INFINITY, f64::max);
        let mut layers: Vec<Vec<Vec<Vec<[f64; 2]>>>> = Vec::with_capacity(settings.len());
        for s in settings {
            let bar = (1..=s.layers)
                .map(|k| bar_lines(&plugin, &plate, s, line_mm, k))
                .collect::<Result<Vec<_>>>()?;
            layers.push(bar);
        }
        let min_lines = layers.iter().flatten().map(Vec::len).min().unwrap_or(0);
        let notched = request.notches
            && request.length_mm > 3.0 * NOTCH_DEPTH_MM
            && request.bars as usize <= notch_capacity(min_lines);
        Ok(BarRasters {
            layers,
            x_end,
            notched,
            line_mm,
        })
    }

    /// Bar `i` (0-based, in print order) with settings `s`, centred at `centre` on the bed:
    /// the bar as printed and its layers.
    fn place(&self, i: usize, s: &BarSettings, centre: [f64; 2]) -> Result<(Bar, PrintPlan)> {
        let number = i as u32 + 1;
        let notches = if self.notched { number as usize } else { 0 };
        let notch_lines: Vec<usize> = (0..notches)
            .flat_map(|j| {
                let first = NOTCH_EDGE_LINES + 2 * NOTCH_LINES * j;
                first..first + NOTCH_LINES
            })
            .collect();
        let mut end_at_high_x = false;
        let mut planned = Vec::with_capacity(self.layers[i].len());
        for (k, lines) in self.layers[i].iter().enumerate() {
            planned.push(PlannedLayer {
                index: k as u32 + 1,
                z_mm: (k as f64 + 1.0) * s.layer_height_mm,
                height_mm: s.layer_height_mm,
                skirt: Vec::new(),
                paths: self.layer_paths(k, lines, &notch_lines, centre, &mut end_at_high_x),
            });
        }
        let paths_box =
            BoundingBox::of_points(planned.iter().flat_map(|l| l.paths.iter().flatten()))
                .ok_or_else(|| Error::computation("calibrate print", "a bar has no paths"))?;
        let half = 0.5 * self.line_mm;
        let bar = Bar {
            number,
            layer_height_mm: s.layer_height_mm,
            layers: s.layers,
            nozzle_temperature_c: s.nozzle_c,
            first_layer_nozzle_temperature_c: s.first_layer_c,
            footprint: BoundingBox {
                min: [paths_box.min[0] - half, paths_box.min[1] - half],
                max: [paths_box.max[0] + half, paths_box.max[1] + half],
            },
            notches: notches as u32,
        };
        Ok((bar, PrintPlan { layers: planned }))
    }

    /// Layer `k`'s `lines` on the bed around `centre`, those in `notch_lines` stopping short
    /// of the +X end. `end_at_high_x` says where the last path ended, across layers: each
    /// path starts at that end, so the nozzle zigzags.
    fn layer_paths(
        &self,
        k: usize,
        lines: &[Vec<[f64; 2]>],
        notch_lines: &[usize],
        centre: [f64; 2],
        end_at_high_x: &mut bool,
    ) -> Vec<Vec<[f64; 2]>> {
        // Alternate the sweep across the bar so each layer starts where the last ended.
        let order: Vec<usize> = if k.is_multiple_of(2) {
            (0..lines.len()).collect()
        } else {
            (0..lines.len()).rev().collect()
        };
        let mut paths = Vec::with_capacity(lines.len());
        for li in order {
            let mut line = if notch_lines.contains(&li) {
                clip_at_x(&lines[li], self.x_end - NOTCH_DEPTH_MM)
            } else {
                lines[li].clone()
            };
            if line.len() < 2 {
                continue;
            }
            if *end_at_high_x {
                line.reverse();
            }
            *end_at_high_x = !*end_at_high_x;
            paths.push(
                line.iter()
                    .map(|p| [p[0] + centre[0], p[1] + centre[1]])
                    .collect(),
            );
        }
        paths
    }
}

/// The skirt loops around every bar's footprint (`line_mm` apart), outermost first.
fn skirt(bars: &[Bar], line_mm: f64) -> Vec<Vec<[f64; 2]>> {
    let corners: Vec<[f64; 2]> = bars
        .iter()
        .flat_map(|b| {
            let (l, h) = (b.footprint.min, b.footprint.max);
            [[l[0], l[1]], [h[0], l[1]], [h[0], h[1]], [l[0], h[1]]]
        })
        .collect();
    let hull = convex_hull(&corners);
    (0..SKIRT_LOOPS)
        .rev()
        .map(|i| offset_convex(&hull, SKIRT_DISTANCE_MM + f64::from(i) * line_mm))
        .collect()
}

/// Refuses a bar (`plans` in the order of `bars`) with a path or skirt point off the bed.
fn check_on_bed(printer: &Printer, bars: &[Bar], plans: &[PrintPlan]) -> Result<()> {
    let (lo, _) = bed_frame(printer);
    let bed_hi = [lo[0] + printer.bed.size_x_mm, lo[1] + printer.bed.size_y_mm];
    for (plan, bar) in plans.iter().zip(bars) {
        for layer in &plan.layers {
            for p in layer.skirt.iter().chain(&layer.paths).flatten() {
                if (0..2).any(|k| p[k] < lo[k] - 1e-6 || p[k] > bed_hi[k] + 1e-6) {
                    return Err(Error::usage(format!(
                        "bar {}: point ({}, {}) is outside the bed of printer `{}`",
                        bar.number,
                        num(p[0], 3),
                        num(p[1], 3),
                        printer.name
                    )));
                }
            }
        }
    }
    Ok(())
}

/// Sets the nozzle temperature and waits for it, heating or cooling: Marlin's `M109 S`
/// waits only when heating, its `M109 R` both ways; Klipper's and RepRapFirmware's
/// `M109 S` wait both ways.
fn nozzle_wait(firmware: Firmware, temperature_c: f64) -> String {
    let t = num(temperature_c, 1);
    match firmware {
        Firmware::Marlin2 => format!("M109 R{t}"),
        Firmware::Klipper | Firmware::Reprapfirmware => format!("M109 S{t}"),
    }
}

/// The material as bar `bar` prints it (layer height, layers, temperatures).
fn bar_material(material: &Material, bar: &Bar) -> Material {
    let mut m = material.clone();
    m.print.layer_height_mm = bar.layer_height_mm;
    m.print.layers = bar.layers;
    m.print.nozzle_temperature_c = bar.nozzle_temperature_c;
    m.print.first_layer_nozzle_temperature_c = bar.first_layer_nozzle_temperature_c;
    m
}

/// The bed area every bar's paths and skirt cover.
fn print_area(plans: &[PrintPlan]) -> Result<BoundingBox> {
    let points = plans.iter().flat_map(|plan| {
        plan.layers
            .iter()
            .flat_map(|l| l.skirt.iter().chain(&l.paths).flatten())
    });
    BoundingBox::of_points(points)
        .ok_or_else(|| Error::computation("calibrate print", "the bars have no paths"))
}

/// The calibration G-code and what it feeds and takes.
struct Program {
    text: String,
    /// Filament fed (mm), retractions excluded.
    filament_mm: f64,
    /// Estimated time (s), heating and start/end G-code excluded.
    print_time_s: f64,
}

/// Header, start G-code, the bars with the moves between them, end G-code.
fn write_program(
    request: &CalibrationRequest,
    printer: &Printer,
    material: &Material,
    bars: &[Bar],
    plans: &[PrintPlan],
    safe_z: f64,
) -> Result<Program> {
    let first = bar_material(material, &bars[0]);
    let area = print_area(plans)?;
    let values = template::TemplateValues::new(printer, &first, bars[0].layer_height_mm, &area);
    let label = &request.printer_profile;
    let start = template::fill(&printer.gcode.start, &values, label, "gcode.start")?;
    let end = template::fill(&printer.gcode.end, &values, label, "gcode.end")?;
    let heating = template::missing_heating(&printer.gcode.start, &first);

    let mut body = BarsBody {
        printer,
        safe_z,
        text: String::new(),
        filament_mm: 0.0,
        time_s: 0.0,
        nozzle_c: bars[0].first_layer_nozzle_temperature_c,
    };
    for (k, (bar, plan)) in bars.iter().zip(plans).enumerate() {
        let previous = k.checked_sub(1).map(|j| &plans[j]);
        body.push(material, bar, plan, previous)?;
    }
    let mut text = String::new();
    for line in header(request, material, bars, &body) {
        text.push_str(&line);
        text.push('\n');
    }
    crate::gcode::push_program(&mut text, &heating, &start, &body.text, &end);
    Ok(Program {
        text,
        filament_mm: body.filament_mm,
        print_time_s: body.time_s,
    })
}

/// The bars one after the other with the moves between them, and what they feed and take.
struct BarsBody<'a> {
    printer: &'a Printer,
    /// Height of the travels between bars (mm).
    safe_z: f64,
    text: String,
    filament_mm: f64,
    time_s: f64,
    /// Nozzle temperature the G-code so far left (°C).
    nozzle_c: f64,
}

impl BarsBody<'_> {
    /// Appends `bar`, printed as `plan` from `material`; `previous` is the plan of the bar
    /// before it, if any.
    fn push(
        &mut self,
        material: &Material,
        bar: &Bar,
        plan: &PrintPlan,
        previous: Option<&PrintPlan>,
    ) -> Result<()> {
        let m = bar_material(material, bar);
        let mut settings = BodySettings::from_profiles(self.printer, &m);
        // Progress commands would restart at 0 % for every bar.
        settings.progress = false;
        let start_point = plan.layers[0]
            .skirt
            .first()
            .or_else(|| plan.layers[0].paths.first())
            .and_then(|p| p.first())
            .copied()
            .ok_or_else(|| Error::computation("calibrate print", "a bar has no paths"))?;
        let _ = writeln!(self.text, "; {}", bar.label());
        if let Some(previous) = previous {
            self.move_to(bar, start_point, &previous.layers, &settings.retraction);
        }
        let out = write_body(plan, &settings)?;
        self.text.push_str(&out.text);
        self.filament_mm += out.filament_mm;
        self.time_s += out.print_time_s;
        self.nozzle_c = bar.nozzle_temperature_c;
        Ok(())
    }

    /// From the end of the previous bar's layers `previous`, which ended retracted and
    /// lifted, to `bar`'s first point `start_point`: rise above every bar, go there, heat,
    /// and undo the retraction before the bar's body retracts and lowers for its first
    /// travel.
    fn move_to(
        &mut self,
        bar: &Bar,
        start_point: [f64; 2],
        previous: &[PlannedLayer],
        retraction: &RetractionSetup,
    ) {
        let (printer, body) = (self.printer, &mut self.text);
        let travel_speed = printer.speeds.travel_mm_s;
        let _ = writeln!(
            body,
            "G1 Z{} F{} ; above every bar",
            num(self.safe_z, 3),
            num(printer.speeds.z_mm_s * 60.0, 0)
        );
        let _ = writeln!(
            body,
            "G1 X{} Y{} F{} ; to bar {}",
            num(start_point[0], 3),
            num(start_point[1], 3),
            num(travel_speed * 60.0, 0),
            bar.number
        );
        let from = previous
            .last()
            .and_then(|l| l.paths.last())
            .and_then(|p| p.last())
            .copied()
            .unwrap_or(start_point);
        let rise = self.safe_z - previous.last().map_or(0.0, |l| l.z_mm);
        self.time_s += (start_point[0] - from[0]).hypot(start_point[1] - from[1]) / travel_speed
            + rise / printer.speeds.z_mm_s;
        if (bar.first_layer_nozzle_temperature_c - self.nozzle_c).abs() > 1e-9 {
            let _ = writeln!(
                body,
                "{} ; nozzle temperature of bar {}, wait",
                nozzle_wait(printer.firmware, bar.first_layer_nozzle_temperature_c),
                bar.number
            );
        }
        let r = retraction;
        if r.length_mm > 0.0 {
            if r.firmware_retraction {
                body.push_str("G11 ; unretract\n");
            } else {
                let _ = writeln!(
                    body,
                    "G92 E0\nG1 E{} F{} ; unretract",
                    num(r.length_mm, 5),
                    num(r.speed_mm_s * 60.0, 0)
                );
            }
        }
    }
}

/// The file's header comments: profiles, what the bars are and the statistics of `body`,
/// in PrusaSlicer's and Cura's forms.
fn header(
    request: &CalibrationRequest,
    material: &Material,
    bars: &[Bar],
    body: &BarsBody,
) -> [String; 12] {
    let (printer, filament_mm, time_s) = (body.printer, body.filament_mm, body.time_s);
    let filament_g = filament_mm
        * crate::gcode::body::filament_area_mm2(printer.extruder.filament_diameter_mm)
        * material.print.density_g_cm3
        / 1000.0;
    let layer_count: u32 = bars.iter().map(|b| b.layers).sum();
    [
        format!(
            "; generated by shrink-morph {} calibrate print",
            env!("CARGO_PKG_VERSION")
        ),
        format!(
            "; printer profile: {} ({})",
            request.printer_profile, printer.name
        ),
        format!(
            "; material profile: {} ({})",
            request.material_profile, material.name
        ),
        format!(
            "; {} calibration bar{} with paths along X (their length), printed one after the other; \
             each bar's settings are in the `; bar N:` comment before it",
            bars.len(),
            if bars.len() == 1 { "" } else { "s" }
        ),
        if bars[0].notches > 0 {
            format!(
                "; bar N has N notches ({} mm deep) cut into its +X end",
                num(NOTCH_DEPTH_MM, 1)
            )
        } else {
            "; the bars are not notched: tell them apart by their position".to_string()
        },
        format!(
            "; estimated printing time (normal mode) = {}",
            duration(time_s)
        ),
        "; (the estimate leaves out heating and the start and end G-code)".to_string(),
        format!("; filament used [mm] = {}", num(filament_mm, 2)),
        format!("; filament used [g] = {}", num(filament_g, 3)),
        format!(";TIME:{}", num(time_s.round(), 0)),
        format!(";Filament used: {}m", num(filament_mm / 1000.0, 5)),
        format!(";LAYER_COUNT:{layer_count}"),
    ]
}

/// The measurement sheet: `calibrate fit`'s input with the before values filled in and the
/// values to measure as commented keys, so an unfilled sheet cannot pass for data.
fn measurement_sheet(request: &CalibrationRequest, material: &Material, bars: &[Bar]) -> String {
    let thickness = bars[0].thickness_mm();
    let same_thickness = bars
        .iter()
        .all(|b| (b.thickness_mm() - thickness).abs() < 1e-9);
    let base = base_material_reference(&request.material_profile);
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Measurement sheet of {}, written by `shrink-morph calibrate print`.",
        request.gcode_name
    );
    t.push_str(
        "# 1. Print the bars. Bar N is the N-th printed; its settings are in the comment above\n\
         #    its [[sample]]. For best results measure each bar before heating too and correct\n\
         #    the *_before_mm values (they are the designed sizes).\n\
         # 2. Activate the bars (hot water, as for a plate) and let them cool.\n\
         # 3. For every bar, uncomment and fill in length_after_mm (along the paths, the long\n\
         #    side, measured along the curved bar), width_after_mm, thickness_after_mm, and\n\
         #    either curvature_per_mm or chord_mm and sagitta_mm of the bent bar's arc.\n\
         #    Delete the [[sample]] of a bar you do not want in the fit: the fit averages all\n\
         #    samples, so fit bars printed with different settings separately.\n\
         # 4. Run `shrink-morph calibrate fit THIS_FILE -o my-material.toml`.\n\
         # Until the measured values are filled in, `calibrate fit` refuses this sheet.\n",
    );
    let _ = writeln!(
        t,
        "# The fitted profile copies its print settings from base_material: if you keep bars\n\
         # printed with other layer heights or temperatures, set those in a copy of it."
    );
    if !same_thickness {
        t.push_str(
            "# The bars differ in printed thickness (see each bar): printed_thickness_mm below\n\
             # is the first bar's; set it to the thickness of the bars you keep.\n",
        );
    }
    let _ = writeln!(t, "printed_thickness_mm = {}", fnum(thickness));
    let _ = writeln!(t, "base_material = {}", toml_string(&base));
    let _ = writeln!(
        t,
        "# name = \"{} (calibrated)\"",
        material.name.replace('"', "'")
    );
    for bar in bars {
        let [length, width] = bar.size_mm();
        let _ = writeln!(t, "\n# {}", bar.label());
        t.push_str("[[sample]]\n");
        let _ = writeln!(t, "length_before_mm = {}", fnum(round3(length)));
        let _ = writeln!(t, "width_before_mm = {}", fnum(round3(width)));
        let _ = writeln!(
            t,
            "thickness_before_mm = {}",
            fnum(round3(bar.thickness_mm()))
        );
        t.push_str(
            "# length_after_mm =\n\
             # width_after_mm =\n\
             # thickness_after_mm =\n\
             # curvature_per_mm =\n\
             # chord_mm =\n\
             # sagitta_mm =\n",
        );
    }
    t
}

/// The material as `base_material` names it: a shipped name as is, a file as an absolute
/// path so the sheet still works from another directory.
fn base_material_reference(material_profile: &str) -> String {
    let path = std::path::Path::new(material_profile);
    let is_shipped = crate::profiles::shipped_profiles("materials")
        .iter()
        .any(|(name, _)| *name == material_profile);
    if is_shipped {
        return material_profile.to_string();
    }
    path.canonicalize()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| material_profile.to_string())
}

fn round3(v: f64) -> f64 {
    (v * 1e3).round() / 1e3
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profiles::{load_material, load_printer};

    fn request(bars: u32) -> CalibrationRequest {
        CalibrationRequest {
            bars,
            layer_heights_mm: Vec::new(),
            temperatures_c: Vec::new(),
            length_mm: 80.0,
            width_mm: 20.0,
            thickness_mm: None,
            gap_mm: 10.0,
            notches: true,
            printer_profile: "cr10s-pro".into(),
            material_profile: "polymax-pla-grey".into(),
            gcode_name: "calib.gcode".into(),
        }
    }

    #[test]
    fn clipping_shortens_a_path_at_its_high_x_end() {
        let straight = vec![[0.0, 1.0], [10.0, 1.0]];
        assert_eq!(clip_at_x(&straight, 7.0), vec![[0.0, 1.0], [7.0, 1.0]]);
        let bent = vec![[0.0, 0.0], [4.0, 0.0], [8.0, 4.0]];
        assert_eq!(
            clip_at_x(&bent, 6.0),
            vec![[0.0, 0.0], [4.0, 0.0], [6.0, 2.0]]
        );
        assert_eq!(clip_at_x(&bent, 9.0), bent);
        assert!(clip_at_x(&bent, -1.0).is_empty());
    }

    #[test]
    fn notches_keep_full_lines_at_both_edges() {
        // 50 lines: notches on lines 3–4, 7–8, …, 43–44; lines 0–2 and 45–49 stay full.
        assert_eq!(notch_capacity(50), 11);
        assert_eq!(notch_capacity(8), 1);
        assert_eq!(notch_capacity(7), 0);
        assert_eq!(notch_capacity(0), 0);
    }

    #[test]
    fn settings_broadcast_and_keep_the_first_layer_offset() {
        let printer = load_printer("cr10s-pro").unwrap();
        let mut material = load_material("polymax-pla-grey").unwrap();
        material.print.first_layer_nozzle_temperature_c = 195.0;
        let mut r = request(3);
        r.layer_heights_mm = vec![0.1];
        r.temperatures_c = vec![200.0, 205.0, 210.0];
        let s = bar_settings(&r, &printer, &material).unwrap();
        assert!(s.iter().all(|b| b.layer_height_mm == 0.1 && b.layers == 8));
        let first: Vec<f64> = s.iter().map(|b| b.first_layer_c).collect();
        assert_eq!(first, vec![205.0, 210.0, 215.0]);
        // No values: the material's; 0.12 mm layers round 0.8 mm to 7 layers.
        r.temperatures_c.clear();
        r.layer_heights_mm = vec![0.12];
        let s = bar_settings(&r, &printer, &material).unwrap();
        assert!(s.iter().all(|b| b.nozzle_c == 190.0 && b.layers == 7));
    }

    #[test]
    fn one_bar_sits_in_the_middle_of_the_bed() {
        let printer = load_printer("cr10s-pro").unwrap();
        let material = load_material("polymax-pla-grey").unwrap();
        let print = calibration_print(&request(1), &printer, &material).unwrap();
        let f = print.bars[0].footprint;
        for (got, want) in f.min.iter().chain(&f.max).zip([110.0, 140.0, 190.0, 160.0]) {
            assert!((got - want).abs() < 1e-9, "{f:?}");
        }
        assert_eq!(print.bars[0].notches, 1);
    }

    #[test]
    fn bars_are_notched_only_when_every_number_fits() {
        let printer = load_printer("cr10s-pro").unwrap();
        let material = load_material("polymax-pla-grey").unwrap();
        let eleven = calibration_print(&request(11), &printer, &material).unwrap();
        let notches: Vec<u32> = eleven.bars.iter().map(|b| b.notches).collect();
        assert_eq!(notches, (1..=11).collect::<Vec<u32>>());
        let twelve = calibration_print(&request(12), &printer, &material).unwrap();
        assert!(twelve.bars.iter().all(|b| b.notches == 0));
        assert!(twelve.gcode.contains("bars are not notched"));
    }
}
