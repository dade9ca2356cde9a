//! `design` end to end on a small cap we generate: every CONTRACT file is written, the
//! optimization improves on θ2 = 0, and bad input writes nothing.

mod common;
use common::{shrink_morph, temp_dir};

use shrink_morph::formats::{PathsFile, PlateFile, Report};
use shrink_morph::mesh::{self, shapes};

/// Exit code and stderr of `shrink-morph ARGS`.
fn run(args: &[&str]) -> (i32, String) {
    let (code, _, err) = shrink_morph(args);
    (code, err)
}

#[test]
fn design_writes_every_contract_file_and_improves_the_shape() {
    let dir = temp_dir("cap");
    let target = dir.join("cap.obj");
    mesh::write_obj(
        &target,
        &shapes::spherical_cap_with_width(40.0, 6.0, 5).unwrap(),
    )
    .unwrap();
    let out = dir.join("out");
    let (code, err) = run(&[
        "design",
        target.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
        "--width",
        "40",
        "--min-faces",
        "100",
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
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
