//! Quality and speed of the toolpaths of real designs against the targets of the stripes
//! issue (METHOD.md §6): for each design directory (`plate.json` + `paths.json`, as written
//! by `shrink-morph design`) prints per layer the alignment with the layer's field, the
//! spacing between neighbouring curves, the coverage of the plate, points outside it, and
//! the time the `stripes` plugin takes for that layer through the host, each with
//! PASS/FAIL.
//!
//! Run: `cargo run --release --example path_quality -- DIR [DIR ...] [--no-timing]`.
//! The field of layer k is the host's (`toolpaths::field`): θ1 averaged to the vertices by
//! doubled angles, then θ_k = θ1 + ((k−1)/(n−1) − ½)·θ2. Spacing and layer count come from
//! the material stored in `plate.json` (else the default material). The metrics are those of
//! `shrink_morph_stripes::layer_quality` (definitions in plugins/stripes/src/quality.rs).
//! Exits with status 1 when any target fails.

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
fn measure(dir: &Path, timing: bool) -> shrink_morph::Result<bool> {
    let plate = PlateFile::read(&dir.join("plate.json"))?;
    let paths = PathsFile::read(&dir.join("paths.json"))?;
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
        let field = layer_field(&theta1_vertex, &plate.theta2, k, layers);
        let q = layer_quality(
            &plate.vertices,
            &plate.faces,
            AngleField::PerVertex(&field),
            &layer.paths,
            spacing_mm,
        )
        .map_err(|m| shrink_morph::Error::computation("path quality", m))?;
        // The same request the host's `toolpaths::generate` makes for this layer.
        let seconds = if timing {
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
            q.alignment_mean_deg <= 2.0 && q.alignment_p95_deg <= 6.0,
            q.spacing_in_range_fraction >= 0.97,
            q.overlap_fraction <= 0.01,
            q.coverage_fraction >= 0.98,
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

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let timing = !args.iter().any(|a| a == "--no-timing");
    let dirs: Vec<PathBuf> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(PathBuf::from)
        .collect();
    if dirs.is_empty() {
        eprintln!("usage: path_quality DIR [DIR ...] [--no-timing]");
        std::process::exit(2);
    }
    let mut all_ok = true;
    for dir in &dirs {
        match measure(dir, timing) {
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
