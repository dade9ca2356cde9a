//! `design` end to end on a small cap we generate: every CONTRACT file is written, the
//! optimization improves on θ2 = 0, and bad input writes nothing.

mod common;
use common::{design_40mm, shrink_morph, temp_dir};

use shrink_morph::formats::{PathsFile, PlateFile, Report};
use shrink_morph::mesh::{self, shapes};

/// Exit code and stderr of `shrink-morph ARGS`.
fn run(args: &[&str]) -> (i32, String) {
    let (code, _, err) = shrink_morph(args);
    (code, err)
}

/// Designs a small cap (40 mm, 100+ faces) in a scratch folder named `name`, with `extra`
/// options; returns the output folder.
fn design_small_cap(name: &str, out_name: &str, extra: &[&str]) -> std::path::PathBuf {
    let cap = shapes::spherical_cap_with_width(40.0, 6.0, 5).unwrap();
    design_40mm(name, &cap, out_name, extra)
}

#[test]
fn design_writes_every_contract_file_and_improves_the_shape() {
    let out = design_small_cap("cap", "out", &[]);
    for file in [
        "plate.gcode",
        "plate.json",
        "target.obj",
        "simulated.obj",
        "simulated_initial.obj",
        "paths.json",
        "report.json",
        "simulated.ply",
        "layers/layer-01.svg",
        "layers/layer-10.svg",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    let plate = PlateFile::read(&out.join("plate.json")).unwrap();
    let target_mesh = mesh::read_obj(&out.join("target.obj")).unwrap();
    let simulated = mesh::read_obj(&out.join("simulated.obj")).unwrap();
    assert_eq!(plate.vertices.len(), target_mesh.vertex_count());
    assert_eq!(plate.faces, target_mesh.faces);
    assert_eq!(simulated.faces, target_mesh.faces);
    assert!(
        plate.theta2.iter().any(|t| t.abs() > 1e-6),
        "θ2 was not optimized"
    );
    let report: Report =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report.faces, plate.faces.len());
    assert!(
        report.distance_optimized.avg_pct < report.distance_initial.avg_pct,
        "{report:?}"
    );
    assert_eq!(report.layers.len(), 10);
    assert!(report.filament_mm > 0.0 && report.print_time_s > 0.0);
    let paths = PathsFile::read(&out.join("paths.json")).unwrap();
    assert_eq!(paths.layers.len(), 10);
    assert!(paths.layers.iter().all(|l| !l.paths.is_empty()));
    let gcode = std::fs::read_to_string(out.join("plate.gcode")).unwrap();
    assert!(gcode.contains(";LAYER_CHANGE") && gcode.contains("M109 S190"));
}

/// The small cap designed with `extra`: its plate and report.
fn design_cap_plate(name: &str, extra: &[&str]) -> (PlateFile, Report) {
    let out = design_small_cap(name, "out", extra);
    let plate = PlateFile::read(&out.join("plate.json")).unwrap();
    let report: Report =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    (plate, report)
}

#[test]
fn theta2_regularization_trades_distance_for_smaller_theta2() {
    let design = |w: &str| {
        let (plate, report) = design_cap_plate(
            &format!("regularization-{w}"),
            &["--theta2-regularization", w],
        );
        assert_eq!(report.theta2_regularization, w.parse::<f64>().unwrap());
        assert_eq!(report.theta2_smoothness, w.parse::<f64>().unwrap());
        let mean_abs =
            plate.theta2.iter().map(|t| t.abs()).sum::<f64>() / plate.theta2.len() as f64;
        (mean_abs, report.distance_optimized.avg_pct)
    };
    let (weak_theta, weak_distance) = design("0.001");
    let (strong_theta, strong_distance) = design("1");
    assert!(
        strong_theta < 0.5 * weak_theta,
        "θ2 {strong_theta} (W = 1) vs {weak_theta} (W = 0.001)"
    );
    assert!(
        weak_distance < strong_distance,
        "distance {weak_distance} (W = 0.001) vs {strong_distance} (W = 1)"
    );
}

