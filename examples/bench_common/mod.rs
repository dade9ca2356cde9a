//! What the benchmark examples share: the paper's models with the settings of the issues'
//! reference runs, the reference implementation's timings on this machine, and peak memory.
//! The paper's meshes are found as the tests find them (`SHRINK_MORPH_PAPER_MESHES`).
//!
//! Each example uses part of this module.
#![allow(dead_code)]

use shrink_morph::design::{Design, DesignConfig};
use std::path::PathBuf;

/// A benchmark model: its target file and design settings.
pub struct BenchModel {
    /// Target mesh.
    pub path: PathBuf,
    /// Design settings (width, wD, min-faces as in the reference runs).
    pub config: DesignConfig,
    /// Reference C++ on this 2-core machine: (flattening, initial simulation) seconds.
    pub reference_s: (f64, f64),
}

/// The command line's flag definitions and their mapping to settings (a module of the
/// binary, not of the library), so `BENCH_ARGS` mean what they mean to `shrink-morph`.
#[path = "../../src/commands/args.rs"]
mod args;

include!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/common/paper_meshes.rs"
));

/// The model called `name` (saddle, beetle, face, top, hat, hemisphere, hemisphere-big and
/// beetle-8448 (the paper's Table 1 meshes for those two), or cap: the bundled
/// `examples/meshes/cap.obj` with default settings).
pub fn bench_model(name: &str) -> Option<BenchModel> {
    // (file, width, wD, min faces, reference flattening s, reference initial simulation s).
    let (file, width, wd, min_faces, reference_s) = match name {
        "saddle" => ("saddle.obj", 100.0, 0.0, 2048, (0.10, 2.5)),
        "beetle" => ("beetle.obj", 200.0, 0.0, 2112, (1.24, 4.8)),
        "face" => ("face.obj", 200.0, 0.1, 3996, (7.1, 17.4)),
        "top" => ("top.obj", 250.0, 0.0, 3584, (1.43, 23.3)),
        "hat" => ("hat.obj", 100.0, 0.1, 11008, (18.2, 31.6)),
        "hemisphere" => ("hemisphere.obj", 150.0, 0.1, 3248, (4.15, 8.5)),
        // The paper's Table 1 settings where they differ from the reference runs above
        // (no reference timings on this machine).
        "hemisphere-big" => (
            "hemisphere-big.obj",
            150.0,
            0.1,
            17152,
            (f64::NAN, f64::NAN),
        ),
        "beetle-8448" => ("beetle.obj", 200.0, 0.0, 8448, (f64::NAN, f64::NAN)),
        "cap" => ("cap.obj", 100.0, 0.0, 1000, (f64::NAN, f64::NAN)),
        _ => return None,
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let path = if name == "cap" {
        root.join("examples/meshes").join(file)
    } else {
        // Without the paper's meshes the path names a missing file, and the run says so.
        paper_meshes_dir().unwrap_or_default().join(file)
    };
    let mut config = DesignConfig {
        width_mm: width,
        smoothing: wd,
        min_faces,
        ..DesignConfig::default()
    };
    // BENCH_W=0.01 measures another θ2 regularization weight than the default.
    if let Ok(w) = std::env::var("BENCH_W") {
        config.theta2_regularization = Some(w.parse().expect("BENCH_W is a number"));
    }
    // BENCH_LIMIT=1.5 measures another θ2 limit (radians).
    if let Ok(limit) = std::env::var("BENCH_LIMIT") {
        config.theta2_limit_rad = limit.parse().expect("BENCH_LIMIT is a number");
    }
    Some(BenchModel {
        path,
        config,
        reference_s,
    })
}

/// Peak resident memory of this process so far (VmHWM, MiB; NaN where unavailable).
pub fn peak_memory_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kib| kib / 1024.0)
        .unwrap_or(f64::NAN)
}

/// The written plate re-simulated from the target positions, as `simulate PLATE --init
/// target.obj` does: the accuracy that counts.
pub struct Resimulated {
    /// Distance (avg, max % of the bbox diagonal).
    pub distance: shrink_morph::formats::report::Distance,
    /// The equilibrium is a strict minimum (`simulate` warns of a saddle otherwise).
    pub stable: bool,
}

