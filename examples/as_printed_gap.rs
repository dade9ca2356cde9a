//! Where the as-printed distance comes from: for each design directory (`plate.json`,
//! `paths.json`, `target.obj`, as `shrink-morph design` writes them) solves the plate three
//! times from the target, with each face's layers along
//! - `designed`: the field the optimizer designed, θ1 (per face) + t_k·θ2 (the face's mean);
//! - `traced`: the field the trajectory plugin is given on the plate split 1:4
//!   (`toolpaths::TraceMesh`), each face's mean over its four parts;
//! - `printed`: the directions of the printed curves (`toolpaths::printed`);
//!
//! and prints each distance to the target with, per layer, the area-weighted mean and 95th
//! percentile of the angle between the variants (traced − designed, printed − designed).
//!
//! Run: `cargo run --release --example as_printed_gap -- DIR [DIR ...]`.

use std::path::Path;

use shrink_morph::formats::report::distances;
use shrink_morph::formats::{PathsFile, PlateFile};
use shrink_morph::mesh::read_obj;
use shrink_morph::profiles::{load_material, Material};
use shrink_morph::simulate::{EquilibriumSolver, NewtonOptions, ShellModel};
use shrink_morph::toolpaths::field::{designed_face_angles, wrap_line_angle};
use shrink_morph::toolpaths::printed::printed_angles;
use shrink_morph::toolpaths::TraceMesh;

/// Each plate face's mean of the field the trajectory plugin is given on the split plate
/// ([`TraceMesh`]): its four parts' corners weighted by area (doubled angles).
fn traced_angles(plate: &PlateFile, layers: usize) -> shrink_morph::Result<Vec<Vec<f64>>> {
    let mesh = TraceMesh::new(plate)?;
    let designed = designed_face_angles(plate, layers);
    let per_layer: Vec<Vec<f64>> = (0..layers)
        .map(|k| {
            let faces: Vec<f64> = designed.iter().map(|a| a[k]).collect();
            let field = mesh.field(&faces);
            mesh.faces
                .chunks(4)
                .map(|parts| {
                    let (s, c) = parts.iter().flatten().fold((0.0, 0.0), |(s, c), &v| {
                        (s + (2.0 * field[v]).sin(), c + (2.0 * field[v]).cos())
                    });
                    wrap_line_angle(0.5 * s.atan2(c))
                })
                .collect()
        })
        .collect();
    Ok((0..plate.faces.len())
        .map(|f| per_layer.iter().map(|l| l[f]).collect())
        .collect())
}

/// Area-weighted mean and 95th percentile (degrees) of |a − b| per layer.
fn angle_stats(a: &[Vec<f64>], b: &[Vec<f64>], areas: &[f64], k: usize) -> (f64, f64) {
    let mut d: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .zip(areas)
        .map(|((x, y), &w)| (wrap_line_angle(x[k] - y[k]).abs().to_degrees(), w))
        .collect();
    let total: f64 = areas.iter().sum();
    let mean = d.iter().map(|(x, w)| x * w).sum::<f64>() / total;
    d.sort_by(|p, q| p.0.total_cmp(&q.0));
    let mut acc = 0.0;
    let p95 = d
        .iter()
        .find(|(_, w)| {
            acc += w;
            acc >= 0.95 * total
        })
        .map_or(0.0, |p| p.0);
    (mean, p95)
}

/// `traced` plus the layers' mean deviation of `printed` from it, and `traced` plus each
/// layer's deviation less that mean.
fn split_deviation(traced: &[Vec<f64>], printed: &[Vec<f64>]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut mean_part = Vec::new();
    let mut layer_part = Vec::new();
    for (t, p) in traced.iter().zip(printed) {
        let dev: Vec<f64> = t
            .iter()
            .zip(p)
            .map(|(a, b)| wrap_line_angle(b - a))
            .collect();
        let mean = dev.iter().sum::<f64>() / dev.len() as f64;
        mean_part.push(t.iter().map(|a| a + mean).collect());
        layer_part.push(t.iter().zip(&dev).map(|(a, d)| a + d - mean).collect());
    }
    (mean_part, layer_part)
}

fn measure(dir: &Path) -> shrink_morph::Result<()> {
    let plate = PlateFile::read(&dir.join("plate.json"))?;
    let paths = PathsFile::read(&dir.join("paths.json"))?;
    let target = read_obj(&dir.join("target.obj"))?;
    let material: Material = match &plate.material {
        Some(m) => m.clone(),
        None => load_material("polymax-pla-grey")?,
    };
    let layers = material.print.layers as usize;
    let areas = plate.face_areas();
    let designed = designed_face_angles(&plate, layers);
    let traced = traced_angles(&plate, layers)?;
    let printed = printed_angles(&plate.vertices, &plate.faces, &paths)
        .map_err(|e| shrink_morph::Error::computation("as-printed", e.to_string()))?
        .angles;
    println!("{}: {} faces", dir.display(), plate.faces.len());
    println!("layer  traced−designed mean/p95°  printed−designed mean/p95°");
    for k in 0..layers {
        let (m1, p1) = angle_stats(&traced, &designed, &areas, k);
        let (m2, p2) = angle_stats(&printed, &designed, &areas, k);
        println!("{:>5}  {m1:>10.2} {p1:>8.2}  {m2:>12.2} {p2:>8.2}", k + 1);
    }
    let options = NewtonOptions {
        max_iterations: 300,
        time_limit_s: 120.0,
        ..NewtonOptions::default()
    };
    let (mean_part, layer_part) = split_deviation(&traced, &printed);
    for (name, angles) in [
        ("designed", &designed),
        ("traced", &traced),
        ("printed", &printed),
        ("mean dev", &mean_part),
        ("layer dev", &layer_part),
    ] {
        let mut model = ShellModel::of_plate(&plate, &material)
            .map_err(|e| shrink_morph::Error::computation("simulate", e.to_string()))?;
        model.set_layer_angles(angles)?;
        let mut solver = EquilibriumSolver::new(&model)?;
        let zero = vec![0.0; model.vertex_count()];
        let eq = solver.solve(&model, &zero, &target.positions, &options)?;
        let d = distances(&target, &eq.positions).1;
        println!(
            "{name:>9}: {:.3} / {:.3} % ({} it{})",
            d.avg_pct,
            d.max_pct,
            eq.iterations,
            if eq.converged { "" } else { ", unconverged" }
        );
    }
    Ok(())
}

fn main() {
    let dirs: Vec<String> = std::env::args().skip(1).collect();
    for dir in &dirs {
        if let Err(e) = measure(Path::new(dir)) {
            eprintln!("error: {dir}: {e}");
            std::process::exit(2);
        }
    }
}
