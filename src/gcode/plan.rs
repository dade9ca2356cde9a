//! From ordered layers in plate coordinates to a [`PrintPlan`] on the bed (METHOD.md §8):
//! the refusals (a plate or copies that do not fit, a layer too thick for the nozzle, a
//! temperature outside the printer's range), the plate centred on the bed (or around the
//! origin when the profile puts it in the middle), the grid of copies printed together layer
//! by layer, and the skirt loops around everything on the first layer.

use super::body::{PlannedLayer, PrintPlan};
use super::geometry::{convex_hull, offset_convex, BoundingBox};
use super::GcodeOptions;
use crate::formats::PathsFile;
use crate::profiles::{BedOrigin, Material, Printer};
use crate::{Error, Result};

/// Lowest nozzle temperature accepted (°C): no thermoplastic filament extrudes below it, and
/// firmware refuses cold extrusion around there (Marlin's default limit is 170 °C).
pub const MIN_NOZZLE_TEMPERATURE_C: f64 = 150.0;

/// Coordinates may touch the bed's edge up to rounding.
const BED_TOLERANCE_MM: f64 = 1e-6;

/// Where the copies went on the bed.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Columns of the grid of copies (along X).
    pub columns: u32,
    /// Rows of the grid of copies (along Y).
    pub rows: u32,
    /// Bed position of each copy's plate centre (bounding-box centre), in copy order.
    pub copy_centers_mm: Vec<[f64; 2]>,
    /// Size of one plate's bounding box (mm).
    pub plate_size_mm: [f64; 2],
    /// Bounding box of everything printed, skirt included (bed mm).
    pub print_area: BoundingBox,
}

/// Checks the inputs against the profiles and lays the plate and its copies out on the bed.
/// Every refusal happens here, before any G-code exists.
pub fn plan_print(
    paths: &PathsFile,
    plate_outline: &[[f64; 2]],
    printer: &Printer,
    material: &Material,
    options: &GcodeOptions,
) -> Result<(PrintPlan, Placement)> {
    check_options(options)?;
    check_temperatures(printer, material)?;
    let heights = check_layers(paths, printer)?;
    let plate_bbox = plate_bbox(paths, plate_outline)?;
    let width = material.print.path_spacing_mm;
    let skirt_margin = if options.skirt_loops == 0 {
        0.0
    } else {
        options.skirt_distance_mm + f64::from(options.skirt_loops - 1) * width
    };
    let grid = choose_grid(printer, options, plate_bbox.size(), skirt_margin)?;
    let copies = Copies::on_bed(printer, options, &plate_bbox, grid);
    let mut layers = copies.layers(paths, &heights);
    if options.skirt_loops > 0 {
        layers[0].skirt = copies.skirt(paths, plate_outline, options, width);
    }
    let print_area = check_on_bed(&layers, printer)?;
    Ok((
        PrintPlan { layers },
        Placement {
            columns: copies.columns,
            rows: copies.rows,
            copy_centers_mm: copies.centers_mm,
            plate_size_mm: plate_bbox.size(),
            print_area,
        },
    ))
}

/// The bounding box of the plate's outline and paths; refuses a non-finite outline and a
/// plate with nothing to print.
fn plate_bbox(paths: &PathsFile, plate_outline: &[[f64; 2]]) -> Result<BoundingBox> {
    if plate_outline
        .iter()
        .any(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return Err(Error::usage("the plate outline has a non-finite point"));
    }
    BoundingBox::of_points(
        plate_outline
            .iter()
            .chain(paths.layers.iter().flat_map(|l| l.paths.iter().flatten())),
    )
    .ok_or_else(|| Error::usage("nothing to print: the layers have no paths"))
}

/// The grid of copies on the bed and the order they are printed in.
struct Copies {
    columns: u32,
    rows: u32,
    /// Bed position of each copy's plate centre, in copy order (row by row).
    centers_mm: Vec<[f64; 2]>,
    /// Copies in print order.
    order: Vec<usize>,
    /// Centre of the plate's bounding box in plate coordinates.
    plate_center: [f64; 2],
}

