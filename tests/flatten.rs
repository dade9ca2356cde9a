//! Flattening tests (issue 4, item 7): isometric ARAP on a developable patch, anisotropic
//! singular values on the hemisphere, smoothing, orientation of mirrored inputs, θ1 as a
//! line field, meshes with holes, and every shared mesh producing a valid plate.

use std::f64::consts::PI;

use nalgebra::{Matrix3x2, Vector2, Vector3};
use shrink_morph::flatten::geometry::{signed_area_2d, singular_values, SurfaceFrames};
use shrink_morph::flatten::local_global::LocalGlobalSolver;
use shrink_morph::flatten::tutte::tutte_embedding;
use shrink_morph::flatten::{
    flatten, plate_extent, scale_to_width, theta_dirichlet_energy, FlattenOptions, Flattening,
};
use shrink_morph::mesh::{Topology, TriMesh};
use shrink_morph::Error;

mod common;

const LAMBDA1: f64 = 0.58;
const LAMBDA2: f64 = 1.08;

/// The paper's mesh `name` scaled to `width_mm`, or `None` (skip noted) without them.
fn load(name: &str, width_mm: f64) -> Option<TriMesh> {
    let dir = common::paper_meshes::paper_meshes_or_skip()?;
    let mesh = shrink_morph::mesh::read_obj(&dir.join(format!("{name}.obj"))).unwrap();
    Some(scale_to_width(&mesh, width_mm).unwrap())
}

fn run(mesh: &TriMesh, width_mm: f64, wd: f64) -> Flattening {
    let topology = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
    let options = FlattenOptions {
        width_mm,
        smoothing_wd: wd,
        ..FlattenOptions::default()
    };
    flatten(mesh, &topology, LAMBDA1, LAMBDA2, &options).unwrap()
}

