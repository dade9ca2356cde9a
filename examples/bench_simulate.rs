//! Benchmark of the forward simulation (issue 3, item 6): the "initial simulation" of
//! `design`, the equilibrium solve with θ2 = 0 started from the target shape, on the plate
//! `design` builds (flattening and print side included), for saddle (2048 faces), beetle
//! (2112 faces) and face (3996 faces) at the paper's widths, or the models named on the
//! command line (see `bench_common`).
//!
//! Run: `cargo run --release --example bench_simulate [MODEL ...]`. Prints iterations, time per
//! iteration, where the time goes, total, the decrement reached, the distance to the target,
//! the speed-up over the reference C++ run on this machine, and peak memory.

#[path = "bench_common/mod.rs"]
mod bench_common;
use bench_common::{bench_model, peak_memory_mib};

use shrink_morph::design::{material_with_layers, prepare_plate};
use shrink_morph::formats::report::distances;
use shrink_morph::simulate::{EquilibriumSolver, NewtonOptions};
use std::time::Instant;

fn main() {
    // As the command line runs: on a worker thread of the pool (see `on_pool_thread`).
    shrink_morph::on_pool_thread(run);
}

fn run() {
    let models: Vec<String> = std::env::args().skip(1).collect();
    let models = if models.is_empty() {
        vec!["saddle".into(), "beetle".into(), "face".into()]
    } else {
        models
    };
    for name in models {
        let Some(bench) = bench_model(&name) else {
            eprintln!("unknown model {name}");
            continue;
        };
        let material = material_with_layers(shrink_morph::profiles::DEFAULT_MATERIAL, None)
            .expect("the default material loads");
        let prepared = match prepare_plate(&bench.path, &bench.config, &material) {
            Ok(p) => p,
            Err(e) => {
                println!("{name}: error: {e}");
                continue;
            }
        };
        let model = &prepared.model;
        let theta2 = vec![0.0; model.vertex_count()];
        let started = Instant::now();
        let result = EquilibriumSolver::new(model).and_then(|mut solver| {
            let setup_s = started.elapsed().as_secs_f64();
            solver
                .solve(
                    model,
                    &theta2,
                    &prepared.target.positions,
                    &NewtonOptions::default(),
                )
                .map(|eq| (setup_s, eq))
        });
        let total_s = started.elapsed().as_secs_f64();
        match result {
            Ok((setup_s, eq)) => {
                let dist = distances(&prepared.target, &eq.positions).1;
                let reference_s = bench.reference_s.1;
                println!(
                    "{name}: {} faces | {} Newton it ({} not exact), {:.1} ms/it | total {:.3} s \
                     (setup {:.3}, derivatives {:.3}, factorization {:.3}, line search {:.3}) | \
                     decrement {:.1e}{} | dist {:.2}/{:.2} % | reference {reference_s} s: {:.1}× | \
                     peak {:.0} MiB",
                    model.face_count(),
                    eq.iterations,
                    eq.projected_iterations,
                    1e3 * eq.seconds / eq.iterations.max(1) as f64,
                    total_s,
                    setup_s,
                    eq.seconds_derivatives,
                    eq.seconds_factorization,
                    eq.seconds_line_search,
                    eq.decrement,
                    if eq.converged { "" } else { " NOT CONVERGED" },
                    dist.avg_pct,
                    dist.max_pct,
                    reference_s / total_s,
                    peak_memory_mib()
                );
            }
            Err(e) => println!("{name}: error: {e}"),
        }
    }
}