impl Copies {
    /// `grid` (columns, rows) of copies of the plate in `plate_bbox`, centred on the
    /// requested centre or the bed's.
    fn on_bed(
        printer: &Printer,
        options: &GcodeOptions,
        plate_bbox: &BoundingBox,
        (columns, rows): (u32, u32),
    ) -> Self {
        let size = plate_bbox.size();
        let pitch = [size[0] + options.copy_gap_mm, size[1] + options.copy_gap_mm];
        let bed_center = options.center_mm.unwrap_or(match printer.bed.origin {
            BedOrigin::Corner => [0.5 * printer.bed.size_x_mm, 0.5 * printer.bed.size_y_mm],
            BedOrigin::Center => [0.0, 0.0],
        });
        let centers_mm: Vec<[f64; 2]> = (0..options.copies)
            .map(|i| {
                let (r, c) = (i / columns, i % columns);
                [
                    bed_center[0] + (f64::from(c) - 0.5 * f64::from(columns - 1)) * pitch[0],
                    bed_center[1] + (f64::from(r) - 0.5 * f64::from(rows - 1)) * pitch[1],
                ]
            })
            .collect();
        // Copies in a serpentine through the rows, so consecutive copies are neighbours.
        let mut order: Vec<usize> = Vec::with_capacity(centers_mm.len());
        for r in 0..rows {
            let mut row: Vec<usize> = (0..columns)
                .map(|c| (r * columns + c) as usize)
                .filter(|&i| i < centers_mm.len())
                .collect();
            if r % 2 == 1 {
                row.reverse();
            }
            order.extend(row);
        }
        Copies {
            columns,
            rows,
            centers_mm,
            order,
            plate_center: plate_bbox.center(),
        }
    }

    /// Plate point `p` on the bed in copy `copy`.
    fn to_bed(&self, p: [f64; 2], copy: usize) -> [f64; 2] {
        let c = self.centers_mm[copy];
        [
            p[0] - self.plate_center[0] + c[0],
            p[1] - self.plate_center[1] + c[1],
        ]
    }

    /// Each layer of `paths` (`heights` thick) with every copy's paths, in print order and
    /// without a skirt.
    fn layers(&self, paths: &PathsFile, heights: &[f64]) -> Vec<PlannedLayer> {
        paths
            .layers
            .iter()
            .zip(heights)
            .map(|(layer, &height_mm)| PlannedLayer {
                index: layer.index,
                z_mm: layer.z,
                height_mm,
                skirt: Vec::new(),
                paths: self
                    .order
                    .iter()
                    .flat_map(|&copy| {
                        layer
                            .paths
                            .iter()
                            .map(move |path| path.iter().map(|&p| self.to_bed(p, copy)).collect())
                    })
                    .collect(),
            })
            .collect()
    }

    /// The skirt loops (`width` apart) around the outline and the first layer of every
    /// copy, outermost first so the last ends next to the plate.
    fn skirt(
        &self,
        paths: &PathsFile,
        plate_outline: &[[f64; 2]],
        options: &GcodeOptions,
        width: f64,
    ) -> Vec<Vec<[f64; 2]>> {
        let first_layer_points: Vec<[f64; 2]> = plate_outline
            .iter()
            .chain(paths.layers[0].paths.iter().flatten())
            .copied()
            .collect();
        let plate_hull = convex_hull(&first_layer_points);
        let all_copies: Vec<[f64; 2]> = (0..self.centers_mm.len())
            .flat_map(|copy| plate_hull.iter().map(move |&p| self.to_bed(p, copy)))
            .collect();
        let hull = convex_hull(&all_copies);
        (0..options.skirt_loops)
            .rev()
            .map(|i| offset_convex(&hull, options.skirt_distance_mm + f64::from(i) * width))
            .collect()
    }
}

