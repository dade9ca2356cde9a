//! The path correction of `design` (`as_printed::follow_field`) on saved design directories
//! (`plate.json`, `target.obj`), with its settings from the command line: every trace's
//! as-printed distance and mean turn, the chosen one, and the robustness draws.
//!
//! Run: `cargo run --release --example printed_loop -- [--corrections N] [--gain G]
//! [--patience P] [--no-robustness] [--noise DEG]
//! [--lambda-scatter FRACTION] [--save] DIR [DIR ...]`. `--save` writes the kept
//! trace's ordered paths to `DIR/paths_corrected.json` (for `examples/path_quality.rs`).

use std::path::Path;
use std::time::Instant;

use shrink_morph::as_printed::{self, AsPrintedOptions, FollowInputs, FollowOptions};
use shrink_morph::formats::PlateFile;
use shrink_morph::mesh::read_obj;
use shrink_morph::plugin_host::PluginRegistry;
use shrink_morph::profiles::load_material;

/// What to run on each directory.
struct Settings {
    follow: FollowOptions,
    printed: AsPrintedOptions,
    save: bool,
}

fn run(dir: &Path, settings: &Settings) -> shrink_morph::Result<()> {
    let (follow, printed) = (&settings.follow, &settings.printed);
    let plate = PlateFile::read(&dir.join("plate.json"))?;
    let target = read_obj(&dir.join("target.obj"))?;
    let material = match &plate.material {
        Some(m) => m.clone(),
        None => load_material("polymax-pla-grey")?,
    };
    let registry = PluginRegistry::builtins_only();
    let trajectory = registry.trajectory("stripes")?;
    let ordering = registry.ordering("2opt")?;
    let started = Instant::now();
    let inputs = FollowInputs {
        target: &target,
        plate: &plate,
        material: &material,
        trajectory: &trajectory,
        ordering: &ordering,
    };
    let mut round = 0;
    let followed = as_printed::follow_field(&inputs, printed, follow, |t| {
        println!(
            "{}: trace {round}: as printed {:.3} / {:.3} %, mean turn {:.3}°",
            dir.display(),
            t.distance.avg_pct,
            t.distance.max_pct,
            t.mean_turn_deg
        );
        round += 1;
    })?;
    let p = &followed.printed;
    let robust = p.robustness.as_ref().map_or(String::new(), |r| {
        format!(", robust p90 {:.3} / {:.3} %", r.p90.avg_pct, r.p90.max_pct)
    });
    println!(
        "{}: chosen trace {}: {:.3} / {:.3} %{robust}; {:.1} s (trajectories {:.1} s, ordering {:.1} s)",
        dir.display(),
        followed.chosen,
        p.distance.avg_pct,
        p.distance.max_pct,
        started.elapsed().as_secs_f64(),
        followed.toolpaths.trajectory_s,
        followed.toolpaths.ordering_s
    );
    if settings.save {
        shrink_morph::formats::write_json(
            &dir.join("paths_corrected.json"),
            &followed.toolpaths.paths,
        )?;
    }
    Ok(())
}

fn main() {
    let mut settings = Settings {
        follow: FollowOptions::default(),
        printed: AsPrintedOptions::default(),
        save: false,
    };
    let mut dirs = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || {
            args.next()
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or_else(|| {
                    eprintln!("error: {a} takes a number");
                    std::process::exit(2)
                })
        };
        match a.as_str() {
            "--corrections" => settings.follow.max_corrections = value() as usize,
            "--gain" => settings.follow.gain = value(),
            "--patience" => settings.follow.patience = value() as usize,
            "--no-robustness" => settings.printed.robustness = None,
            "--noise" => {
                let v = value();
                if let Some(r) = settings.printed.robustness.as_mut() {
                    r.direction_noise_deg = v;
                }
            }
            "--lambda-scatter" => {
                let v = value();
                if let Some(r) = settings.printed.robustness.as_mut() {
                    r.lambda_scatter = v;
                }
            }
            "--save" => settings.save = true,
            _ => dirs.push(a),
        }
    }
    for dir in &dirs {
        if let Err(e) = run(Path::new(dir), &settings) {
            eprintln!("error: {dir}: {e}");
            std::process::exit(2);
        }
    }
}