/// A grid on a cylinder of radius `r` (mm): `n` cells around an arc of `arc` rad, `m` cells
/// along a height `h`; counter-clockwise seen from outside.
fn cylinder_patch(r: f64, arc: f64, h: f64, n: usize, m: usize) -> TriMesh {
    let mut positions = Vec::new();
    for j in 0..=m {
        for i in 0..=n {
            let a = arc * (i as f64 / n as f64 - 0.5);
            positions.push(Vector3::new(
                r * a.sin(),
                h * j as f64 / m as f64,
                r * a.cos(),
            ));
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let mut faces = Vec::new();
    for j in 0..m {
        for i in 0..n {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(positions, faces)
}

/// Asserts the structural validity of a plate: finite, counter-clockwise, width respected.
fn assert_valid_plate(result: &Flattening, width_mm: f64) {
    assert!(result
        .plate_positions
        .iter()
        .all(|p| p.x.is_finite() && p.y.is_finite()));
    for f in &result.target.faces {
        assert!(
            signed_area_2d(&result.plate_positions, f) > 0.0,
            "plate face {f:?} is not counter-clockwise"
        );
    }
    assert!((plate_extent(&result.plate_positions) - width_mm).abs() < 1e-9 * width_mm);
    assert_eq!(result.theta1.len(), result.target.faces.len());
    for &t in &result.theta1 {
        assert!(
            t > -PI / 2.0 && t <= PI / 2.0,
            "θ1 = {t} outside (−π/2, π/2]"
        );
    }
}

#[test]
fn developable_cylinder_patch_flattens_isometrically_under_arap() {
    let mesh = cylinder_patch(30.0, 1.6, 40.0, 24, 16);
    let topology = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
    let frames = SurfaceFrames::new(&mesh.positions, &mesh.faces).unwrap();
    let mut plate =
        tutte_embedding(&mesh.positions, &mesh.faces, &topology.boundary_loops).unwrap();
    // The Tutte map of a rectangle onto a circle is far from isometric: the test is that
    // ARAP removes that distortion, not that it was never there.
    let tutte_worst = (0..frames.face_count())
        .map(|f| {
            let (b, s) = singular_values(frames.invariants(f, &plate));
            (b - 1.0).abs().max((s - 1.0).abs())
        })
        .fold(0.0, f64::max);
    assert!(tutte_worst > 0.1);
    let mut solver = LocalGlobalSolver::new(&frames, mesh.positions.len()).unwrap();
    let report = solver.solve(&mut plate, 1.0, 1.0, 1e-10, 20_000);
    assert!(report.converged, "ARAP did not converge: {report:?}");
    for f in 0..frames.face_count() {
        let (big, small) = singular_values(frames.invariants(f, &plate));
        assert!(
            (big - 1.0).abs() < 1e-3 && (small - 1.0).abs() < 1e-3,
            "face {f}: σ = ({big}, {small})"
        );
    }
}

#[test]
fn anderson_accelerated_local_global_reaches_the_plain_fixed_point_in_fewer_iterations() {
    // ARAP on a doubly curved patch (the hemisphere): the fixed point is not isometric.
    // (Anisotropic targets from this start have several fixed points, one per anisotropy
    // layout, so which one a run reaches is not a property of the acceleration.)
    let Some(mesh) = load("hemisphere", 150.0) else {
        return;
    };
    let topology = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
    let frames = SurfaceFrames::new(&mesh.positions, &mesh.faces).unwrap();
    let start = tutte_embedding(&mesh.positions, &mesh.faces, &topology.boundary_loops).unwrap();
    let mut solver = LocalGlobalSolver::new(&frames, mesh.positions.len()).unwrap();
    let mut plain = start.clone();
    let plain_report = solver.solve(&mut plain, 1.0, 1.0, 1e-10, 20_000);
    let mut accelerated = start;
    solver.set_anderson_memory(5);
    let accelerated_report = solver.solve(&mut accelerated, 1.0, 1.0, 1e-10, 20_000);
    assert!(plain_report.converged && accelerated_report.converged);
    assert!(
        2 * accelerated_report.iterations < plain_report.iterations,
        "accelerated {} vs plain {} iterations",
        accelerated_report.iterations,
        plain_report.iterations
    );
    // Same fixed point: per-face singular values agree (the plates may differ by a rigid
    // motion about the pinned vertex only if the fixed point were not unique).
    for f in 0..frames.face_count() {
        let (pb, ps) = singular_values(frames.invariants(f, &plain));
        let (ab, as_) = singular_values(frames.invariants(f, &accelerated));
        assert!(
            (pb - ab).abs() < 1e-6 && (ps - as_).abs() < 1e-6,
            "face {f}: plain ({pb}, {ps}) vs accelerated ({ab}, {as_})"
        );
    }
}

#[test]
fn hemisphere_anisotropic_singular_values_within_measured_tolerance() {
    // Measured (hemisphere.obj, 812 faces, width 150 mm, wD = 0, defaults):
    // |σ_big − 1/λ1| mean 0.00943, max 0.0736; |σ_small − 1/λ2| mean 0.00465, max 0.0220.
    // Bounds are these plus 20 %: a hemisphere is not reachable exactly (its area and
    // curvature cannot all come from one in-plane shrink field), so they are not zero.
    let Some(mesh) = load("hemisphere", 150.0) else {
        return;
    };
    let result = run(&mesh, 150.0, 0.0);
    assert_valid_plate(&result, 150.0);
    let d = &result.distortion;
    eprintln!(
        "hemisphere distortion: {d:?}, iterations {:?}",
        result.iterations
    );
    assert!(result.iterations.anisotropic_converged);
    assert!(
        d.big_mean < 0.00943 * 1.2 && d.big_max < 0.0736 * 1.2,
        "{d:?}"
    );
    assert!(
        d.small_mean < 0.00465 * 1.2 && d.small_max < 0.0220 * 1.2,
        "{d:?}"
    );
}

#[test]
fn smoothing_lowers_theta_dirichlet_energy_and_keeps_distortion_bounded() {
    let Some(mesh) = load("hemisphere", 150.0) else {
        return;
    };
    let topology = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
    let plain = run(&mesh, 150.0, 0.0);
    // wD in the paper's units (mm² of target area): 1000 here is about the weight the
    // normalized energy would call 0.08.
    let smooth = run(&mesh, 150.0, 1000.0);
    assert_valid_plate(&smooth, 150.0);
    let e_plain = theta_dirichlet_energy(&plain.target, &topology, &plain.theta1);
    let e_smooth = theta_dirichlet_energy(&smooth.target, &topology, &smooth.theta1);
    eprintln!(
        "θ1 Dirichlet: {e_plain} → {e_smooth}; distortion {:?} → {:?}",
        plain.distortion, smooth.distortion
    );
    assert!(e_smooth < 0.5 * e_plain, "{e_plain} → {e_smooth}");
    // Bounded: the smoothed plate still stretches every face in the right sense.
    let d = &smooth.distortion;
    assert!(d.big_mean < 0.15 && d.small_mean < 0.15, "{d:?}");
    assert!(d.big_max < 0.6 && d.small_max < 0.6, "{d:?}");
}

#[test]
fn smoothing_weight_is_in_the_papers_area_units() {
    // The paper's energy Σ ½A_f·distortion² + wD Σ w_e sin²: lengths ×2 make areas ×4, so
    // the same plate (up to scale) needs wD ×4, and the paper's wD = 0.1 is a light touch
    // on a 150 mm model.
    let Some(big) = load("hemisphere", 150.0) else {
        return;
    };
    let Some(small) = load("hemisphere", 75.0) else {
        return;
    };
    let plain = run(&big, 150.0, 0.0);
    let light = run(&big, 150.0, 0.1);
    let a = run(&big, 150.0, 1000.0);
    let b = run(&small, 75.0, 250.0);
    let worst = a
        .theta1
        .iter()
        .zip(&b.theta1)
        .map(|(x, y)| {
            // θ is a line direction: compare doubled angles.
            let d = 2.0 * (x - y);
            d.sin().atan2(d.cos()).abs() / 2.0
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "θ1 differs by {worst} rad between the scales");
    assert!((a.distortion.big_mean - b.distortion.big_mean).abs() < 1e-4);
    // Both plates have the width as their extent, so they coincide point by point.
    let gap = a
        .plate_positions
        .iter()
        .zip(&b.plate_positions)
        .map(|(p, q)| (p - 2.0 * q).norm())
        .fold(0.0, f64::max);
    assert!(gap < 1e-2, "plates differ by {gap} mm");
    // A light touch: the paper's 0.1 keeps the distortion of wD = 0 within 10 %, where
    // 1000 trades distortion for smoothness.
    assert!(light.distortion.big_mean < 1.1 * plain.distortion.big_mean + 1e-3);
    assert!(a.distortion.big_mean > 2.0 * plain.distortion.big_mean);
}

#[test]
fn mirrored_or_rewound_input_still_gives_counter_clockwise_plates() {
    let Some(mesh) = load("hemisphere", 150.0) else {
        return;
    };
    let original = run(&mesh, 150.0, 0.0);
    // Mirror image of the target (same faces, x → −x).
    let mut mirrored = mesh.clone();
    for p in &mut mirrored.positions {
        p.x = -p.x;
    }
    let m = run(&mirrored, 150.0, 0.0);
    assert_valid_plate(&m, 150.0);
    // Reversed winding of every face (the normals point the other way).
    let mut rewound = mesh.clone();
    for f in &mut rewound.faces {
        f.swap(1, 2);
    }
    let r = run(&rewound, 150.0, 0.0);
    assert_valid_plate(&r, 150.0);
    // The same surface, so the same quality of flattening.
    for other in [&m, &r] {
        assert!((other.distortion.big_mean - original.distortion.big_mean).abs() < 2e-3);
        assert!((other.distortion.small_mean - original.distortion.small_mean).abs() < 2e-3);
    }
}

#[test]
fn theta1_is_the_smallest_eigenvector_of_ftf_as_a_line() {
    let Some(mesh) = load("saddle", 100.0) else {
        return;
    };
    let result = run(&mesh, 100.0, 0.0);
    assert_valid_plate(&result, 100.0);
    let p = &result.plate_positions;
    let x = &result.target.positions;
    for (f, face) in result.target.faces.iter().enumerate() {
        let [a, b, c] = *face;
        // F maps plate edges to surface edges: F [p_b − p_a, p_c − p_a] = [x_b − x_a, …].
        let plate_edges = nalgebra::Matrix2::from_columns(&[p[b] - p[a], p[c] - p[a]]);
        let surface_edges = Matrix3x2::from_columns(&[x[b] - x[a], x[c] - x[a]]);
        let jac = surface_edges * plate_edges.try_inverse().unwrap();
        let eig = (jac.transpose() * jac).symmetric_eigen();
        let k = if eig.eigenvalues[0] < eig.eigenvalues[1] {
            0
        } else {
            1
        };
        let v: Vector2<f64> = eig.eigenvectors.column(k).into();
        let expected = v.y.atan2(v.x);
        // Compare lines through doubled angles: θ and θ + π are the same direction.
        let t = result.theta1[f];
        let mismatch = (2.0 * (t - expected)).sin().abs() + (1.0 - (2.0 * (t - expected)).cos());
        assert!(
            mismatch < 1e-8,
            "face {f}: θ1 {t} vs eigenvector {expected}"
        );
    }
}

#[test]
fn theta_energy_treats_theta_and_theta_plus_pi_alike() {
    let Some(mesh) = load("saddle", 100.0) else {
        return;
    };
    let topology = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
    let result = run(&mesh, 100.0, 0.0);
    let shifted: Vec<f64> = result
        .theta1
        .iter()
        .enumerate()
        .map(|(f, t)| {
            if f % 3 == 0 {
                t + PI
            } else {
                t - PI * (f % 2) as f64
            }
        })
        .collect();
    let e0 = theta_dirichlet_energy(&result.target, &topology, &result.theta1);
    let e1 = theta_dirichlet_energy(&result.target, &topology, &shifted);
    assert!(e0 > 0.0);
    assert!((e0 - e1).abs() < 1e-9 * e0);
}

#[test]
fn surface_with_a_hole_flattens() {
    // A cylinder patch with an interior cell block removed: two boundary loops.
    let mut mesh = cylinder_patch(30.0, 1.6, 40.0, 16, 12);
    let n = 16;
    mesh.faces.retain(|f| {
        let (i, j) = (f[0] % (n + 1), f[0] / (n + 1));
        !((6..10).contains(&i) && (4..8).contains(&j))
    });
    // Drop the vertices inside the hole and renumber.
    let mut new_index = vec![usize::MAX; mesh.positions.len()];
    let mut positions = Vec::new();
    for f in &mut mesh.faces {
        for v in f.iter_mut() {
            if new_index[*v] == usize::MAX {
                new_index[*v] = positions.len();
                positions.push(mesh.positions[*v]);
            }
            *v = new_index[*v];
        }
    }
    mesh.positions = positions;
    let topology = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
    assert_eq!(topology.boundary_loops.len(), 2);
    let options = FlattenOptions {
        width_mm: 80.0,
        smoothing_wd: 0.05,
        ..FlattenOptions::default()
    };
    let result = flatten(&mesh, &topology, LAMBDA1, LAMBDA2, &options).unwrap();
    assert_valid_plate(&result, 80.0);
    // A developable patch can take the anisotropic metric almost exactly.
    assert!(result.distortion.big_max < 0.05, "{:?}", result.distortion);
}

#[test]
fn every_shared_mesh_gives_a_valid_plate() {
    for (name, width, wd) in [
        ("hemisphere", 150.0, 0.1),
        ("hemisphere-big", 150.0, 0.1),
        ("saddle", 100.0, 0.0),
        ("beetle", 200.0, 0.0),
        ("face", 200.0, 0.1),
        ("top", 250.0, 0.0),
        ("hat", 100.0, 0.1),
    ] {
        let Some(mesh) = load(name, width) else {
            return;
        };
        let result = run(&mesh, width, wd);
        assert_valid_plate(&result, width);
        let d = &result.distortion;
        assert!(
            d.big_mean < 0.2 && d.small_mean < 0.2,
            "{name}: distortion {d:?}"
        );
        // The target keeps its proportions: scaled by one factor.
        let ratio = result.target.bounding_box_diagonal() / mesh.bounding_box_diagonal();
        assert!((ratio - result.final_scale).abs() < 1e-9 * ratio);
    }
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let mesh = cylinder_patch(30.0, 1.0, 20.0, 4, 4);
    let topology = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
    let options = FlattenOptions::default();
    // λ1 must be the shrinking ratio, below λ2.
    assert!(matches!(
        flatten(&mesh, &topology, 1.08, 0.58, &options),
        Err(Error::Usage(_))
    ));
    let bad_width = FlattenOptions {
        width_mm: -1.0,
        ..FlattenOptions::default()
    };
    assert!(matches!(
        flatten(&mesh, &topology, LAMBDA1, LAMBDA2, &bad_width),
        Err(Error::Usage(_))
    ));
    // A zero-area face.
    let mut flat = mesh.clone();
    let [a, b, _] = flat.faces[3];
    flat.positions[flat.faces[3][2]] = 0.5 * (flat.positions[a] + flat.positions[b]);
    assert!(matches!(
        flatten(&flat, &topology, LAMBDA1, LAMBDA2, &options),
        Err(Error::Computation { .. })
    ));
    // A vertex that no face uses.
    let mut loose = mesh.clone();
    loose.positions.push(Vector3::new(5.0, 5.0, 5.0));
    assert!(matches!(
        flatten(&loose, &topology, LAMBDA1, LAMBDA2, &options),
        Err(Error::Computation { .. })
    ));
    // A closed surface (tetrahedron) has no boundary.
    let tet = TriMesh::new(
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
        ],
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
    );
    let tet_topology = Topology::build(4, &tet.faces).unwrap();
    assert!(matches!(
        flatten(&tet, &tet_topology, LAMBDA1, LAMBDA2, &options),
        Err(Error::Computation { .. })
    ));
}

#[test]
fn rough_scan_like_surfaces_flatten_without_turned_over_faces() {
    // Without the injective steps, local/global turned faces of both over.
    for (seed, holes) in [
        (1, vec![]),
        (
            2,
            vec![[-20.0, 10.0, 9.0], [18.0, 15.0, 8.0], [0.0, -22.0, 10.0]],
        ),
    ] {
        let mesh = common::rough::scan_like_cap(seed, holes);
        let result = run(&mesh, 100.0, 0.0);
        assert_valid_plate(&result, 100.0);
    }
}