fn check_options(options: &GcodeOptions) -> Result<()> {
    if options.copies == 0 {
        return Err(Error::usage("--copies must be at least 1"));
    }
    if let Some(columns) = options.columns {
        if columns == 0 || columns > options.copies {
            return Err(Error::usage(format!(
                "the grid of copies must have between 1 and {} columns, got {columns}",
                options.copies
            )));
        }
    }
    for (what, value) in [
        ("skirt distance", options.skirt_distance_mm),
        ("gap between copies", options.copy_gap_mm),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(Error::usage(format!(
                "the {what} must be zero or positive, got {value} mm"
            )));
        }
    }
    if let Some(c) = options.center_mm {
        if !(c[0].is_finite() && c[1].is_finite()) {
            return Err(Error::usage(format!(
                "the centre of the print must be a finite bed position, got {c:?}"
            )));
        }
    }
    Ok(())
}

fn check_temperatures(printer: &Printer, material: &Material) -> Result<()> {
    let max_nozzle = printer.extruder.max_nozzle_temperature_c;
    let nozzle = [
        (
            "nozzle temperature",
            "print.nozzle_temperature_c",
            material.print.nozzle_temperature_c,
        ),
        (
            "first-layer nozzle temperature",
            "print.first_layer_nozzle_temperature_c",
            material.print.first_layer_nozzle_temperature_c,
        ),
    ];
    for (what, key, t) in nozzle {
        if !(t.is_finite() && (MIN_NOZZLE_TEMPERATURE_C..=max_nozzle).contains(&t)) {
            return Err(Error::usage(format!(
                "the {what} {t} °C of material `{}` ({key}) is outside what printer `{}` \
                 allows: {MIN_NOZZLE_TEMPERATURE_C}–{max_nozzle} °C \
                 (extruder.max_nozzle_temperature_c)",
                material.name, printer.name
            )));
        }
    }
    let bed = material.print.bed_temperature_c;
    let max_bed = printer.extruder.max_bed_temperature_c;
    if !(bed.is_finite() && (0.0..=max_bed).contains(&bed)) {
        return Err(Error::usage(format!(
            "the bed temperature {bed} °C of material `{}` (print.bed_temperature_c) is outside \
             what printer `{}` allows: 0–{max_bed} °C (extruder.max_bed_temperature_c)",
            material.name, printer.name
        )));
    }
    Ok(())
}

/// Checks layer order, thickness and height; returns each layer's thickness.
fn check_layers(paths: &PathsFile, printer: &Printer) -> Result<Vec<f64>> {
    if paths.layers.is_empty() {
        return Err(Error::usage("nothing to print: there are no layers"));
    }
    let max_height = printer.extruder.max_layer_height_mm;
    let mut below = 0.0;
    let mut heights = Vec::with_capacity(paths.layers.len());
    for layer in &paths.layers {
        let height = layer.z - below;
        if !(layer.z.is_finite() && height > 0.0) {
            return Err(Error::usage(format!(
                "layer {} is at z = {} mm, not above the layer below it ({below} mm)",
                layer.index, layer.z
            )));
        }
        if height > max_height + 1e-9 {
            return Err(Error::usage(format!(
                "layer {} is {} mm high, more than the {max_height} mm the {} mm nozzle of \
                 printer `{}` can print (extruder.max_layer_height_mm)",
                layer.index,
                super::format::num(height, 4),
                printer.extruder.nozzle_diameter_mm,
                printer.name
            )));
        }
        if layer
            .paths
            .iter()
            .flatten()
            .any(|p| !p[0].is_finite() || !p[1].is_finite())
        {
            return Err(Error::usage(format!(
                "layer {} has a non-finite point",
                layer.index
            )));
        }
        heights.push(height);
        below = layer.z;
    }
    let top = below + printer.retraction.z_hop_mm;
    if top > printer.bed.max_z_mm {
        return Err(Error::usage(format!(
            "the print reaches z = {top} mm (with z-hop), above the {} mm printer `{}` can reach \
             (bed.max_z_mm)",
            printer.bed.max_z_mm, printer.name
        )));
    }
    let has_extrusion = paths.layers.iter().flat_map(|l| &l.paths).any(|path| {
        path.windows(2)
            .any(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) > 1e-9)
    });
    if !has_extrusion {
        return Err(Error::usage(
            "nothing to print: no layer has a path of positive length",
        ));
    }
    Ok(heights)
}

