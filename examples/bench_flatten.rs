//! Benchmark of the flattening (issue 4, item 8): parameterization time (Tutte + ARAP +
//! anisotropic local/global + smoothing) and distortion for saddle (2048 faces, wD 0), beetle
//! (2112 faces, wD 0) and face (3996 faces, wD 0.1), then every shared mesh at its paper
//! width and wD to show that all of them flatten.
//!
//! Run: `cargo run --release --example bench_flatten [MESH_DIR]` (default: the paper's
//! meshes, `$SHRINK_MORPH_PAPER_MESHES` or `../shared/meshes` beside the crate). Environment: `BENCH_REPEAT=n` reports
//! the fastest of n runs per mesh (the machine is shared), `BENCH_ONLY=name` one mesh,
//! `BENCH_HANDOFF=x` the local/global → Newton hand-off, `BENCH_ANDERSON=m` the Anderson
//! memory (0: plain local/global), `BENCH_NEWTON_TOL=t` the Newton tolerance, `BENCH_BASELINE=1` adds a local/global-only run.

use std::path::{Path, PathBuf};
use std::time::Instant;

use shrink_morph::flatten::{flatten, scale_to_width, FlattenOptions, Flattening};
use shrink_morph::mesh::Topology;

fn run(
    dir: &Path,
    name: &str,
    width_mm: f64,
    wd: f64,
    min_faces: usize,
    handoff: Option<f64>,
) -> shrink_morph::Result<Flattening> {
    let mesh = shrink_morph::mesh::read_obj(&dir.join(format!("{name}.obj")))?;
    let mesh = scale_to_width(&mesh, width_mm)?;
    let (mesh, _) = shrink_morph::mesh::subdivide_to_min_faces(&mesh, min_faces)?;
    let topology = Topology::build(mesh.positions.len(), &mesh.faces)
        .map_err(|e| shrink_morph::Error::computation("topology", e.to_string()))?;
    let mut options = FlattenOptions {
        width_mm,
        smoothing_wd: wd,
        ..FlattenOptions::default()
    };
    // `handoff` (or BENCH_HANDOFF) overrides the local/global → Newton hand-over tolerance.
    if let Some(handoff) = handoff.or(env_value("BENCH_HANDOFF")) {
        options.newton_handoff = handoff;
    }
    if let Some(tolerance) = env_value("BENCH_NEWTON_TOL") {
        options.newton_tolerance = tolerance;
    }
    if let Some(memory) = env_value("BENCH_ANDERSON") {
        options.anderson_memory = memory;
    }
    // `BENCH_REPEAT=n` (default 1) runs the flattening n times and reports the fastest run:
    // the machine is shared, so the minimum is the least disturbed measurement.
    let repeats: usize = env_value("BENCH_REPEAT").unwrap_or(1).max(1);
    let mut best: Option<(f64, Flattening)> = None;
    for _ in 0..repeats {
        let started = Instant::now();
        let result = flatten(&mesh, &topology, 0.58, 1.08, &options)?;
        let wall = started.elapsed().as_secs_f64();
        if best.as_ref().is_none_or(|(w, _)| wall < *w) {
            best = Some((wall, result));
        }
    }
    let (wall, result) = best.expect("at least one run");
    let t = &result.timings;
    let it = &result.iterations;
    let d = &result.distortion;
    let holes = topology.boundary_loops.len().saturating_sub(1);
    println!(
        "{name:15} faces {:5} holes {holes} wD {wd:<4} | total {:.4} s (wall {wall:.4}) = tutte {:.4} + arap {:.4} ({} it{}) + aniso {:.4} ({} it{}) + smooth {:.4} (newton {:.4} s, {} it{})",
        mesh.faces.len(),
        t.total_s,
        t.tutte_s,
        t.arap_s,
        it.arap,
        if it.arap_converged { "" } else { ", NOT converged" },
        t.anisotropic_s,
        it.anisotropic,
        if it.anisotropic_converged { "" } else { ", NOT converged" },
        t.smoothing_s,
        t.newton_s,
        it.newton,
        if it.newton_converged {
            ""
        } else if it.newton_stalled {
            ", stalled"
        } else {
            ", NOT converged"
        },
    );
    println!(
        "{:15} |σ_big−1/λ1| mean {:.2e} max {:.2e}; |σ_small−1/λ2| mean {:.2e} max {:.2e}; plate faces CCW: {}",
        "",
        d.big_mean,
        d.big_max,
        d.small_mean,
        d.small_max,
        result
            .target
            .faces
            .iter()
            .all(|f| shrink_morph::flatten::geometry::signed_area_2d(&result.plate_positions, f) > 0.0)
    );
    if wd > 0.0 {
        let energy = shrink_morph::flatten::theta_dirichlet_energy(
            &result.target,
            &topology,
            &result.theta1,
        );
        println!("{:15} θ1 Dirichlet energy {energy:.6e}", "");
    }
    Ok(result)
}

/// The value of environment variable `name`, when it is set and parses.
fn env_value<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|s| s.parse().ok())
}

/// `BENCH_ONLY=name` restricts the run to one mesh (for profiling).
fn selected(name: &str) -> bool {
    std::env::var("BENCH_ONLY").map_or(true, |only| only == name)
}

/// Where the paper's meshes are, as the tests find them.
#[allow(dead_code)] // this example needs only `paper_meshes_dir`
mod paper {
    include!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/common/paper_meshes.rs"
    ));
}
use paper::paper_meshes_dir;

fn main() {
    // As the command line runs: on a worker thread of the pool (see `on_pool_thread`).
    shrink_morph::on_pool_thread(run_all);
}

fn run_all() {
    let Some(dir) = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .or_else(paper_meshes_dir)
    else {
        eprintln!("paper meshes not found: pass MESH_DIR or set SHRINK_MORPH_PAPER_MESHES");
        std::process::exit(2);
    };
    println!("benchmark (reference C++, 2 cores: saddle 0.10 s, beetle 1.24 s, face 7.1 s)");
    let mut failed = false;
    for (name, width, wd, min_faces) in [
        ("saddle", 100.0, 0.0, 2048),
        ("beetle", 200.0, 0.0, 2112),
        ("face", 200.0, 0.1, 3996),
    ] {
        if !selected(name) {
            continue;
        }
        if let Err(e) = run(&dir, name, width, wd, min_faces, None) {
            println!("{name}: FAILED: {e}");
            failed = true;
        }
        // Reference-like: local/global alone to the 1e-8 criterion (distortion baseline).
        if std::env::var_os("BENCH_BASELINE").is_some() {
            print!("  baseline (local/global only): ");
            if let Err(e) = run(&dir, name, width, wd, min_faces, Some(0.0)) {
                println!("{name}: FAILED: {e}");
                failed = true;
            }
        }
    }
    println!("all six meshes (paper widths and wD, min-faces 1000, Loop subdivision):");
    for (name, width, wd) in [
        ("hemisphere", 150.0, 0.1),
        ("hemisphere-big", 150.0, 0.1),
        ("saddle", 100.0, 0.0),
        ("beetle", 200.0, 0.0),
        ("face", 200.0, 0.1),
        ("top", 250.0, 0.0),
        ("hat", 100.0, 0.1),
    ] {
        if !selected(name) {
            continue;
        }
        if let Err(e) = run(&dir, name, width, wd, 1000, None) {
            println!("{name}: FAILED: {e}");
            failed = true;
        }
    }
    if failed {
        std::process::exit(1);
    }
}
