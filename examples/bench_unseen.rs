//! Accuracy of `design` on target surfaces nobody tuned for (issue 10, item 4): smooth caps,
//! saddles and bumps of several depths, generated analytically, with the default settings
//! (100 mm plate, wD 0). For each: faces, phase times, the distance before and after the θ2
//! optimization, and the written plate re-simulated from the target (the figure that must be
//! at most 0.5 % average and 3 % maximum of the bounding-box diagonal).
//!
//! Run: `cargo run --release --example bench_unseen [--variants] [NAME ...]` (default: all
//! of the main set). `--variants` runs instead the same kinds of surface at other depths and
//! mesh resolutions, which show how far the default settings carry beyond the main set.

#[path = "bench_common/mod.rs"]
mod bench_common;
use bench_common::{as_printed_text, distances_text, resimulated_distance};

use shrink_morph::design::{compute, material_with_layers, Silent};
use shrink_morph::mesh::{shapes, write_obj, TriMesh};

/// The 100 mm wide surfaces, from their analytic definitions (fixed, valid parameters).
fn cap(height_mm: f64, rings: usize) -> TriMesh {
    shapes::spherical_cap_with_width(100.0, height_mm, rings).expect("valid cap")
}

fn saddle(amplitude_mm: f64, cells: usize) -> TriMesh {
    shapes::saddle(100.0, amplitude_mm, cells).expect("valid saddle")
}

fn bump(height_mm: f64, spread_mm: f64, rings: usize) -> TriMesh {
    shapes::bump(100.0, height_mm, spread_mm, rings).expect("valid bump")
}

/// The main set: caps, saddles and bumps of several depths.
fn surfaces() -> Vec<(&'static str, TriMesh)> {
    vec![
        ("cap-100x10", cap(10.0, 16)),
        ("cap-100x20", cap(20.0, 16)),
        ("cap-100x30", cap(30.0, 16)),
        ("saddle-100x8", saddle(8.0, 24)),
        ("saddle-100x15", saddle(15.0, 24)),
        ("saddle-100x20", saddle(20.0, 24)),
        ("bump-100x10", bump(10.0, 20.0, 16)),
        ("bump-100x15", bump(15.0, 18.0, 16)),
    ]
}

/// Neighbours of the main set: the shallow end (where a 10-layer plate's curl along its
/// paths is much tighter than the target) and other ring or cell counts of the same surfaces.
fn variants() -> Vec<(&'static str, TriMesh)> {
    vec![
        ("cap-100x6", cap(6.0, 16)),
        ("cap-100x8", cap(8.0, 16)),
        ("cap-100x12", cap(12.0, 16)),
        ("cap-100x10-r8", cap(10.0, 8)),
        ("cap-100x10-r12", cap(10.0, 12)),
        ("cap-100x10-r24", cap(10.0, 24)),
        ("saddle-100x8-c16", saddle(8.0, 16)),
        ("saddle-100x15-c32", saddle(15.0, 32)),
        ("bump-100x10-r24", bump(10.0, 20.0, 24)),
    ]
}

fn main() {
    // As the command line runs: on a worker thread of the pool (see `on_pool_thread`).
    shrink_morph::on_pool_thread(run);
}

fn run() {
    let mut wanted: Vec<String> = std::env::args().skip(1).collect();
    let set = if let Some(at) = wanted.iter().position(|a| a == "--variants") {
        wanted.remove(at);
        variants()
    } else {
        surfaces()
    };
    let dir = std::env::temp_dir().join(format!("shrink-morph-unseen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let mut worst = (0.0f64, 0.0f64);
    for (name, mesh) in set {
        if !wanted.is_empty() && !wanted.iter().any(|w| w == name) {
            continue;
        }
        let path = dir.join(format!("{name}.obj"));
        write_obj(&path, &mesh).expect("write the target");
        // BENCH_LAYERS=20 (or auto) measures another plate thickness than the material's;
        // BENCH_ARGS="--theta2-limit 1.5 ..." passes further design options.
        let mut flags = std::env::var("BENCH_ARGS").unwrap_or_default();
        let layers = std::env::var("BENCH_LAYERS").unwrap_or_default();
        if !layers.is_empty() {
            flags.push_str(&format!(" --layers {layers}"));
        }
        let config = bench_common::config_from_flags(&flags);
        let material = material_with_layers(
            shrink_morph::profiles::DEFAULT_MATERIAL,
            config.layers.fixed(),
        )
        .expect("the default material loads");
        match compute(&path, &config, &material, &Silent) {
            Ok(mut d) => {
                let printed = as_printed_text(&mut d, &material, &config);
                let r = &d.report;
                let check = resimulated_distance(&d, &material, &path);
                let verdict = match &check {
                    Ok(r) => {
                        let c = &r.distance;
                        worst = (worst.0.max(c.avg_pct), worst.1.max(c.max_pct));
                        let pass = c.avg_pct <= 0.5 && c.max_pct <= 3.0 && r.stable;
                        format!(
                            "{} {}",
                            r.text(),
                            if pass {
                                "ok"
                            } else {
                                "MISSES (0.5 / 3 %, stable)"
                            }
                        )
                    }
                    Err(e) => format!("failed: {e}"),
                };
                let layers = d.plate.material.as_ref().map_or(0, |m| m.print.layers);
                println!(
                    "{name:17} {:5} faces, {layers} layers | flatten {:.2} s, simulate {:.2} s, optimize {:.2} s ({} GN) | {} | max |θ2| {:.2} rad | re-simulated {verdict} | {printed}",
                    r.faces,
                    r.timings_s.parameterization,
                    r.timings_s.simulation,
                    r.timings_s.optimization,
                    r.iterations.gauss_newton,
                    distances_text(r),
                    r.theta2_max_rad,
                );
            }
            Err(e) => println!("{name:17} error: {e}"),
        }
    }
    println!(
        "worst re-simulated: {:.3} % avg, {:.3} % max",
        worst.0, worst.1
    );
    // Best effort: the targets are scratch files.
    let _ = std::fs::remove_dir_all(&dir);
}
