//! Benchmark of `design` up to the plate: flattening, simulation with θ2 = 0 and θ2
//! optimization, per model, with the paper's settings (METHOD.md results table).
//!
//! `cargo run --release --example bench_design -- [MODEL ...]` with MODEL among saddle,
//! beetle, face, top, hat, hemisphere, cap (the bundled `examples/meshes/cap.obj`, default
//! settings; default: saddle). Prints phase times, iteration counts, distances and peak
//! memory. The accuracy that counts is the last figure: the written plate re-simulated from
//! the target positions, as `simulate --init target.obj` does.

use shrink_morph::commands::args::{Cli, Command};
use shrink_morph::commands::design::{compute, distances, material_with_layers};
use shrink_morph::progress::Progress;
use shrink_morph::simulate::{solve_equilibrium, NewtonOptions, ShellModel};
use std::path::PathBuf;

fn peak_memory_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .map(|l| l.to_string())
        })
        .and_then(|l| {
            l.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kib| kib / 1024.0)
        .unwrap_or(f64::NAN)
}

fn main() {
    let models: Vec<String> = std::env::args().skip(1).collect();
    let models = if models.is_empty() {
        vec!["saddle".to_string()]
    } else {
        models
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let shared = root.join("../shared/meshes");
    for name in models {
        // (file, width, wD, min faces) as in the reference runs.
        let (file, width, wd, min_faces) = match name.as_str() {
            "saddle" => ("saddle.obj", 100.0, 0.0, 2048),
            "beetle" => ("beetle.obj", 200.0, 0.0, 2112),
            "face" => ("face.obj", 200.0, 0.1, 3996),
            "top" => ("top.obj", 250.0, 0.0, 3584),
            "hat" => ("hat.obj", 100.0, 0.1, 11008),
            "hemisphere" => ("hemisphere.obj", 150.0, 0.1, 3248),
            "cap" => ("cap.obj", 100.0, 0.0, 1000),
            other => {
                eprintln!("unknown model {other}");
                continue;
            }
        };
        let path = if name == "cap" {
            root.join("examples/meshes").join(file)
        } else {
            shared.join(file)
        };
        let argv = [
            "shrink-morph".to_string(),
            "design".into(),
            path.to_string_lossy().into_owned(),
            "--width".into(),
            width.to_string(),
            "--smoothing".into(),
            wd.to_string(),
            "--min-faces".into(),
            min_faces.to_string(),
        ];
        let cli = <Cli as clap::Parser>::parse_from(argv);
        let Command::Design(args) = cli.command else {
            unreachable!()
        };
        let material = material_with_layers(&args.options.profiles.material, None).unwrap();
        match compute(&path, &args, &material, Progress::new(false)) {
            Ok(d) => {
                let r = &d.report;
                // What `simulate PLATE --init target.obj` gives on the written plate.
                let resimulated = ShellModel::from_plate(&d.plate, &material, &path)
                    .and_then(|model| {
                        solve_equilibrium(
                            &model,
                            &d.plate.theta2,
                            &d.target.positions,
                            &NewtonOptions::default(),
                        )
                    })
                    .map(|eq| distances(&d.target, &eq.positions).1);
                let check = match resimulated {
                    Ok(dist) => format!("{:.3}/{:.3} %", dist.avg_pct, dist.max_pct),
                    Err(e) => format!("failed: {e}"),
                };
                println!(
                    "{name}: {} faces | flatten {:.2} s | simulate {:.2} s ({} it) | optimize {:.2} s ({} GN) | dist θ2=0 {:.2}/{:.2} % → {:.3}/{:.3} % | re-simulated from target {check} | peak {:.0} MiB",
                    r.faces,
                    r.timings_s.parameterization,
                    r.timings_s.simulation,
                    r.iterations.newton_initial,
                    r.timings_s.optimization,
                    r.iterations.gauss_newton,
                    r.distance_initial.avg_pct,
                    r.distance_initial.max_pct,
                    r.distance_optimized.avg_pct,
                    r.distance_optimized.max_pct,
                    peak_memory_mib()
                );
            }
            Err(e) => println!("{name}: error: {e}"),
        }
    }
}