/// Σ over plate faces of area · |∇θ2|², θ2 linear in each face (mm² · rad²/mm²).
fn theta2_gradient_energy(plate: &PlateFile) -> f64 {
    plate
        .faces
        .iter()
        .map(|&[a, b, c]| {
            let (p, q, r) = (plate.vertices[a], plate.vertices[b], plate.vertices[c]);
            let (e1, e2) = ([q[0] - p[0], q[1] - p[1]], [r[0] - p[0], r[1] - p[1]]);
            let det = e1[0] * e2[1] - e1[1] * e2[0];
            let (d1, d2) = (
                plate.theta2[b] - plate.theta2[a],
                plate.theta2[c] - plate.theta2[a],
            );
            // ∇θ2 solves [e1; e2]·g = [d1; d2].
            let g = [
                (d1 * e2[1] - d2 * e1[1]) / det,
                (e1[0] * d2 - e2[0] * d1) / det,
            ];
            0.5 * det.abs() * (g[0] * g[0] + g[1] * g[1])
        })
        .sum()
}

#[test]
fn theta2_smoothness_weighs_the_gradient_alone_and_defaults_apart_from_the_mass() {
    let (plate, report) = design_cap_plate("smoothness-default", &[]);
    assert_eq!(report.theta2_regularization, 1e-5);
    assert_eq!(report.theta2_smoothness, 1e-3);
    let (smooth, smooth_report) =
        design_cap_plate("smoothness-strong", &["--theta2-smoothness", "1"]);
    assert_eq!(smooth_report.theta2_regularization, 1e-5);
    assert_eq!(smooth_report.theta2_smoothness, 1.0);
    let (default_energy, smooth_energy) = (
        theta2_gradient_energy(&plate),
        theta2_gradient_energy(&smooth),
    );
    assert!(
        smooth_energy < 0.5 * default_energy,
        "∫|∇θ2|² {smooth_energy} (wL = 1) vs {default_energy} (wL = 0.001)"
    );
}