impl Resimulated {
    /// `avg/max %`, and ` UNSTABLE` for a saddle.
    pub fn text(&self) -> String {
        format!(
            "{:.3}/{:.3} %{}",
            self.distance.avg_pct,
            self.distance.max_pct,
            if self.stable { "" } else { " UNSTABLE" }
        )
    }
}

/// [`Resimulated`] of a design.
pub fn resimulated_distance(
    design: &Design,
    material: &shrink_morph::profiles::Material,
    path: &std::path::Path,
) -> shrink_morph::Result<Resimulated> {
    use shrink_morph::simulate::{solve_equilibrium, NewtonOptions, ShellModel};
    // The plate's own material: `--layers auto` may have chosen another layer count.
    let material = design.plate.material.as_ref().unwrap_or(material);
    let model = ShellModel::from_plate(&design.plate, material, path)?;
    let eq = solve_equilibrium(
        &model,
        &design.plate.theta2,
        &design.target.positions,
        &NewtonOptions::default(),
    )?;
    Ok(Resimulated {
        distance: shrink_morph::formats::report::distances(&design.target, &eq.positions).1,
        stable: eq.stable,
    })
}

/// `θ2=0 avg/max % → avg/max %`: the distances of a design report.
pub fn distances_text(r: &shrink_morph::formats::Report) -> String {
    format!(
        "θ2=0 {:.2}/{:.2} % → {:.3}/{:.3} %",
        r.distance_initial.avg_pct,
        r.distance_initial.max_pct,
        r.distance_optimized.avg_pct,
        r.distance_optimized.max_pct
    )
}

/// Makes the design's toolpaths (its plugins, as `design` does) and predicts the plate as
/// printed along them, with the robustness draws: `as printed avg/max % (first trace →
/// chosen) | robust p90 avg/max %` and the seconds of paths, as-printed solves and draws.
pub fn as_printed_text(
    design: &mut Design,
    material: &shrink_morph::profiles::Material,
    config: &DesignConfig,
) -> String {
    let material = design
        .plate
        .material
        .clone()
        .unwrap_or_else(|| material.clone());
    if let Err(e) =
        shrink_morph::design::print_paths(design, &material, config, &shrink_morph::design::Silent)
    {
        return format!("paths and as printed failed: {e}");
    }
    let r = &design.report;
    let (Some(d), Some(robust), Some(details)) =
        (&r.distance_as_printed, &r.robustness, &r.as_printed)
    else {
        return "as printed: missing".into();
    };
    let first = details.traces.first().map_or(String::new(), |t| {
        format!("{:.3}/{:.3} % → ", t.distance.avg_pct, t.distance.max_pct)
    });
    format!(
        "as printed {first}{:.3}/{:.3} %{} (trace {} of {}, {} face-layers filled) | robust p90 {:.3}/{:.3} % | paths {:.2} s, as printed {:.2} s, draws {:.2} s",
        d.avg_pct,
        d.max_pct,
        if details.converged { "" } else { " UNCONVERGED" },
        details.chosen_trace + 1,
        details.traces.len(),
        details.faces_filled_from_nearest,
        robust.p90.avg_pct,
        robust.p90.max_pct,
        r.timings_s.trajectories + r.timings_s.ordering,
        r.timings_s.as_printed,
        r.timings_s.robustness
    )
}

/// The settings of `design` flags in the command line's words (`--layers auto
/// --theta2-limit 1.5`), as the command line maps them; exits on a flag it does not know.
pub fn config_from_flags(flags: &str) -> DesignConfig {
    let argv = ["shrink-morph", "design", "target.obj"]
        .into_iter()
        .chain(flags.split_whitespace());
    let cli = <args::Cli as clap::Parser>::parse_from(argv);
    let args::Command::Design(args) = cli.command else {
        unreachable!("the argument list is a design command")
    };
    args.options.config()
}
