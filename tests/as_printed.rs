//! The plate as printed: `design` reports its distance and robustness from its own paths,
//! `simulate --paths --target` recomputes them, bad paths are input errors, and solves stay
//! bounded.

mod common;
use common::{design_40mm, shrink_morph};

use shrink_morph::as_printed::{self, AsPrintedOptions, RobustnessOptions};
use shrink_morph::formats::report::distances;
use shrink_morph::formats::{PathsFile, PlateFile, Report};
use shrink_morph::mesh::{self, shapes};
use shrink_morph::profiles::load_material;

/// Designs a 40 mm cap (100+ faces) in a scratch folder named `name` with `extra` options;
/// returns the output folder.
fn design_cap(name: &str, extra: &[&str]) -> std::path::PathBuf {
    let cap = shapes::spherical_cap_with_width(40.0, 6.0, 5).unwrap();
    design_40mm(name, &cap, "out", extra)
}

fn report(out: &std::path::Path) -> Report {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

/// `simulate` of the design in `out` along its own paths, from `target`, into `output`.
fn simulate_against(
    out: &std::path::Path,
    target: &std::path::Path,
    output: &std::path::Path,
) -> (i32, String, String) {
    shrink_morph(&[
        "simulate",
        out.join("plate.json").to_str().unwrap(),
        "--paths",
        out.join("paths.json").to_str().unwrap(),
        "--target",
        target.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ])
}

/// The number after `label` in `text` (a `12.3456 %`-style figure).
fn figure_after(text: &str, label: &str) -> f64 {
    let rest = &text[text
        .find(label)
        .unwrap_or_else(|| panic!("{label} in {text}"))
        + label.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn design_reports_the_as_printed_plate_and_simulate_recomputes_it() {
    let out = design_cap("as-printed", &[]);
    for file in ["simulated_as_printed.obj", "simulated_as_printed.ply"] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    let r = report(&out);
    let printed = r.distance_as_printed.clone().expect("distance_as_printed");
    let details = r.as_printed.clone().expect("as_printed");
    assert!(details.converged && details.stable, "{details:?}");
    assert_eq!(details.filled_per_layer.len(), 10);
    assert_eq!(
        details.faces_filled_from_nearest,
        details.filled_per_layer.iter().sum::<usize>()
    );
    let robust = r.robustness.clone().expect("robustness");
    assert_eq!((robust.draws, robust.distances.len()), (5, 5));
    assert_eq!(robust.converged_draws, 5);
    assert!(robust.p90.avg_pct > 0.0 && robust.p90.max_pct >= robust.p90.avg_pct);
    // The printed plate is not the designed one: its distance is its own.
    assert!(printed.avg_pct > 0.0 && printed.avg_pct != r.distance_optimized.avg_pct);
    // The shape written is the one measured.
    let target = mesh::read_obj(&out.join("target.obj")).unwrap();
    let shape = mesh::read_obj(&out.join("simulated_as_printed.obj")).unwrap();
    let d = distances(&target, &shape.positions).1;
    assert!(
        (d.avg_pct - printed.avg_pct).abs() < 1e-9 && (d.max_pct - printed.max_pct).abs() < 1e-9
    );

    // `simulate --paths --target` from the design's files: the same figures to round-off.
    let again = out.join("again.obj");
    let (code, _, err) = simulate_against(&out, &out.join("target.obj"), &again);
    assert_eq!(code, 0, "{err}");
    let avg = figure_after(&err, "simulate as printed: ");
    let max = figure_after(&err, "% avg, ");
    assert!(
        (avg - printed.avg_pct).abs() < 1e-4 && (max - printed.max_pct).abs() < 1e-4,
        "{err}"
    );
    let p90 = figure_after(&err, "draws ");
    assert!((p90 - robust.p90.avg_pct).abs() < 1e-4, "{err}");
    let shape_again = mesh::read_obj(&again).unwrap();
    let d_again = distances(&target, &shape_again.positions).1;
    assert!(
        (d_again.avg_pct - printed.avg_pct).abs() < 1e-9,
        "{d_again:?} vs {printed:?}"
    );
}

#[test]
fn the_paths_are_traced_again_against_their_turn_and_the_closest_kept() {
    let out = design_cap("traces", &["--no-robustness"]);
    let r = report(&out);
    let details = r.as_printed.clone().expect("as_printed");
    let traces = &details.traces;
    assert!(!traces.is_empty() && traces.len() <= 9, "{traces:?}");
    let closest = traces
        .iter()
        .map(|t| t.distance.avg_pct)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(traces[details.chosen_trace].distance.avg_pct, closest);
    assert_eq!(
        Some(&traces[details.chosen_trace].distance),
        r.distance_as_printed.as_ref()
    );
    assert!(traces
        .iter()
        .all(|t| t.mean_turn_deg.is_finite() && t.mean_turn_deg > 0.0));

    // Without corrections the design is traced once, along its field, exactly as
    // `toolpaths` traces it; that trace is the first of the corrected run.
    let once = design_cap("one-trace", &["--no-robustness", "--path-corrections", "0"]);
    let r_once = report(&once);
    let single = &r_once.as_printed.as_ref().unwrap().traces;
    assert_eq!(single.len(), 1);
    assert_eq!(single[0], traces[0]);
    let plain = once.join("plain.json");
    let (code, _, err) = shrink_morph(&[
        "toolpaths",
        once.join("plate.json").to_str().unwrap(),
        "-o",
        once.join("plain.gcode").to_str().unwrap(),
        "--paths",
        plain.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        PathsFile::read(&plain).unwrap(),
        PathsFile::read(&once.join("paths.json")).unwrap()
    );
    if details.chosen_trace > 0 {
        assert_ne!(
            PathsFile::read(&out.join("paths.json")).unwrap(),
            PathsFile::read(&plain).unwrap()
        );
    }
}

#[test]
fn no_robustness_skips_the_draws() {
    let out = design_cap("no-robustness", &["--no-robustness"]);
    let r = report(&out);
    assert!(r.distance_as_printed.is_some() && r.robustness.is_none());
    assert_eq!(r.timings_s.robustness, 0.0);
}

#[test]
fn the_draws_are_seeded_and_follow_their_settings() {
    let out = design_cap("draws", &["--no-robustness"]);
    let plate = PlateFile::read(&out.join("plate.json")).unwrap();
    let target = mesh::read_obj(&out.join("target.obj")).unwrap();
    let paths = PathsFile::read(&out.join("paths.json")).unwrap();
    let material = plate
        .material
        .clone()
        .unwrap_or_else(|| load_material("polymax-pla-grey").unwrap());
    let with = |robustness: RobustnessOptions| AsPrintedOptions {
        robustness: Some(robustness),
        ..AsPrintedOptions::default()
    };
    let seeded = RobustnessOptions::default();
    let a = as_printed::predict(&target, &plate, &material, &paths, &with(seeded.clone())).unwrap();
    let b = as_printed::predict(&target, &plate, &material, &paths, &with(seeded.clone())).unwrap();
    let (ra, rb) = (a.robustness.unwrap(), b.robustness.unwrap());
    assert_eq!(ra.draws, rb.draws, "same seed, same draws");
    let other = as_printed::predict(
        &target,
        &plate,
        &material,
        &paths,
        &with(RobustnessOptions {
            seed: 2,
            ..seeded.clone()
        }),
    )
    .unwrap();
    assert_ne!(other.robustness.unwrap().draws, ra.draws);
    // Without noise or scatter every draw is the as-printed plate itself.
    let quiet = as_printed::predict(
        &target,
        &plate,
        &material,
        &paths,
        &with(RobustnessOptions {
            direction_noise_deg: 0.0,
            lambda_scatter: 0.0,
            ..seeded
        }),
    )
    .unwrap();
    for d in &quiet.robustness.unwrap().draws {
        assert!((d.avg_pct - quiet.distance.avg_pct).abs() < 1e-6, "{d:?}");
    }
}

#[test]
fn bad_paths_are_input_errors_and_write_nothing() {
    let out = design_cap("bad-paths", &["--no-robustness"]);
    let dir = out.parent().unwrap();
    let mut paths = PathsFile::read(&out.join("paths.json")).unwrap();
    let simulate = |paths_file: &std::path::Path, output: &std::path::Path| {
        shrink_morph(&[
            "simulate",
            out.join("plate.json").to_str().unwrap(),
            "--paths",
            paths_file.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
        ])
    };
    // A layer short.
    paths.layers.pop();
    let short = dir.join("short.json");
    std::fs::write(&short, serde_json::to_string(&paths).unwrap()).unwrap();
    let output = dir.join("never.obj");
    let (code, _, err) = simulate(&short, &output);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("short.json") && err.contains("9 layers"),
        "{err}"
    );
    assert!(!output.exists());
    // Paths that miss the plate.
    let mut far = PathsFile::read(&out.join("paths.json")).unwrap();
    for layer in &mut far.layers {
        for path in &mut layer.paths {
            for p in path.iter_mut() {
                p[0] += 1000.0;
            }
        }
    }
    let far_path = dir.join("far.json");
    std::fs::write(&far_path, serde_json::to_string(&far).unwrap()).unwrap();
    let (code, _, err) = simulate(&far_path, &output);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("far.json"), "{err}");
    assert!(!output.exists());
    // A target that is not the plate's.
    let other = dir.join("other.obj");
    mesh::write_obj(
        &other,
        &shapes::spherical_cap_with_width(40.0, 6.0, 3).unwrap(),
    )
    .unwrap();
    let (code, _, err) = simulate_against(&out, &other, &output);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("other.obj"), "{err}");
    assert!(!output.exists());
    // Without --target, the printed plate is solved from the flat start.
    let (code, _, err) = simulate(&out.join("paths.json"), &output);
    assert_eq!(code, 0, "{err}");
    assert!(output.is_file());
}

#[test]
fn an_as_printed_solve_stops_at_its_bounds_and_says_so() {
    let out = design_cap("bounded", &["--no-robustness"]);
    let plate = PlateFile::read(&out.join("plate.json")).unwrap();
    let target = mesh::read_obj(&out.join("target.obj")).unwrap();
    let paths = PathsFile::read(&out.join("paths.json")).unwrap();
    let material = plate.material.clone().unwrap();
    let mut options = AsPrintedOptions {
        robustness: None,
        ..AsPrintedOptions::default()
    };
    options.newton.time_limit_s = 0.0;
    let stopped = as_printed::predict(&target, &plate, &material, &paths, &options).unwrap();
    assert!(!stopped.equilibrium.converged);
    assert_eq!(stopped.equilibrium.iterations, 0);
    options.newton.time_limit_s = f64::INFINITY;
    options.newton.max_iterations = 1;
    let capped = as_printed::predict(&target, &plate, &material, &paths, &options).unwrap();
    assert!(!capped.equilibrium.converged && capped.equilibrium.iterations == 1);
    // The defaults are finite.
    let defaults = AsPrintedOptions::default().newton;
    assert!(defaults.time_limit_s.is_finite() && defaults.max_iterations <= 1000);
}

/// The printed curves give each plate face its own designed direction, not its corners'
/// mean (the trajectory plugin traces the plate split 1:4, `toolpaths::TraceMesh`): on a
/// plate whose θ1 varies by a few degrees from face to face, the faces' printed directions
/// follow their own θ1 far closer than the field averaged to the vertices could.
#[test]
fn the_printed_faces_follow_their_own_theta1_not_their_corners_mean() {
    use shrink_morph::plugin_host::PluginRegistry;
    use shrink_morph::toolpaths::{self, field::wrap_line_angle, printed::printed_angles};
    let mesh = shapes::rectangle(40.0, 40.0, 12).unwrap();
    let vertices: Vec<[f64; 2]> = mesh.positions.iter().map(|p| [p.x, p.y]).collect();
    // Face-to-face detail of ±6° on a uniform 17° direction, from a fixed hash of the face.
    let theta1: Vec<f64> = (0..mesh.faces.len())
        .map(|f| 0.3 + 0.1 * (((f * 2_654_435_761) % 1000) as f64 / 500.0 - 1.0))
        .collect();
    let n = vertices.len();
    let plate = PlateFile::new(vertices, mesh.faces.clone(), theta1, vec![0.0; n], None);
    let material = load_material("polymax-pla-grey").unwrap().with_layers(1);
    let stripes = PluginRegistry::discover(&[], &[])
        .unwrap()
        .trajectory("stripes")
        .unwrap();
    let traced = toolpaths::trace(&plate, &material, &stripes, None, |_| {}).unwrap();
    let printed = printed_angles(&plate.vertices, &plate.faces, &traced.paths).unwrap();
    let at_vertices = plate.vertex_theta1();
    let (mut corners_off, mut printed_off) = (0.0, 0.0);
    for (f, face) in plate.faces.iter().enumerate() {
        let corners = face.iter().map(|&v| at_vertices[v]).sum::<f64>() / 3.0;
        corners_off += wrap_line_angle(corners - plate.theta1[f]).abs();
        printed_off += wrap_line_angle(printed.angles[f][0] - plate.theta1[f]).abs();
    }
    let faces = plate.faces.len() as f64;
    let (corners_off, printed_off) = (
        (corners_off / faces).to_degrees(),
        (printed_off / faces).to_degrees(),
    );
    eprintln!(
        "faces' mean turn from θ1: corners' mean {corners_off:.2}°, printed {printed_off:.2}°"
    );
    assert!(
        corners_off > 2.0,
        "the test's detail is too small: {corners_off}°"
    );
    assert!(
        printed_off < 0.5 * corners_off,
        "printed {printed_off}° against {corners_off}°"
    );
}
