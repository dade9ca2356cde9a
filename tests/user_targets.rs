//! Targets as users bring them, designed end to end through the command line (issue 25
//! items 4 and 7): a jittered cap with three holes, the same cap without them, and a flat
//! disc. Their grids have needles (smallest angles under 1°), which the design remeshes away.

mod common;

use common::rough::{rough_disc, RoughDisc};
use common::{shrink_morph, temp_dir};
use nalgebra::Vector2;
use shrink_morph::formats::{PathsFile, PlateFile, Report};
use shrink_morph::mesh::{self, Topology};
use std::path::Path;

/// The three holes (centre x, centre y, radius in mm) of the holed cap.
const HOLES: [[f64; 3]; 3] = [[-20.0, 10.0, 9.0], [18.0, 15.0, 8.0], [0.0, -22.0, 10.0]];

/// A 100 mm disc of 40 × 40 jittered cells on a sphere of radius `sphere_radius_mm`.
fn jittered_disc(sphere_radius_mm: f64, holes: &[[f64; 3]]) -> mesh::TriMesh {
    rough_disc(&RoughDisc {
        radius_mm: 50.0,
        cells: 40,
        jitter: 0.45,
        noise_mm: 0.0,
        sphere_radius_mm,
        waves_mm: 0.0,
        holes: holes.to_vec(),
        seed: 3,
    })
}

/// Designs `target` at 100 mm into `dir/name` (it must succeed); the output folder and the
/// summary.
fn design(dir: &Path, name: &str, target: &mesh::TriMesh) -> (std::path::PathBuf, String) {
    let input = dir.join(format!("{name}.obj"));
    mesh::write_obj(&input, target).unwrap();
    let out = dir.join(name);
    let (code, _, err) = shrink_morph(&[
        "design",
        input.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
        "--no-robustness",
    ]);
    assert_eq!(code, 0, "{name}: {err}");
    (out, err)
}

fn report(out: &Path) -> Report {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

/// Whether `p` is inside the closed polygon `ring` (even-odd rule).
fn inside(p: Vector2<f64>, ring: &[Vector2<f64>]) -> bool {
    let mut crossings = false;
    for (k, a) in ring.iter().enumerate() {
        let b = ring[(k + 1) % ring.len()];
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            crossings = !crossings;
        }
    }
    crossings
}

/// Distance from `p` to the closed polygon `ring`'s outline.
fn distance_to_outline(p: Vector2<f64>, ring: &[Vector2<f64>]) -> f64 {
    (0..ring.len())
        .map(|k| {
            let (a, b) = (ring[k], ring[(k + 1) % ring.len()]);
            let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
            (a + t * (b - a) - p).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The plate's holes: every boundary loop but the longest, as polygons (mm).
fn plate_holes(plate: &PlateFile) -> Vec<Vec<Vector2<f64>>> {
    let topology = Topology::build(plate.vertices.len(), &plate.faces).unwrap();
    let point = |v: usize| Vector2::new(plate.vertices[v][0], plate.vertices[v][1]);
    let length = |ring: &Vec<Vector2<f64>>| {
        (0..ring.len())
            .map(|k| (ring[(k + 1) % ring.len()] - ring[k]).norm())
            .sum::<f64>()
    };
    let mut rings: Vec<Vec<Vector2<f64>>> = topology
        .boundary_loops
        .iter()
        .map(|l| l.iter().map(|&v| point(v)).collect())
        .collect();
    rings.sort_by(|a, b| length(b).total_cmp(&length(a)));
    rings.split_off(1)
}

/// The points of every path, sampled every 0.1 mm along its segments, that lie inside a
/// hole farther than `tolerance_mm` from its outline.
fn points_in_holes(paths: &PathsFile, holes: &[Vec<Vector2<f64>>], tolerance_mm: f64) -> usize {
    let samples = paths.layers.iter().flat_map(|l| &l.paths).flat_map(|path| {
        path.windows(2).flat_map(|w| {
            let (a, b) = (
                Vector2::new(w[0][0], w[0][1]),
                Vector2::new(w[1][0], w[1][1]),
            );
            let n = ((b - a).norm() / 0.1).ceil().max(1.0) as usize;
            (0..=n).map(move |k| a + (b - a) * (k as f64 / n as f64))
        })
    });
    samples
        .filter(|&p| {
            holes
                .iter()
                .any(|h| inside(p, h) && distance_to_outline(p, h) > tolerance_mm)
        })
        .count()
}

/// The cap with three holes designs; the holes stay holes in the plate and no path crosses
/// one; it lands as close as the same cap without holes. Both grids have needles, so both
/// are remeshed (before, the holed cap's equilibrium with θ2 = 0 did not converge).
#[test]
#[cfg_attr(debug_assertions, ignore = "two whole designs: run with --release")]
fn a_cap_with_three_holes_designs_as_closely_as_one_without() {
    let dir = temp_dir("three-holes");
    let holed = jittered_disc(120.0, &HOLES);
    assert!(mesh::remesh::mesh_min_angle_deg(&holed) < mesh::remesh::NEEDLE_ANGLE_DEG);
    let (with_holes, _) = design(&dir, "holes", &holed);
    let (without, _) = design(&dir, "whole", &jittered_disc(120.0, &[]));

    let plate = PlateFile::read(&with_holes.join("plate.json")).unwrap();
    let holes = plate_holes(&plate);
    assert_eq!(holes.len(), 3, "the plate keeps its three holes");
    let paths = PathsFile::read(&with_holes.join("paths.json")).unwrap();
    assert_eq!(points_in_holes(&paths, &holes, 0.01), 0);

    let (a, b) = (report(&with_holes), report(&without));
    assert!(a.remeshing.is_some() && b.remeshing.is_some());
    let (a, b) = (
        a.distance_as_printed.unwrap(),
        b.distance_as_printed.unwrap(),
    );
    eprintln!(
        "as printed: holes {:.3} / {:.3} %, without {:.3} / {:.3} %",
        a.avg_pct, a.max_pct, b.avg_pct, b.max_pct
    );
    assert!(
        a.avg_pct <= (1.5 * b.avg_pct).max(b.avg_pct + 0.1),
        "{a:?} {b:?}"
    );
    assert!(
        a.max_pct <= (1.5 * b.max_pct).max(b.max_pct + 0.5),
        "{a:?} {b:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A flat target designs (before, its needles stalled the solves for half an hour), and the
/// summary and `report.json` say why it lands where it does: the plate curls by itself.
#[test]
#[cfg_attr(debug_assertions, ignore = "a whole design: run with --release")]
fn a_flat_target_designs_and_says_why_it_cannot_stay_flat() {
    let dir = temp_dir("flat-target");
    let (out, err) = design(&dir, "flat", &jittered_disc(f64::INFINITY, &[]));
    assert!(
        err.contains("why:") && err.contains("cannot stay flat"),
        "{err}"
    );
    let feasibility = report(&out).feasibility.unwrap();
    assert!(!feasibility.meets_goals);
    assert!(
        feasibility
            .limits
            .iter()
            .any(|l| l.kind == "flatter_than_curl" && l.area_pct > 90.0),
        "{feasibility:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
