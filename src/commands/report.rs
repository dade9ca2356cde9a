//! `shrink-morph report DIR`, and the `report.html` that `design` and `post-process --out-dir`
//! write: the page of [`shrink_morph::report`], titled with the design directory's name, and
//! the invocation that `report.json` records so the page can show how to reproduce it.

use super::args::{DesignOptions, ReportArgs};
use shrink_morph::design::Design;
use shrink_morph::formats::report::Invocation;
use shrink_morph::formats::PathsFile;
use shrink_morph::report::{self, DesignFiles, DesignView, REPORT_FILE};
use shrink_morph::Result;
use std::path::Path;

/// Runs `report`: reads the design in `args.dir` and writes its `report.html`; on any bad
/// or missing file nothing is written.
pub fn run(args: &ReportArgs, quiet: bool) -> Result<()> {
    let files = DesignFiles::read(&args.dir)?;
    let name = design_name(&args.dir);
    let path = args.dir.join(REPORT_FILE);
    report::write(&path, &files.view(&name))?;
    if !quiet {
        eprintln!("{}", path.display());
    }
    Ok(())
}

/// Writes `report.html` of `design` and its `paths` into `dir`, where its other files are.
pub fn write_design_report(dir: &Path, design: &Design, paths: &PathsFile) -> Result<()> {
    let name = design_name(dir);
    let view = DesignView {
        name: &name,
        target: &design.target,
        simulated: &design.simulated,
        simulated_initial: &design.simulated_initial,
        simulated_as_printed: design.simulated_as_printed.as_deref(),
        plate: &design.plate,
        paths,
        report: &design.report,
    };
    report::write(&dir.join(REPORT_FILE), &view)
}

/// This process's command line and version, and the profiles and plugins of `options`.
pub fn invocation(options: &DesignOptions) -> Invocation {
    Invocation {
        version: env!("CARGO_PKG_VERSION").to_string(),
        command_line: std::env::args_os()
            .map(|a| a.to_string_lossy().into_owned())
            .collect(),
        printer: options.profiles.printer.clone(),
        material: options.profiles.material.clone(),
        trajectory: options.paths.trajectory.clone(),
        ordering: options.paths.ordering.clone(),
    }
}

/// The page's title: the directory's own name (`cap.morph`), also for `.` or a trailing `/`.
fn design_name(dir: &Path) -> String {
    let named = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    named(dir)
        .or_else(|| dir.canonicalize().ok().as_deref().and_then(named))
        .unwrap_or_else(|| "design".to_string())
}
