//! `shrink-morph post-process`: what a slicer runs as a post-processing script (CONTRACT.md;
//! the stage is [`shrink_morph::slicer`]). Reads the slicer's file and settings, designs the plate
//! for the target, and rewrites the file in place with the plate's layers — atomically, and
//! only once everything succeeded, so a failure leaves the slicer's file byte-identical.
//! Binary G-code goes through the same text stage and is written back as binary G-code.

use super::args::{LayerCount, PostProcessArgs};
use super::cache::DesignCache;
use super::design::CliObserver;
use crate::commands::progress::Progress;
use shrink_morph::bgcode::{self, BinaryGcode, GcodeEncoding};
use shrink_morph::design;
use shrink_morph::formats::Report;
use shrink_morph::gcode::GcodeOptions;
use shrink_morph::profiles::load_printer;
use shrink_morph::slicer::Prepared;
use shrink_morph::{Error, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Runs `post-process`.
pub fn run(args: &PostProcessArgs, quiet: bool) -> Result<()> {
    if args.options.layers == Some(LayerCount::Auto) {
        return Err(Error::usage(
            "--layers auto is for `design`; in post-process the slicer's settings give the layers",
        ));
    }
    let started = Instant::now();
    let gcode_path = &args.gcode;
    let bytes = std::fs::read(gcode_path).map_err(|e| Error::io(gcode_path, &e))?;
    let (text, binary) = read_slicer_file(gcode_path, bytes)?;
    let printer = load_printer(&args.options.profiles.printer)?;
    let material =
        design::material_with_layers(&args.options.profiles.material, args.options.fixed_layers())?;
    let env: Vec<(String, String)> = std::env::vars()
        .filter(|(k, _)| k.starts_with("SLIC3R_"))
        .collect();
    let prepared = Prepared::new(gcode_path, &text, &env, printer, material)?;
    let target = resolve_target(args, &prepared)?;
    let config = args.options.checked_config()?;
    // Unknown plugins fail before minutes of computation.
    let registry = shrink_morph::plugin_host::PluginRegistry::discover(
        &config.paths.plugin_dirs,
        &config.paths.plugin_search_path,
    )?;
    registry.trajectory(&config.paths.trajectory)?;
    registry.ordering(&config.paths.ordering)?;

    let observer = CliObserver::new(Progress::new(quiet));
    let material = &prepared.setup.material;
    // Slicers post-process every export: reuse a design computed before for the same input.
    let cache = (!args.no_cache).then(DesignCache::locate).flatten();
    let target_bytes = std::fs::read(&target).map_err(|e| Error::io(&target, &e))?;
    let key = DesignCache::key(&target_bytes, &args.options, material);
    let cached = cache.as_ref().and_then(|c| c.load(&key));
    let from_cache = cached.is_some();
    let mut design = match cached {
        Some(d) => d,
        None => {
            let mut d = design::compute(&target, &config, material, &observer)?;
            d.report.convergence = observer.take_convergence();
            if let Some(c) = &cache {
                c.store(&key, &d);
            }
            d
        }
    };
    design.report.invocation = Some(super::report::invocation(&args.options));
    let paths = design::print_paths(&mut design, material, &config, &observer)?;
    let model = target
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let options = GcodeOptions {
        copies: args.options.paths.copies,
        model_name: model.clone(),
        printer_profile: args.options.profiles.printer.clone(),
        material_profile: args.options.profiles.material.clone(),
        ..GcodeOptions::default()
    };
    let notes = header_notes(args, &target, material, &design.report, from_cache);
    let t = Instant::now();
    let rewritten = prepared.rewrite(&paths, &design.plate.vertices, &options, &notes)?;
    design.report.timings_s.gcode = t.elapsed().as_secs_f64();
    apply_stats(&mut design.report, &rewritten);
    let new_file = encode_like(gcode_path, binary.as_ref(), &rewritten.text)?;
    design.report.timings_s.total = started.elapsed().as_secs_f64();
    // The design files first: if they cannot be written, the slicer's file stays as it was.
    if let Some(dir) = &args.out_dir {
        design::write_outputs(dir, &design)?;
        shrink_morph::formats::write_json(&dir.join("paths.json"), &paths)?;
        super::report::write_design_report(dir, &design, &paths)?;
    }
    shrink_morph::formats::rewrite_in_place(gcode_path, &new_file)?;
    for w in &rewritten.warnings {
        eprintln!("warning: {w}");
    }
    if !quiet {
        let printed = design
            .report
            .distance_as_printed
            .as_ref()
            .unwrap_or(&design.report.distance_optimized);
        eprintln!(
            "{}: {} layers of the morphing plate from {} ({:.2} % avg / {:.2} % max predicted distance as printed), {:.0} mm of filament, about {:.0} min, in {:.1} s",
            gcode_path.display(),
            rewritten.stats.layers,
            model,
            printed.avg_pct,
            printed.max_pct,
            rewritten.stats.filament_mm,
            rewritten.stats.print_time_s / 60.0,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The lines `post-process` adds to the file's header: the target, the profiles and the
/// predicted distances.
fn header_notes(
    args: &PostProcessArgs,
    target: &Path,
    material: &shrink_morph::profiles::Material,
    r: &Report,
    from_cache: bool,
) -> Vec<String> {
    let mut notes = vec![
        format!(
            "target {} at width {} mm{}",
            target.display(),
            args.options.width,
            if from_cache {
                " (design from the cache)"
            } else {
                ""
            }
        ),
        format!(
            "material `{}` ({}), printer profile `{}` under the slicer's settings",
            args.options.profiles.material, material.name, args.options.profiles.printer
        ),
        format!(
            "predicted distance to the target: {:.2} % avg, {:.2} % max of the bbox diagonal",
            r.distance_optimized.avg_pct, r.distance_optimized.max_pct
        ),
    ];
    if let (Some(d), Some(a)) = (&r.distance_as_printed, &r.as_printed) {
        notes.push(format!(
            "predicted distance as printed (layers along the printed curves): {:.2} % avg, {:.2} % max (trace {} of {} kept)",
            d.avg_pct,
            d.max_pct,
            a.chosen_trace + 1,
            a.traces.len()
        ));
    }
    if let Some(rb) = &r.robustness {
        notes.push(format!(
            "robustness (90th percentile of {} draws, {:.0}° direction noise, ±{:.0} % λ): {:.2} % avg, {:.2} % max",
            rb.draws, rb.direction_noise_deg, rb.lambda_scatter_pct, rb.p90.avg_pct, rb.p90.max_pct
        ));
    }
    notes
}

/// The slicer's file as text: binary G-code (PrusaSlicer 2.7+) as Prusa's decoder shows it,
/// with the decoded file to write the result back in the same form; anything else as UTF-8.
fn read_slicer_file(path: &Path, bytes: Vec<u8>) -> Result<(String, Option<BinaryGcode>)> {
    if !bgcode::is_binary(&bytes) {
        let text = String::from_utf8(bytes)
            .map_err(|_| Error::input(path, "not a G-code text file (not UTF-8)"))?;
        return Ok((text, None));
    }
    let binary = BinaryGcode::read(&bytes).map_err(|e| Error::input(path, e.to_string()))?;
    if binary.gcode_layout.encoding == GcodeEncoding::MeatPack {
        // Plain MeatPack drops every comment, and with them the layer markers.
        return Err(Error::input(
            path,
            "binary G-code packed with MeatPack without comments: the slicer's layer markers are gone (write it with comments, PrusaSlicer's default, or as text)",
        ));
    }
    Ok((binary.to_ascii(), Some(binary)))
}

/// The bytes to write: `text` itself, or for a binary input the binary file with the
/// rewritten G-code and statistics and the input's block settings.
fn encode_like(path: &Path, binary: Option<&BinaryGcode>, text: &str) -> Result<Vec<u8>> {
    let Some(binary) = binary else {
        return Ok(text.as_bytes().to_vec());
    };
    binary
        .with_ascii(text)
        .and_then(|b| b.to_bytes())
        .map_err(|e| Error::input(path, e.to_string()))
}

fn apply_stats(report: &mut Report, rewritten: &shrink_morph::slicer::Rewritten) {
    report.filament_mm = rewritten.stats.filament_mm;
    report.filament_g = rewritten.stats.filament_g;
    report.print_time_s = rewritten.stats.print_time_s;
}

/// `--target`, else the `; shrink-morph target = …` line of the start G-code; a relative
/// path from that line is looked up from the working directory, then next to the G-code.
fn resolve_target(args: &PostProcessArgs, prepared: &Prepared) -> Result<PathBuf> {
    if let Some(t) = &args.target {
        return Ok(t.clone());
    }
    let named = prepared.target_from_gcode().map(expand_home).ok_or_else(|| {
        Error::input(
            &args.gcode,
            "no target: give --target TARGET or put `; shrink-morph target = /path/to/shell.obj` in the slicer's start G-code",
        )
    })?;
    if named.is_absolute() || named.exists() {
        return Ok(named);
    }
    let beside = args.gcode.parent().unwrap_or(Path::new(".")).join(&named);
    if beside.exists() {
        return Ok(beside);
    }
    Ok(named)
}

/// `~/x` → `$HOME/x`; anything else unchanged.
fn expand_home(path: PathBuf) -> PathBuf {
    match (
        path.to_str().and_then(|p| p.strip_prefix("~/")),
        std::env::var_os("HOME"),
    ) {
        (Some(rest), Some(home)) => PathBuf::from(home).join(rest),
        _ => path,
    }
}
