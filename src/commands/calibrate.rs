//! `shrink-morph calibrate print` (test bars and their measurement sheet) and
//! `shrink-morph calibrate fit` (measurements in, material profile out).

use super::args::{CalibrateFitArgs, CalibratePrintArgs};
use shrink_morph::calibrate::{self, CalibrationRequest};
use shrink_morph::formats::write_atomic;
use shrink_morph::gcode::format::{duration, num};
use shrink_morph::profiles::{load_material, load_printer};
use shrink_morph::{Error, Result};
use std::path::PathBuf;

/// First line of every measurement sheet, which tells an unfilled sheet from other input.
const SHEET_MARK: &str = "written by `shrink-morph calibrate print`";

/// Where the sheet goes by default: `<stem>.sheet.toml` next to the G-code.
pub fn default_sheet_path(gcode: &std::path::Path) -> PathBuf {
    gcode.with_extension("sheet.toml")
}

/// Writes the calibration bars' G-code and their measurement sheet. Every check runs
/// before anything is written; each file is written atomically.
pub fn print(args: &CalibratePrintArgs, quiet: bool) -> Result<()> {
    let printer = load_printer(&args.profiles.printer)?;
    let material = load_material(&args.profiles.material)?;
    let sheet_path = args
        .sheet
        .clone()
        .unwrap_or_else(|| default_sheet_path(&args.output));
    if sheet_path == args.output {
        return Err(Error::usage(
            "--sheet must not be the G-code file given with -o",
        ));
    }
    let request = CalibrationRequest {
        bars: args.bars,
        layer_heights_mm: args.layer_heights.clone(),
        temperatures_c: args.temperatures.clone(),
        length_mm: args.length,
        width_mm: args.width,
        thickness_mm: args.thickness,
        gap_mm: args.gap,
        notches: !args.no_notches,
        printer_profile: args.profiles.printer.clone(),
        material_profile: args.profiles.material.clone(),
        gcode_name: args.output.file_name().map_or_else(
            || args.output.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        ),
    };
    let print = calibrate::calibration_print(&request, &printer, &material)?;
    write_atomic(&args.output, |w| w.write_all(print.gcode.as_bytes()))?;
    write_atomic(&sheet_path, |w| w.write_all(print.sheet.as_bytes()))?;
    if !quiet {
        for bar in &print.bars {
            eprintln!("{}", bar.label());
        }
        eprintln!(
            "{} bar{}, {} m of filament, about {} → {}; measure into {}",
            print.bars.len(),
            if print.bars.len() == 1 { "" } else { "s" },
            num(print.filament_mm / 1000.0, 2),
            duration(print.print_time_s),
            args.output.display(),
            sheet_path.display()
        );
    }
    Ok(())
}

/// Fits a material from the measurements file and writes it as a profile.
pub fn fit(args: &CalibrateFitArgs, quiet: bool) -> Result<()> {
    let measurements = calibrate::read_measurements(&args.measurements).map_err(|e| {
        // A sheet from `calibrate print` whose measured values are still commented out.
        let unfilled = matches!(&e, Error::Input { message, .. } if message.contains("missing field"))
            && std::fs::read_to_string(&args.measurements)
                .is_ok_and(|text| text.lines().next().is_some_and(|l| l.contains(SHEET_MARK)));
        match e {
            Error::Input { path, message } if unfilled => Error::Input {
                path,
                message: format!(
                    "{message}: this measurement sheet is not filled in yet; uncomment and fill \
                     in the measured (*_after_mm and curvature) values of every [[sample]]"
                ),
            },
            other => other,
        }
    })?;
    let outcome = calibrate::fit_material(&measurements, &args.measurements)?;
    for warning in &outcome.warnings {
        eprintln!("warning: {}: {warning}", args.measurements.display());
    }
    write_atomic(&args.output, |w| w.write_all(outcome.toml.as_bytes()))?;
    if !quiet {
        let s = &outcome.material.shrinkage;
        eprintln!(
            "fitted λ1 = {:.4}, λ2 = {:.4}, λ3 = {:.4}, Δλ = {:.5} → {}",
            s.lambda1,
            s.lambda2,
            s.lambda3,
            s.delta_lambda,
            args.output.display()
        );
    }
    Ok(())
}
