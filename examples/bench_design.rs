//! Benchmark of `design` up to the plate: flattening, simulation with θ2 = 0 and θ2
//! optimization, per model, with the paper's settings (METHOD.md results table).
//!
//! `cargo run --release --example bench_design -- [MODEL ...]` with MODEL among saddle,
//! beetle, face, top, hat, hemisphere, hemisphere-big, beetle-8448 (the paper's Table 1 meshes
//! for those two), cap (the bundled `examples/meshes/cap.obj`, default
//! settings; default: saddle). Prints phase times, iteration counts, distances and peak
//! memory. The accuracy that counts is the last figure: the written plate re-simulated from
//! the target positions, as `simulate --init target.obj` does; then the paths are made and the
//! plate as printed along them is solved from the target, with its robustness draws (the
//! accuracy a maker gets).

#[path = "bench_common/mod.rs"]
mod bench_common;
use bench_common::{
    as_printed_text, bench_model, distances_text, peak_memory_mib, resimulated_distance,
};

use shrink_morph::design::{compute, material_with_layers, Silent};
use shrink_morph::profiles::DEFAULT_MATERIAL;

fn main() {
    // As the command line runs: on a worker thread of the pool (see `on_pool_thread`).
    shrink_morph::on_pool_thread(run);
}

fn run() {
    let models: Vec<String> = std::env::args().skip(1).collect();
    let models = if models.is_empty() {
        vec!["saddle".to_string()]
    } else {
        models
    };
    for name in models {
        let Some(bench_common::BenchModel {
            path,
            config,
            reference_s,
        }) = bench_model(&name)
        else {
            eprintln!("unknown model {name}");
            continue;
        };
        let material = material_with_layers(DEFAULT_MATERIAL, None).unwrap();
        match compute(&path, &config, &material, &Silent) {
            Ok(mut d) => {
                let started = std::time::Instant::now();
                let printed = as_printed_text(&mut d, &material, &config);
                let after_design_s = started.elapsed().as_secs_f64();
                let r = &d.report;
                let resimulated = resimulated_distance(&d, &material, &path);
                let check = match resimulated {
                    Ok(r) => r.text(),
                    Err(e) => format!("failed: {e}"),
                };
                let theta2_max = d.plate.theta2.iter().fold(0.0f64, |m, t| m.max(t.abs()));
                println!(
                    "{name}: {} faces | flatten {:.2} s{} | simulate {:.2} s ({} it{}) | optimize {:.2} s ({} GN) | {} | re-simulated from target {check} | max |θ2| {theta2_max:.2} rad | {printed} | design + paths + as printed {:.1} s | peak {:.0} MiB",
                    r.faces,
                    r.timings_s.parameterization,
                    speedup(reference_s.0, r.timings_s.parameterization)
                        .map(|t| format!(" ({t})"))
                        .unwrap_or_default(),
                    r.timings_s.simulation,
                    r.iterations.newton_initial,
                    speedup(reference_s.1, r.timings_s.simulation)
                        .map(|t| format!(", {t}"))
                        .unwrap_or_default(),
                    r.timings_s.optimization,
                    r.iterations.gauss_newton,
                    distances_text(r),
                    r.timings_s.total + after_design_s,
                    peak_memory_mib()
                );
            }
            Err(e) => println!("{name}: error: {e}"),
        }
    }
}

/// `N.N× ref` for a model with a reference time on this machine.
fn speedup(reference_s: f64, ours_s: f64) -> Option<String> {
    reference_s
        .is_finite()
        .then(|| format!("{:.1}× ref", reference_s / ours_s))
}
