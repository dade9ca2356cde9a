//! Times the `greedy` and `2opt` ordering plugins (METHOD.md §7) on synthetic layer-like
//! instances and prints travel and time per layer; optionally writes the instances as JSON
//! (`--dump DIR`) so an external solver can be compared on exactly the same input.
//!
//! Run: `cargo run --release --example ordering_bench [-- --dump DIR]`.
//! Instances: a 100 mm disc filled with parallel raster lines at 0.4 mm; curved stripes at
//! 0.4 mm on a 100 mm disc with a 30 mm hole (split where they cross it); random segments.

use std::time::Instant;

use shrink_morph::plugin_host::{apply_ordering, Ordering, PluginRegistry, TrajectoryRequest};

/// A disc of radius `r` centred at (r, r): `rings` rings of `sectors` triangles each.
fn disc(r: f64, rings: usize, sectors: usize) -> (Vec<[f64; 2]>, Vec<[usize; 3]>) {
    let mut vertices = vec![[r, r]];
    for j in 1..=rings {
        let rho = r * j as f64 / rings as f64;
        for i in 0..sectors {
            let a = std::f64::consts::TAU * i as f64 / sectors as f64;
            vertices.push([r + rho * a.cos(), r + rho * a.sin()]);
        }
    }
    let id = |i: usize, j: usize| 1 + (j - 1) * sectors + i % sectors;
    let mut faces = Vec::new();
    for i in 0..sectors {
        faces.push([0, id(i, 1), id(i + 1, 1)]);
    }
    for j in 1..rings {
        for i in 0..sectors {
            faces.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
        }
    }
    (vertices, faces)
}

/// Wavy stripes `spacing` apart on a disc of radius 50 mm around (50, 50) with a hole of
/// radius 15 mm, sampled every 0.5 mm and cut where they leave the material.
fn curved_stripes(spacing: f64) -> Vec<Vec<[f64; 2]>> {
    let mut curves = Vec::new();
    let mut c = -50.0;
    while c <= 50.0 {
        let mut run: Vec<[f64; 2]> = Vec::new();
        let mut x = -50.0;
        while x <= 50.0 {
            let y = c + 6.0 * (std::f64::consts::TAU * x / 35.0).sin() + 0.002 * x * x;
            let r = x.hypot(y);
            if r < 50.0 && r > 15.0 {
                run.push([50.0 + x, 50.0 + y]);
            } else if run.len() >= 2 {
                curves.push(std::mem::take(&mut run));
            } else {
                run.clear();
            }
            x += 0.5;
        }
        if run.len() >= 2 {
            curves.push(run);
        }
        c += spacing;
    }
    curves
}

/// `n` random segments 1–6 mm long in a 100 mm square.
fn random_segments(n: usize, mut seed: u64) -> Vec<Vec<[f64; 2]>> {
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let (x, y) = (100.0 * uniform(), 100.0 * uniform());
            let a = std::f64::consts::PI * uniform();
            let l = 1.0 + 5.0 * uniform();
            vec![[x, y], [x + l * a.cos(), y + l * a.sin()]]
        })
        .collect()
}

fn travel(curves: &[Vec<[f64; 2]>], start: [f64; 2], ordering: &Ordering) -> f64 {
    let mut at = start;
    let mut total = 0.0;
    for curve in apply_ordering(curves, ordering) {
        total += (curve[0][0] - at[0]).hypot(curve[0][1] - at[1]);
        at = *curve.last().unwrap();
    }
    total
}

fn main() -> shrink_morph::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dump_dir = args
        .iter()
        .position(|a| a == "--dump")
        .and_then(|i| args.get(i + 1))
        .map(std::path::PathBuf::from);
    let registry = PluginRegistry::builtins_only();
    let (vertices, faces) = disc(50.0, 40, 160);
    let field = vec![0.0; vertices.len()];
    let raster = registry
        .trajectory("raster")?
        .generate(&TrajectoryRequest {
            plate_vertices: &vertices,
            faces: &faces,
            field_angle_rad: &field,
            spacing_mm: 0.4,
            layer_index: 1,
            layer_count: 1,
            layer_height_mm: 0.08,
            layer_z_mm: 0.08,
            options: "angle_deg=20",
            seed: 0,
        })?;
    let instances = [
        ("disc raster 0.4 mm", raster),
        ("disc curved stripes with hole", curved_stripes(0.4)),
        ("random segments 1000", random_segments(1000, 1)),
        ("random segments 5000", random_segments(5000, 2)),
    ];
    let greedy = registry.ordering("greedy")?;
    let two_opt = registry.ordering("2opt")?;
    let start = [0.0, 0.0];
    println!(
        "{:<32} {:>6} {:>12} {:>9} {:>12} {:>9} {:>12} {:>9}",
        "instance", "curves", "greedy mm", "s", "2opt mm", "s", "2opt 5s mm", "s"
    );
    for (k, (name, curves)) in instances.iter().enumerate() {
        if let Some(dir) = &dump_dir {
            let json = serde_json::json!({ "start": start, "curves": curves });
            let path = dir.join(format!("instance{k}.json"));
            std::fs::write(&path, json.to_string())
                .map_err(|e| shrink_morph::Error::io(&path, &e))?;
        }
        let t = Instant::now();
        let g = greedy.order(curves, start, "", 0)?;
        let tg = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let o = two_opt.order(curves, start, "", 0)?;
        let to = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let long = two_opt.order(curves, start, "time_budget_ms=5000 kicks=100000000", 0)?;
        let tl = t.elapsed().as_secs_f64();
        println!(
            "{name:<32} {:>6} {:>12.1} {tg:>9.4} {:>12.1} {to:>9.4} {:>12.1} {tl:>9.4}",
            curves.len(),
            travel(curves, start, &g),
            travel(curves, start, &o),
            travel(curves, start, &long),
        );
    }
    Ok(())
}
