//! Remeshing a target to its working resolution (issue 25 item 2): a noisy 50,000-face
//! surface to at most `--max-faces` faces with its outline and shape kept, holes kept,
//! slivers improved, the same result on every run, and a design of a large target end to end.

mod common;

use nalgebra::Vector3;
use shrink_morph::mesh::remesh::{
    is_badly_shaped, mesh_min_angle_deg, sliver_area_fraction, NEEDLE_ANGLE_DEG,
    SLIVER_AREA_FRACTION,
};
use shrink_morph::mesh::{remesh, RemeshError, RemeshOptions, RemeshReport, Topology, TriMesh};

/// The tolerance docs/design.md states: the remeshed surface within one target edge length
/// of the input at every sampled point (the outline's detail finer than an edge is smoothed
/// away), and within 0.1 % of the bounding-box diagonal on average.
const MEAN_DEVIATION_PCT: f64 = 0.1;

fn within_tolerance(report: &RemeshReport, diagonal: f64) -> bool {
    report.deviation.max_mm <= report.target_edge_mm
        && report.boundary_deviation_mm <= report.target_edge_mm
        && 100.0 * report.deviation.mean_mm / diagonal < MEAN_DEVIATION_PCT
}

/// Holes as (centre x, centre y, radius) in mm.
type Holes<'a> = &'a [[f64; 3]];

/// A disc of radius 50 mm cut from an n × n grid whose vertices are jittered by ±35 % of a
/// cell and whose cells are split along a random diagonal, without the cells whose centre
/// is in a hole; heights: a spherical cap of radius 120 mm with 3 mm waves and noise uniform
/// in ±`noise_mm`/2. The outline and the holes are staircases of cells, as scanned and
/// voxel-made meshes have.
fn noisy_disc(n: usize, holes: Holes, noise_mm: f64) -> TriMesh {
    common::rough::rough_disc(&common::rough::RoughDisc {
        radius_mm: 50.0,
        cells: n,
        jitter: 0.35,
        noise_mm: noise_mm / (2.0 * 3f64.sqrt()),
        sphere_radius_mm: 120.0,
        waves_mm: 3.0,
        holes: holes.to_vec(),
        seed: 1,
    })
}

fn boundary_loops(mesh: &TriMesh) -> usize {
    Topology::build(mesh.vertex_count(), &mesh.faces)
        .expect("an oriented manifold")
        .boundary_loops
        .len()
}

fn remeshed(mesh: &TriMesh, target_faces: usize) -> (TriMesh, RemeshReport) {
    let options = RemeshOptions {
        target_faces,
        ..RemeshOptions::default()
    };
    remesh(mesh, &options).expect("the remeshing succeeds")
}

#[test]
fn a_noisy_50k_surface_is_remeshed_to_the_working_resolution_within_the_tolerance() {
    let input = noisy_disc(180, &[], 0.3);
    assert!(input.face_count() > 50_000, "{}", input.face_count());
    let (output, report) = remeshed(&input, 10_000);
    assert!(output.face_count() <= 10_000, "{}", output.face_count());
    assert!(output.face_count() >= 8_000, "{}", output.face_count());
    assert_eq!(boundary_loops(&output), 1);
    assert!(
        within_tolerance(&report, input.bounding_box_diagonal()),
        "{report:?}"
    );
    assert!(
        report.min_angle_after_deg > report.min_angle_before_deg,
        "{report:?}"
    );
    assert!(report.min_angle_after_deg > 15.0, "{report:?}");
    assert!(sliver_area_fraction(&output) < sliver_area_fraction(&input));
    assert!(
        report.corners <= 2,
        "a staircase outline has no corner at this resolution: {report:?}"
    );
}

#[test]
fn three_holes_stay_three_holes() {
    let holes = [[-20.0, 10.0, 9.0], [18.0, 15.0, 8.0], [0.0, -22.0, 10.0]];
    let input = noisy_disc(60, &holes, 0.0);
    assert_eq!(boundary_loops(&input), 4);
    let (output, report) = remeshed(&input, 1500);
    assert_eq!(boundary_loops(&output), 4);
    assert!(output.face_count() <= 1500);
    assert!(
        within_tolerance(&report, input.bounding_box_diagonal()),
        "{report:?}"
    );
}

/// A square plate of needles: each of 40 × 40 cells split into two triangles, the cells 10×
/// longer than wide, with a 90° corner at each end of the outline.
fn needles() -> TriMesh {
    let (nx, ny) = (40, 40);
    let index = |i: usize, j: usize| i * (ny + 1) + j;
    let positions = (0..=nx)
        .flat_map(|i| (0..=ny).map(move |j| Vector3::new(i as f64 * 2.0, j as f64 * 0.2, 0.0)))
        .collect();
    let faces = (0..nx)
        .flat_map(|i| (0..ny).map(move |j| (i, j)))
        .flat_map(|(i, j)| {
            let [a, b, c, d] = [
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            ];
            [[a, b, c], [a, c, d]]
        })
        .collect();
    TriMesh::new(positions, faces)
}

#[test]
fn slivers_are_improved_and_sharp_corners_kept() {
    let input = needles();
    assert!(sliver_area_fraction(&input) > 0.9);
    let (output, report) = remeshed(&input, input.face_count());
    assert!(mesh_min_angle_deg(&output) > 20.0, "{report:?}");
    assert!(sliver_area_fraction(&output) < 0.01);
    assert_eq!(report.corners, 4, "{report:?}");
    let (lo, hi) = output.bounding_box();
    assert!(
        (lo - Vector3::zeros()).norm() < 1e-9 && (hi - Vector3::new(80.0, 8.0, 0.0)).norm() < 1e-9
    );
    assert!(
        report.deviation.max_mm < 1e-9,
        "a plane stays a plane: {report:?}"
    );
}

