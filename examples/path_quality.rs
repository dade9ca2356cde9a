//! Quality and speed of the toolpaths of real designs: for each design directory
//! (`plate.json` and a paths file, as written by `shrink-morph design`) prints per layer the
//! alignment of the curves with the layer's *designed* field, the spacing between
//! neighbouring curves, the coverage of the plate, points outside it, and the time the
//! `stripes` plugin takes for that layer through the host, each with PASS/FAIL against the
//! targets of "Design for the printed plate" (alignment mean ≤ 1°, 95th percentile ≤ 5°,
//! spacing in band ≥ 98.5 %, overlap ≤ 0.5 %, coverage ≥ 99.9 %, nothing outside).
//!
//! Run: `cargo run --release --example path_quality -- DIR [DIR ...] [--paths NAME]
//! [--no-timing]` (`NAME` defaults to `paths.json`).
//! The designed field of layer k at a point is the face's θ1 plus t_k·θ2 interpolated
//! linearly, t_k = (k−1)/(n−1) − ½: the field the shell model is designed with, which the
//! paths are corrected towards. The timing traces the field the host gives the plugin
//! without correction (`toolpaths::field`: θ1 averaged to the vertices by doubled angles).
//! Spacing and layer count come from the material stored in `plate.json` (else the default
//! material). The metrics are those of `shrink_morph_stripes::layer_quality` (definitions
//! in plugins/stripes/src/quality.rs). Exits with status 1 when any target fails.

use std::path::{Path, PathBuf};
use std::time::Instant;

use shrink_morph::formats::{PathsFile, PlateFile};
use shrink_morph::plugin_host::{PluginRegistry, TrajectoryRequest};
use shrink_morph::profiles::{load_material, Material};
use shrink_morph::toolpaths::field::layer_field;
use shrink_morph_stripes::{layer_quality, AngleField};

/// Targets of the stripes issue for a 10-layer 100 mm plate.
const TEN_LAYER_BUDGET_S: f64 = 5.0;

fn pass(ok: bool) -> &'static str {
    if ok {
        "PASS"
    } else {
        "FAIL"
    }
}

/// Measures one design directory; returns whether every target held.
fn measure(dir: &Path, paths_name: &str, timing: bool) -> shrink_morph::Result<bool> {
    let plate = PlateFile::read(&dir.join("plate.json"))?;
    let paths = PathsFile::read(&dir.join(paths_name))?;
    let material: Material = match &plate.material {
        Some(m) => m.clone(),
        None => load_material("polymax-pla-grey")?,
    };
    let layers = material.print.layers;
    let spacing_mm = material.print.path_spacing_mm;
    let theta1_vertex = plate.vertex_theta1();
    let registry = PluginRegistry::builtins_only();
    let stripes = registry.trajectory("stripes")?;
    println!(
        "{}: {} vertices, {} faces, extent {:.1} mm, {} layers, spacing {} mm",
        dir.display(),
        plate.vertices.len(),
        plate.faces.len(),
        plate.extent_mm(),
        layers,
        spacing_mm
    );
    println!(
        "{:>5} {:>6} {:>7} {:>7} {:>8} {:>8} {:>8} {:>5} {:>7}  alignment spacing overlap coverage outside time",
        "layer", "curves", "mean°", "p95°", "spacing", "overlap", "cover", "out", "time s"
    );
    let mut all_ok = true;
    let mut total_s = 0.0;
    for layer in &paths.layers {
        let k = layer.index;
        let t = layer_t(k, layers);
        let offsets: Vec<f64> = plate.theta2.iter().map(|b| t * b).collect();
        let q = layer_quality(
            &plate.vertices,
            &plate.faces,
            AngleField::FacePlusVertex {
                face: &plate.theta1,
                vertex: &offsets,
            },
            &layer.paths,
            spacing_mm,
        )
        .map_err(|e| shrink_morph::Error::computation("path quality", e.to_string()))?;
        // The same request the host's `toolpaths::generate` makes for this layer.
        let seconds = if timing {
            let field = layer_field(&theta1_vertex, &plate.theta2, k, layers);
            let t = Instant::now();
            stripes.generate(&TrajectoryRequest {
                plate_vertices: &plate.vertices,
                faces: &plate.faces,
                field_angle_rad: &field,
                spacing_mm,
                layer_index: k,
                layer_count: layers,
                layer_height_mm: material.print.layer_height_mm,
                layer_z_mm: layer.z,
                options: "",
                seed: u64::from(k),
            })?;
            t.elapsed().as_secs_f64()
        } else {
            f64::NAN
        };
        total_s += seconds;
        let checks = [
            q.alignment_mean_deg <= 1.0 && q.alignment_p95_deg <= 5.0,
            q.spacing_in_range_fraction >= 0.985,
            q.overlap_fraction <= 0.005,
            q.coverage_fraction >= 0.999,
            q.points_outside == 0,
            !timing || seconds <= TEN_LAYER_BUDGET_S / 10.0,
        ];
        all_ok &= checks[..5].iter().all(|&c| c);
        println!(
            "{k:>5} {:>6} {:>7.2} {:>7.2} {:>7.2}% {:>7.2}% {:>7.2}% {:>5} {seconds:>7.3}  {} {} {} {} {} {}",
            q.curve_count,
            q.alignment_mean_deg,
            q.alignment_p95_deg,
            100.0 * q.spacing_in_range_fraction,
            100.0 * q.overlap_fraction,
            100.0 * q.coverage_fraction,
            q.points_outside,
            pass(checks[0]),
            pass(checks[1]),
            pass(checks[2]),
            pass(checks[3]),
            pass(checks[4]),
            if timing { pass(checks[5]) } else { "-" },
        );
    }
    if timing {
        // The speed target is for the whole plate: 10 layers of a 100 mm plate in 5 s.
        let budget = TEN_LAYER_BUDGET_S * paths.layers.len() as f64 / 10.0;
        let ok = total_s <= budget;
        all_ok &= ok;
        println!(
            "stripes time, all {} layers: {total_s:.2} s (target ≤ {budget:.1} s) {}",
            paths.layers.len(),
            pass(ok)
        );
    }
    println!("{}: {}", dir.display(), pass(all_ok));
    Ok(all_ok)
}

/// t_k of layer `layer` (1-based) of `layers`: −½ at the bottom, +½ at the top.
fn layer_t(layer: u32, layers: u32) -> f64 {
    if layers > 1 {
        f64::from(layer - 1) / f64::from(layers - 1) - 0.5
    } else {
        0.0
    }
}

fn main() {
    let mut timing = true;
    let mut paths_name = String::from("paths.json");
    let mut dirs: Vec<PathBuf> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--no-timing" => timing = false,
            "--paths" => paths_name = args.next().unwrap_or_default(),
            _ => dirs.push(PathBuf::from(a)),
        }
    }
    if dirs.is_empty() || paths_name.is_empty() {
        eprintln!("usage: path_quality DIR [DIR ...] [--paths NAME] [--no-timing]");
        std::process::exit(2);
    }
    let mut all_ok = true;
    for dir in &dirs {
        match measure(dir, &paths_name, timing) {
            Ok(ok) => all_ok &= ok,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(e.exit_code());
            }
        }
        println!();
    }
    std::process::exit(if all_ok { 0 } else { 1 });
}
