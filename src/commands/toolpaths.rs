//! `shrink-morph toolpaths`: plugins → ordered paths → G-code (METHOD.md §6–8) for a plate
//! file, through [`shrink_morph::design::write_print_files`].

use super::args::plugin_search_path;
use super::args::{PathArgs, ToolpathsArgs};
use crate::commands::progress::Progress;
use shrink_morph::design::{write_print_files, PrintFiles, PrintJob, PrintProfiles};
use shrink_morph::formats::{PlateFile, Report};
use shrink_morph::plugin_host::PluginRegistry;
use shrink_morph::profiles::{load_material, load_printer, GcodeFormat, Material};
use shrink_morph::toolpaths;
use shrink_morph::Result;

/// Runs the trajectory and ordering plugins of `path_args` on `plate`: the ordered layers
/// in plate coordinates, with their timings in `report`.
fn generate_paths(
    plate: &PlateFile,
    material: &Material,
    path_args: &PathArgs,
    report: &mut Report,
    progress: Progress,
) -> Result<shrink_morph::formats::PathsFile> {
    let registry = PluginRegistry::discover(&path_args.plugin_dirs, &plugin_search_path())?;
    let trajectory = registry.trajectory(&path_args.trajectory)?;
    let ordering = registry.ordering(&path_args.ordering)?;
    let bar = progress.bar("toolpaths", u64::from(material.print.layers));
    let result = toolpaths::generate(plate, material, &trajectory, &ordering, |_| bar.inc(1))?;
    bar.finish_and_clear();
    report.timings_s.trajectories = result.trajectory_s;
    report.timings_s.ordering = result.ordering_s;
    Ok(result.paths)
}

/// Runs `toolpaths`.
pub fn run(args: &ToolpathsArgs, quiet: bool) -> Result<()> {
    let printer = load_printer(&args.profiles.printer)?;
    let material = load_material(&args.profiles.material)?;
    let plate = PlateFile::read(&args.plate)?;
    let mut report = Report::default();
    let model = args
        .plate
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let profiles = PrintProfiles {
        printer: &printer,
        material: &material,
        printer_name: &args.profiles.printer,
        material_name: &args.profiles.material,
    };
    let files = PrintFiles {
        gcode: &args.output,
        paths_json: args.paths_out.as_deref(),
        pictures_dir: None,
        format: args.gcode_format.map(GcodeFormat::from),
        binary_copy: None,
    };
    let paths = generate_paths(
        &plate,
        &material,
        &args.paths,
        &mut report,
        Progress::new(quiet),
    )?;
    let job = PrintJob {
        paths: &paths,
        plate: &plate,
        copies: args.paths.copies,
        model_name: &model,
    };
    write_print_files(&job, &profiles, &files, &mut report)?;
    if !quiet {
        eprintln!(
            "{} layers, {:.0} mm of filament ({:.1} g), about {:.0} min → {}",
            report.layers.len(),
            report.filament_mm,
            report.filament_g,
            report.print_time_s / 60.0,
            args.output.display()
        );
    }
    Ok(())
}