/// On a surface as rough as a raw scan (noise as large as the cells), smoothing and
/// projection would fold or flatten faces; no remeshed face is narrower than a needle.
#[test]
fn a_rough_surface_is_remeshed_without_needles_or_folds() {
    let rough = common::rough::scan_like_cap(1, vec![]);
    let (output, report) = remeshed(&rough, rough.face_count());
    assert!(report.min_angle_after_deg > NEEDLE_ANGLE_DEG, "{report:?}");
    assert_eq!(boundary_loops(&output), 1);
}

/// One needle is enough: a fine cap with one vertex slid almost onto its neighbour has a
/// negligible area in slivers, yet it is remeshed.
#[test]
fn a_single_needle_makes_a_target_badly_shaped() {
    let mut cap = shrink_morph::mesh::shapes::spherical_cap_with_width(100.0, 10.0, 20).unwrap();
    assert!(!is_badly_shaped(&cap));
    let [a, b, _] = cap.faces[cap.face_count() / 2];
    let toward = cap.positions[b];
    let from = cap.positions[a];
    cap.positions[a] = from + 0.97 * (toward - from);
    assert!(mesh_min_angle_deg(&cap) < NEEDLE_ANGLE_DEG);
    assert!(sliver_area_fraction(&cap) < SLIVER_AREA_FRACTION);
    assert!(is_badly_shaped(&cap));
}

#[test]
fn the_result_is_the_same_on_every_run_and_thread_count() {
    let input = noisy_disc(60, &[[0.0, 0.0, 10.0]], 0.3);
    let (first, _) = remeshed(&input, 2000);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (single, _) = pool.install(|| remeshed(&input, 2000));
    assert_eq!(first, single);
    assert_eq!(first, remeshed(&input, 2000).0);
}

/// Designs a 12,000-face noisy cap through the command line with `--max-faces 3000`: the
/// target is remeshed, `report.json` says how, and `target.obj` is the remeshed target.
#[test]
#[cfg_attr(debug_assertions, ignore = "a whole design: run with --release")]
fn a_target_above_max_faces_designs_end_to_end_at_the_working_resolution() {
    let dir = common::temp_dir("remesh-design");
    let target = dir.join("noisy.obj");
    shrink_morph::mesh::write_obj(&target, &noisy_disc(88, &[], 0.3)).unwrap();
    let out = dir.join("out");
    common::design_file_40mm(&target, &out, &["--max-faces", "3000", "--no-robustness"]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let remeshing = &report["remeshing"];
    assert!(
        remeshing["input_faces"].as_u64().unwrap() > 12_000,
        "{remeshing}"
    );
    let faces = remeshing["output_faces"].as_u64().unwrap();
    assert!(
        faces <= 3000 && faces == report["faces"].as_u64().unwrap(),
        "{report}"
    );
    let edge = remeshing["target_edge_mm"].as_f64().unwrap();
    assert!(
        remeshing["max_deviation_mm"].as_f64().unwrap() <= edge,
        "{remeshing}"
    );
    assert!(remeshing["mean_deviation_pct"].as_f64().unwrap() < MEAN_DEVIATION_PCT);
    let written = shrink_morph::mesh::read_obj(&out.join("target.obj")).unwrap();
    assert_eq!(written.face_count() as u64, faces);
}

#[test]
fn max_faces_below_min_faces_is_refused_with_the_flag_named() {
    let dir = common::temp_dir("remesh-flag");
    let target = common::small_target(&dir);
    let (code, _, err) = common::shrink_morph(&[
        "design",
        target.to_str().unwrap(),
        "--min-faces",
        "2000",
        "--max-faces",
        "1000",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--max-faces must be at least the minimum face count (2000)"),
        "{err}"
    );
}

/// The paper's models are neither above the default `--max-faces` nor badly shaped, so their
/// designs (and golden files) are those of before the remeshing existed.
#[test]
fn the_paper_models_are_left_as_they_are() {
    let Some(dir) = common::paper_meshes::paper_meshes_or_skip() else {
        return;
    };
    for name in [
        "saddle",
        "beetle",
        "face",
        "top",
        "hat",
        "hemisphere",
        "hemisphere-big",
    ] {
        let mesh = shrink_morph::mesh::read_obj(&dir.join(format!("{name}.obj"))).unwrap();
        assert!(
            mesh.face_count() <= shrink_morph::design::DEFAULT_MAX_FACES,
            "{name}"
        );
        assert!(
            !is_badly_shaped(&mesh),
            "{name}: {}",
            sliver_area_fraction(&mesh)
        );
    }
}

#[test]
fn an_empty_or_non_manifold_mesh_is_refused_with_a_typed_error() {
    let options = RemeshOptions::default();
    assert!(matches!(
        remesh(&TriMesh::default(), &options),
        Err(RemeshError::Empty { .. })
    ));
    let fan = noisy_disc(4, &[], 0.0);
    let mut bow_tie = fan.clone();
    let shift = Vector3::new(200.0, 0.0, 0.0);
    let offset = bow_tie.positions.len();
    bow_tie
        .positions
        .extend(fan.positions.iter().map(|p| p + shift));
    bow_tie
        .faces
        .extend(fan.faces.iter().map(|f| f.map(|v| v + offset)));
    // Two faces through one edge the other way round: not an oriented manifold.
    let [a, b, c] = bow_tie.faces[0];
    bow_tie.faces.push([a, b, c + offset]);
    assert!(matches!(
        remesh(&bow_tie, &options),
        Err(RemeshError::Topology(_))
    ));
}