/// Picks the grid of copies (columns, rows) that fits the bed with the most room, or the
/// requested number of columns; refuses when nothing fits.
fn choose_grid(
    printer: &Printer,
    options: &GcodeOptions,
    plate_size: [f64; 2],
    skirt_margin: f64,
) -> Result<(u32, u32)> {
    let n = options.copies;
    let bed = [printer.bed.size_x_mm, printer.bed.size_y_mm];
    let footprint = |columns: u32| {
        let rows = n.div_ceil(columns);
        let extent = |count: u32, size: f64| {
            f64::from(count) * size
                + f64::from(count - 1) * options.copy_gap_mm
                + 2.0 * skirt_margin
        };
        (
            rows,
            [extent(columns, plate_size[0]), extent(rows, plate_size[1])],
        )
    };
    let candidates: Vec<u32> = match options.columns {
        Some(c) => vec![c],
        None => (1..=n).collect(),
    };
    // Fill ratio: the fraction of the bed's tighter axis the grid uses.
    let ratio = |fp: [f64; 2]| (fp[0] / bed[0]).max(fp[1] / bed[1]);
    let mut best_fit: Option<(f64, u32, u32)> = None;
    let mut least_bad: Option<(f64, u32, u32, [f64; 2])> = None;
    for columns in candidates {
        let (rows, fp) = footprint(columns);
        let r = ratio(fp);
        let fits = fp[0] <= bed[0] + BED_TOLERANCE_MM && fp[1] <= bed[1] + BED_TOLERANCE_MM;
        if fits && best_fit.is_none_or(|(best, _, _)| r < best) {
            best_fit = Some((r, columns, rows));
        }
        if least_bad.is_none_or(|(best, ..)| r < best) {
            least_bad = Some((r, columns, rows, fp));
        }
    }
    if let Some((_, columns, rows)) = best_fit {
        return Ok((columns, rows));
    }
    let Some((_, columns, rows, fp)) = least_bad else {
        return Err(Error::usage("--copies must be at least 1"));
    };
    let needs = format!(
        "{} × {} mm",
        super::format::num(fp[0], 1),
        super::format::num(fp[1], 1)
    );
    let bed_text = format!(
        "the {} × {} mm bed of printer `{}`",
        super::format::num(bed[0], 1),
        super::format::num(bed[1], 1),
        printer.name
    );
    let plate_text = format!(
        "{} × {} mm",
        super::format::num(plate_size[0], 1),
        super::format::num(plate_size[1], 1)
    );
    Err(Error::usage(if n == 1 {
        format!(
            "the plate ({plate_text}, {needs} with its skirt) does not fit on {bed_text}; \
             a path would be outside the bed"
        )
    } else {
        format!(
            "{n} copies of the {plate_text} plate do not fit on {bed_text}: the best grid, \
             {columns} × {rows}, needs {needs} with the skirt; ask for fewer copies"
        )
    }))
}