#[test]
fn theta2_limit_bounds_the_plate_and_the_report_says_so() {
    let design = |name: &str, extra: &[&str]| {
        let (plate, report) = design_cap_plate(name, extra);
        let largest = plate.theta2.iter().fold(0.0f64, |m, t| m.max(t.abs()));
        assert_eq!(report.theta2_max_rad, largest);
        (largest, report)
    };
    let (free, report) = design("limit-default", &[]);
    assert_eq!(report.theta2_limit_rad, 1.0);
    assert!(
        free > 0.1,
        "the default design has |θ2| ≤ {free}: the limit below would not bind"
    );
    let (limited, report) = design("limit-tight", &["--theta2-limit", "0.05"]);
    assert_eq!(report.theta2_limit_rad, 0.05);
    // A stiff penalty, not a hard bound: a little excess is allowed.
    assert!(
        limited < 0.055,
        "|θ2| up to {limited} with a 0.05 rad limit"
    );
    let (code, err) = run(&["design", "x.obj", "--theta2-limit", "0"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--theta2-limit"), "{err}");
}

#[test]
fn layers_auto_prints_a_shallow_target_thicker() {
    // 40 mm wide, 1.5 mm deep: radius 134 mm, against the 10-layer plate's curl of 31 mm.
    let shallow = shapes::spherical_cap_with_width(40.0, 1.5, 5).unwrap();
    let out = design_40mm("layers-auto", &shallow, "out", &["--layers", "auto"]);
    let report: Report =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let tried: Vec<u32> = report.layer_candidates.iter().map(|c| c.layers).collect();
    assert_eq!(tried, [10, 15, 20, 30]);
    let plate = PlateFile::read(&out.join("plate.json")).unwrap();
    let chosen = plate.material.as_ref().unwrap().print.layers;
    assert!(
        chosen > 10,
        "a shallow cap kept {chosen} layers: {report:?}"
    );
    // The chosen count is the closest with θ2 = 0, and it is what is printed.
    let best = report
        .layer_candidates
        .iter()
        .find(|c| c.layers == chosen)
        .unwrap();
    assert_eq!(best.distance_initial, report.distance_initial);
    let ten = &report.layer_candidates[0].distance_initial;
    assert!(best.distance_initial.avg_pct < ten.avg_pct, "{report:?}");
    assert_eq!(report.layers.len(), chosen as usize);
    // The slicer sets the layers of a post-processed print.
    let (code, err) = run(&["post-process", "--layers", "auto", "x.gcode"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--layers auto"), "{err}");
}

#[test]
fn bad_target_is_exit_2_and_writes_nothing() {
    let dir = temp_dir("bad");
    let target = dir.join("closed.obj");
    // A tetrahedron: closed, no boundary.
    std::fs::write(
        &target,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n",
    )
    .unwrap();
    let out = dir.join("out");
    let (code, err) = run(&[
        "design",
        target.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.starts_with("error:") && err.contains("closed.obj") && err.lines().count() == 1,
        "{err}"
    );
    assert!(!out.exists());
    let (code, err) = run(&[
        "design",
        target.to_str().unwrap(),
        "--printer",
        "nope",
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown printer profile `nope`"), "{err}");
    let (code, err) = run(&[
        "design",
        target.to_str().unwrap(),
        "--trajectory",
        "spiral",
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("spiral"), "{err}");
    assert!(!out.exists());
}

#[test]
fn accuracy_goal_keeps_a_far_plate_going_and_the_report_says_so() {
    // The shallow cap of `layers_auto_prints_a_shallow_target_thicker`, with 10 layers: it
    // stays far from the target, where the 1 % stall rule stops early. With wL = wM = 1e-5:
    // at the default smoothness its θ2 is held by the gradient term before either rule.
    let shallow = shapes::spherical_cap_with_width(40.0, 1.5, 5).unwrap();
    let design = |name: &str, goal: &str| {
        let options = ["--accuracy-goal", goal, "--theta2-regularization", "1e-5"];
        let out = design_40mm(name, &shallow, "out", &options);
        let report: Report =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report.accuracy_goal_pct, goal.parse::<f64>().unwrap());
        report
    };
    let lenient = design("goal-lenient", "100");
    let strict = design("goal-strict", "0");
    eprintln!(
        "lenient: {} steps, {:?}; strict: {} steps, {:?}",
        lenient.iterations.gauss_newton,
        lenient.distance_optimized,
        strict.iterations.gauss_newton,
        strict.distance_optimized
    );
    assert!(strict.distance_optimized.avg_pct > 0.0);
    assert!(
        strict.iterations.gauss_newton > lenient.iterations.gauss_newton,
        "{} vs {} steps",
        strict.iterations.gauss_newton,
        lenient.iterations.gauss_newton
    );
    assert!(strict.distance_optimized.avg_pct < lenient.distance_optimized.avg_pct);
    for bad in ["-1", "nan", "inf"] {
        let option = format!("--accuracy-goal={bad}");
        let (code, err) = run(&["design", "x.obj", &option]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("--accuracy-goal"), "{err}");
    }
}

#[test]
fn max_distance_goal_runs_worst_vertex_passes_that_lower_the_farthest_vertex() {
    // The shallow cap of `layers_auto_prints_a_shallow_target_thicker`, with 10 layers: METHOD.md's
    // optimization leaves its rim 2.0 % from the target, its average 0.54 % (laminate model;
    // the passes bring the rim to 1.89 %). With wL = wM = 1e-5: at the default smoothness
    // the gradient term holds the rim where the passes cannot move it.
    let shallow = shapes::spherical_cap_with_width(40.0, 1.5, 5).unwrap();
    let design = |name: &str, goal: &str| {
        let options = [
            "--max-distance-goal",
            goal,
            "--theta2-regularization",
            "1e-5",
        ];
        let out = design_40mm(name, &shallow, "out", &options);
        let report: Report =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report.max_distance_goal_pct, goal.parse::<f64>().unwrap());
        (out, report)
    };
    let (_, off) = design("max-goal-off", "100");
    assert_eq!(off.iterations.worst_vertex_passes, 0);
    assert_eq!(off.distance_before_worst_vertex_passes, None);
    let (out, strict) = design("max-goal-strict", "1.5");
    eprintln!(
        "off: {:?}; strict: {:?} after {} passes, from {:?}",
        off.distance_optimized,
        strict.distance_optimized,
        strict.iterations.worst_vertex_passes,
        strict.distance_before_worst_vertex_passes
    );
    assert!(strict.iterations.worst_vertex_passes >= 1);
    // Before the passes, the same plate as without them.
    assert_eq!(
        strict.distance_before_worst_vertex_passes.as_ref(),
        Some(&off.distance_optimized)
    );
    assert!(strict.iterations.gauss_newton > off.iterations.gauss_newton);
    assert!(
        strict.distance_optimized.max_pct < 0.95 * off.distance_optimized.max_pct,
        "{:?} vs {:?}",
        strict.distance_optimized,
        off.distance_optimized
    );
    // What is written is the plate with the smaller maximum: simulated from the target it
    // lands where the report says.
    let target = mesh::read_obj(&out.join("target.obj")).unwrap();
    let simulated = out.join("resimulated.obj");
    let (code, err) = run(&[
        "simulate",
        out.join("plate.json").to_str().unwrap(),
        "--init",
        out.join("target.obj").to_str().unwrap(),
        "-o",
        simulated.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("saddle"), "{err}");
    let shape = mesh::read_obj(&simulated).unwrap();
    let d = shrink_morph::formats::report::distances(&target, &shape.positions).1;
    assert!(
        (d.max_pct - strict.distance_optimized.max_pct).abs() < 0.01,
        "{d:?} vs {:?}",
        strict.distance_optimized
    );
    for bad in ["0", "-1", "nan", "inf"] {
        let option = format!("--max-distance-goal={bad}");
        let (code, err) = run(&["design", "x.obj", &option]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("--max-distance-goal"), "{err}");
    }
}

/// The top (paper settings): its θ2 = 0 plate lands 6 / 53 % off, and Gauss-Newton from there
/// crawls (63 steps, the first 17 shortened by the line search); from the θ2 matched to the
/// target's curvature it takes 25 (docs/method.md, "The θ2 optimization's start").
#[test]
fn the_top_starts_from_its_curvature_matched_theta2_and_converges_in_fewer_steps() {
    let Some(dir) = common::paper_meshes::paper_meshes_or_skip() else {
        return;
    };
    let config = shrink_morph::design::DesignConfig {
        width_mm: 250.0,
        min_faces: 3584,
        robustness: false,
        ..Default::default()
    };
    let material =
        shrink_morph::profiles::load_material(shrink_morph::profiles::DEFAULT_MATERIAL).unwrap();
    let design = shrink_morph::design::compute(
        &dir.join("top.obj"),
        &config,
        &material,
        &shrink_morph::design::Silent,
    )
    .unwrap();
    let report = &design.report;
    let start = report.distance_start.as_ref().expect("the matched start");
    eprintln!(
        "start {:.3} / {:.3} %, θ2 = 0 {:.3} / {:.3} %, {} steps, optimized {:.3} / {:.3} %",
        start.avg_pct,
        start.max_pct,
        report.distance_initial.avg_pct,
        report.distance_initial.max_pct,
        report.iterations.gauss_newton,
        report.distance_optimized.avg_pct,
        report.distance_optimized.max_pct
    );
    assert!(report.iterations.gauss_newton <= 40);
    // As close as from θ2 = 0 (0.186 / 2.976 %).
    assert!(report.distance_optimized.avg_pct < 0.2 && report.distance_optimized.max_pct < 3.1);
}