/// Refuses any point outside the bed; returns the bounding box of everything printed.
fn check_on_bed(layers: &[PlannedLayer], printer: &Printer) -> Result<BoundingBox> {
    let (sx, sy) = (printer.bed.size_x_mm, printer.bed.size_y_mm);
    let (lo, hi) = match printer.bed.origin {
        BedOrigin::Corner => ([0.0, 0.0], [sx, sy]),
        BedOrigin::Center => ([-0.5 * sx, -0.5 * sy], [0.5 * sx, 0.5 * sy]),
    };
    for layer in layers {
        for p in layer.skirt.iter().chain(&layer.paths).flatten() {
            let inside = (0..2)
                .all(|k| p[k] >= lo[k] - BED_TOLERANCE_MM && p[k] <= hi[k] + BED_TOLERANCE_MM);
            if !inside {
                return Err(Error::usage(format!(
                    "layer {}: point ({}, {}) is outside the bed of printer `{}` \
                     (X {}..{}, Y {}..{} mm)",
                    layer.index,
                    super::format::num(p[0], 3),
                    super::format::num(p[1], 3),
                    printer.name,
                    lo[0],
                    hi[0],
                    lo[1],
                    hi[1]
                )));
            }
        }
    }
    BoundingBox::of_points(
        layers
            .iter()
            .flat_map(|l| l.skirt.iter().chain(&l.paths).flatten()),
    )
    .ok_or_else(|| Error::usage("nothing to print: the layers have no paths"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::PathLayer;
    use crate::profiles::{load_material, load_printer};

    fn plate(width: f64, depth: f64) -> (PathsFile, Vec<[f64; 2]>) {
        let outline = vec![[0.0, 0.0], [width, 0.0], [width, depth], [0.0, depth]];
        let paths = PathsFile {
            layers: vec![PathLayer {
                index: 1,
                z: 0.08,
                paths: vec![vec![[1.0, 1.0], [width - 1.0, 1.0]]],
            }],
        };
        (paths, outline)
    }

    fn plan(width: f64, depth: f64, copies: u32, printer: &str) -> Result<(PrintPlan, Placement)> {
        let (paths, outline) = plate(width, depth);
        let options = GcodeOptions {
            copies,
            ..GcodeOptions::default()
        };
        plan_print(
            &paths,
            &outline,
            &load_printer(printer).unwrap(),
            &load_material("polymax-pla-grey").unwrap(),
            &options,
        )
    }

    #[test]
    fn grid_uses_the_room_the_bed_has() {
        // 100 × 20 mm plates on a 300 × 300 mm bed: stacked in one column, since two
        // columns would fill 71 % of the bed's width.
        let (_, placement) = plan(100.0, 20.0, 3, "cr10s-pro").unwrap();
        assert_eq!((placement.columns, placement.rows), (1, 3));
        // Square plates: a square grid.
        let (_, placement) = plan(50.0, 50.0, 4, "cr10s-pro").unwrap();
        assert_eq!((placement.columns, placement.rows), (2, 2));
        // Five copies leave a partial last row, still inside the bed.
        let (plan5, placement) = plan(50.0, 50.0, 5, "cr10s-pro").unwrap();
        assert_eq!(placement.copy_centers_mm.len(), 5);
        assert_eq!(plan5.layers[0].paths.len(), 5);
        assert!(placement.print_area.min[0] >= 0.0 && placement.print_area.max[1] <= 300.0);
    }

    #[test]
    fn skirt_loops_sit_at_their_distances_outermost_first() {
        let (plan, placement) = plan(20.0, 10.0, 1, "cr10s-pro").unwrap();
        let skirt = &plan.layers[0].skirt;
        assert_eq!(skirt.len(), 3);
        let widths: Vec<f64> = skirt
            .iter()
            .map(|l| BoundingBox::of_points(l).unwrap().size()[0])
            .collect();
        // 3, 3.4 and 3.8 mm around the 20 mm wide plate, outermost first.
        for (w, d) in widths.iter().zip([3.8, 3.4, 3.0]) {
            assert!((w - (20.0 + 2.0 * d)).abs() < 1e-9, "{widths:?}");
        }
        assert!((placement.print_area.size()[0] - 27.6).abs() < 1e-9);
        // The plate is centred on the bed.
        assert_eq!(placement.copy_centers_mm, vec![[150.0, 150.0]]);
        let c = placement.print_area.center();
        assert!((c[0] - 150.0).abs() < 1e-9 && (c[1] - 150.0).abs() < 1e-9);
    }

    #[test]
    fn a_plate_exactly_as_wide_as_the_bed_fits_only_without_skirt_margin() {
        // The Ender-3 bed is 220 mm: 212.4 mm + 2 × 3.8 mm of skirt fits exactly.
        assert!(plan(212.4, 10.0, 1, "ender3").is_ok());
        let err = plan(212.5, 10.0, 1, "ender3").unwrap_err();
        assert!(err.to_string().contains("does not fit"), "{err}");
    }
}
