//! Physics tests of the forward simulation (METHOD.md §3; issue 3, item 5), the global
//! derivative checks of the model and the `simulate` command end to end.

mod common;
use common::{shrink_morph, temp_dir};

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use shrink_morph::formats::PlateFile;
use shrink_morph::mesh::Topology;
use shrink_morph::profiles::{load_material, Material, DEFAULT_MATERIAL};
use shrink_morph::simulate::{
    perturbed_flat_start, solve_equilibrium, Equilibrium, EquilibriumSolver, NewtonOptions,
    ShellModel,
};
use std::collections::HashMap;

type Mesh2 = (Vec<Vector2<f64>>, Vec<[usize; 3]>);

/// A rectangle `[0, w] × [0, h]` cut into squares of side `cell`, two triangles each (CCW),
/// diagonals alternating so the mesh has no preferred diagonal direction.
fn grid(w: f64, h: f64, cell: f64) -> Mesh2 {
    let nx = (w / cell).round() as usize;
    let ny = (h / cell).round() as usize;
    let mut pos = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            pos.push(Vector2::new(
                i as f64 * w / nx as f64,
                j as f64 * h / ny as f64,
            ));
        }
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i;
    let mut faces = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            if (i + j) % 2 == 0 {
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            } else {
                faces.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                faces.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    (pos, faces)
}

/// Equilateral lattice triangles of side `side` whose three vertices satisfy `inside`.
fn lattice_mesh(side: f64, extent: f64, inside: impl Fn(&Vector2<f64>) -> bool) -> Mesh2 {
    let a = Vector2::new(side, 0.0);
    let b = Vector2::new(0.5 * side, 0.5 * 3f64.sqrt() * side);
    let range = (2.0 * extent / side).ceil() as i64 + 2;
    let point = |i: i64, j: i64| a * i as f64 + b * j as f64;
    let mut index = HashMap::new();
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    for i in -range..range {
        for j in -range..range {
            for tri in [
                [(i, j), (i + 1, j), (i, j + 1)],
                [(i + 1, j), (i + 1, j + 1), (i, j + 1)],
            ] {
                if tri.iter().all(|&(p, q)| inside(&point(p, q))) {
                    faces.push(tri.map(|(p, q)| {
                        *index.entry((p, q)).or_insert_with(|| {
                            pos.push(point(p, q));
                            pos.len() - 1
                        })
                    }));
                }
            }
        }
    }
    (pos, faces)
}

fn material() -> Material {
    load_material(DEFAULT_MATERIAL).unwrap()
}

fn centroid2(pos: &[Vector2<f64>], f: &[usize; 3]) -> Vector2<f64> {
    f.iter().map(|&v| pos[v]).sum::<Vector2<f64>>() / 3.0
}

fn simulate(
    pos: &[Vector2<f64>],
    faces: &[[usize; 3]],
    theta1: &[f64],
    theta2: &[f64],
    mat: &Material,
) -> (ShellModel, Equilibrium) {
    let topo = Topology::build(pos.len(), faces).unwrap();
    let model = ShellModel::new(pos, faces, &topo, theta1, mat).unwrap();
    let x0 = perturbed_flat_start(&model);
    let eq = solve_equilibrium(&model, theta2, &x0, &NewtonOptions::default()).unwrap();
    assert!(eq.converged, "no convergence: decrement {}", eq.decrement);
    assert!(eq.decrement < 1e-6);
    (model, eq)
}

/// Mean curvature tensor `[[κ_path, τ], [τ, κ_across]]` (mm⁻¹, the model's sign convention:
/// negative when bending towards the normal), measured geometrically and independently of the
/// model's shape operator: a quadratic height function is fitted to the deformed vertices
/// within `radius_mm` (plate distance) of sample faces, in the frame of the deformed path
/// direction.
fn fitted_curvature(
    model: &ShellModel,
    x: &[Vector3<f64>],
    keep: impl Fn(Vector2<f64>) -> bool,
    radius_mm: f64,
) -> Matrix2<f64> {
    let plate = model.plate_positions();
    let mut sum = Matrix2::zeros();
    let mut count = 0;
    for (f, face) in model.faces().iter().enumerate() {
        let c = centroid2(plate, face);
        if !keep(c) || f % 7 != 0 {
            continue;
        }
        let fg = model.deformation_gradient(f, x);
        let centre = face.iter().map(|&v| x[v]).sum::<Vector3<f64>>() / 3.0;
        let normal = fg.column(0).cross(&fg.column(1)).normalize();
        let e1 = (fg.column(0) - normal * normal.dot(&fg.column(0))).normalize();
        let e2 = normal.cross(&e1);
        let mut ata = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        let mut atb = nalgebra::SVector::<f64, 6>::zeros();
        for (v, p) in plate.iter().enumerate() {
            if (p - c).norm() > radius_mm {
                continue;
            }
            let d = x[v] - centre;
            let (u, w, z) = (d.dot(&e1), d.dot(&e2), d.dot(&normal));
            let row = nalgebra::SVector::<f64, 6>::from([u * u, u * w, w * w, u, w, 1.0]);
            ata += row * row.transpose();
            atb += row * z;
        }
        let coef = ata.lu().solve(&atb).expect("fit is well posed");
        // II = [[2a, b], [b, 2c]] with respect to the normal; the model's Λ is −II.
        sum += -Matrix2::new(2.0 * coef[0], coef[1], coef[1], 2.0 * coef[2]);
        count += 1;
    }
    assert!(count > 10);
    sum / count as f64
}

#[test]
fn free_ribbon_stretches_and_curls_along_the_paths() {
    let mat = material();
    let h = mat.simulation_thickness_mm();
    let (l1, l2) = (mat.shrinkage.lambda1, mat.shrinkage.lambda2);
    let kappa = mat.shrinkage.delta_lambda / (l1 * h);
    assert!((kappa - 0.0321).abs() < 1e-3);
    let (pos, faces) = grid(80.0, 20.0, 1.0);
    let interior = |c: Vector2<f64>| c.x > 15.0 && c.x < 65.0 && c.y > 6.0 && c.y < 14.0;
    for phi_deg in [0.0f64, 30.0, 45.0, 90.0] {
        let phi = phi_deg.to_radians();
        let (model, eq) = simulate(
            &pos,
            &faces,
            &vec![phi; faces.len()],
            &vec![0.0; pos.len()],
            &mat,
        );
        let inner: Vec<usize> = (0..faces.len())
            .filter(|&f| interior(centroid2(&pos, &faces[f])))
            .collect();
        let mut stretch = Vector2::zeros();
        let mut curv = Matrix2::zeros();
        for &f in &inner {
            let fg = model.deformation_gradient(f, &eq.positions);
            stretch += Vector2::new(fg.column(0).norm(), fg.column(1).norm());
            curv += model.path_frame_curvature(f, &eq.positions);
        }
        stretch /= inner.len() as f64;
        curv /= inner.len() as f64;
        let fitted = fitted_curvature(&model, &eq.positions, interior, 3.0);
        eprintln!(
            "φ = {phi_deg}°: stretch {:.4} {:.4}, curvature (model) {:.5} {:.5} twist {:.5}, \
             (fit) {:.5} {:.5} twist {:.5}; expected {kappa:.5}",
            stretch.x,
            stretch.y,
            curv[(0, 0)],
            curv[(1, 1)],
            curv[(0, 1)],
            fitted[(0, 0)],
            fitted[(1, 1)],
            fitted[(0, 1)]
        );
        assert!(
            (stretch.x / l1 - 1.0).abs() < 0.02,
            "φ {phi_deg}: {stretch}"
        );
        assert!(
            (stretch.y / l2 - 1.0).abs() < 0.02,
            "φ {phi_deg}: {stretch}"
        );
        for c in [curv, fitted] {
            // Curls towards +z (negative in the model's convention) along the paths.
            assert!((-c[(0, 0)] / kappa - 1.0).abs() < 0.05, "φ {phi_deg}: {c}");
            assert!(c[(0, 1)].abs() < 0.05 * kappa, "φ {phi_deg}: twist {c}");
            // Across the paths: below 5 % at every angle (Grinspun's operator gave 11 % at
            // 30° and 45° on this grid; ours measured 0).
            assert!(c[(1, 1)].abs() < 0.05 * kappa, "φ {phi_deg}: across {c}");
        }
    }
}

/// Best rigid alignment (Kabsch) of `a` onto `b`: the largest remaining vertex distance.
fn rigid_distance(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    let ca = a.iter().sum::<Vector3<f64>>() / a.len() as f64;
    let cb = b.iter().sum::<Vector3<f64>>() / b.len() as f64;
    let mut cov = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        cov += (p - ca) * (q - cb).transpose();
    }
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    a.iter()
        .zip(b)
        .map(|(p, q)| (r * (p - ca) - (q - cb)).norm())
        .fold(0.0, f64::max)
}

#[test]
fn rotating_plate_and_paths_together_gives_the_same_shape() {
    let mat = material();
    let (pos, faces) = grid(30.0, 20.0, 1.25);
    let centre = Vector2::new(15.0, 10.0);
    // A varying path field and a varying θ2, so every term of the energy matters.
    let theta1: Vec<f64> = faces
        .iter()
        .map(|f| {
            let c = centroid2(&pos, f);
            0.05 * c.x + 0.4 * (c.y / 6.0).sin()
        })
        .collect();
    let theta2: Vec<f64> = pos.iter().map(|p| 0.2 * (p.x / 10.0).cos()).collect();
    let (_, reference) = simulate(&pos, &faces, &theta1, &theta2, &mat);
    let diagonal = (30.0f64.powi(2) + 20.0f64.powi(2)).sqrt();
    let z_extent = reference
        .positions
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max)
        - reference
            .positions
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
    assert!(
        z_extent > 1.0,
        "the plate must actually bend ({z_extent} mm)"
    );
    for angle_deg in [17.0f64, 45.0, 90.0] {
        let angle = angle_deg.to_radians();
        let rotated = rotate_points(&pos, angle, centre);
        let theta1_rot: Vec<f64> = theta1.iter().map(|t| t + angle).collect();
        let (_, eq) = simulate(&rotated, &faces, &theta1_rot, &theta2, &mat);
        let dist = rigid_distance(&eq.positions, &reference.positions);
        eprintln!("rotation {angle_deg}°: max distance {dist:.2e} mm");
        assert!(dist < 1e-3 * diagonal, "rotation {angle_deg}°: {dist} mm");
    }
}

/// Rotates plate points by `angle` about `centre`.
fn rotate_points(pos: &[Vector2<f64>], angle: f64, centre: Vector2<f64>) -> Vec<Vector2<f64>> {
    let r = nalgebra::Rotation2::new(angle);
    pos.iter().map(|p| centre + r * (p - centre)).collect()
}

/// `FᵀΛF` of every face of `plate` (θ1 = 0, so the path frame is the plate frame) placed
/// at `x`, and the model.
fn shape_model(plate: &[Vector2<f64>], faces: &[[usize; 3]]) -> ShellModel {
    let topo = Topology::build(plate.len(), faces).unwrap();
    ShellModel::new(plate, faces, &topo, &vec![0.0; faces.len()], &material()).unwrap()
}

#[test]
fn shape_operator_gives_inverse_radius_on_cylinders_and_spheres() {
    let radius = 20.0;
    // A plate wrapped isometrically around a cylinder of axis y: on a strip grid, the same
    // grid at 30° to the axis and an equilateral mesh at 17°, every interior face must see
    // 1/R around the circles and 0 along the axis (Grinspun's operator passes only the strip
    // case per face, the 30° grid only on average).
    let cases: [(&str, Mesh2, f64); 3] = [
        ("strip", grid(40.0, 40.0, 1.0), 0.0),
        ("grid at 30°", grid(40.0, 40.0, 1.0), 30.0),
        (
            "equilateral at 17°",
            lattice_mesh(1.0, 40.0, |p| {
                (p.x - 20.0).abs() < 20.0 && (p.y - 20.0).abs() < 20.0
            }),
            17.0,
        ),
    ];
    let centre = Vector2::new(20.0, 20.0);
    for (name, (pos, faces), angle_deg) in cases {
        let plate = rotate_points(&pos, angle_deg.to_radians(), centre);
        let x: Vec<Vector3<f64>> = plate
            .iter()
            .map(|p| {
                let a = (p.x - centre.x) / radius;
                Vector3::new(radius * a.sin(), p.y, radius * (1.0 - a.cos()))
            })
            .collect();
        let model = shape_model(&plate, &faces);
        let topo = Topology::build(plate.len(), &faces).unwrap();
        let mut worst: f64 = 0.0;
        let mut n = 0;
        for (f, face) in faces.iter().enumerate() {
            if topo.face_neighbors[f].iter().any(Option::is_none)
                || (centroid2(&plate, face) - centre).norm() > 15.0
            {
                continue;
            }
            // Plate x runs around the circles, plate y along the axis; bending towards the +z
            // normal is −1/R in the model's convention.
            let m = model.pulled_back_shape_operator(f, &x) * radius;
            let err = (m - Matrix2::new(-1.0, 0.0, 0.0, 0.0)).abs().max();
            assert!(err < 0.02, "{name} face {f}: {m}");
            worst = worst.max(err);
            n += 1;
        }
        assert!(n > 300, "{name}: {n} faces checked");
        eprintln!("cylinder, {name}: worst per-face error {worst:.5} (×1/R)");
    }

    // Sphere: the upper part of a subdivided icosahedron, its plate the azimuthal equidistant
    // map (not isometric: 10 % stretched around at the rim), outward normals: the shape
    // operator (FᵀF)⁻¹FᵀΛF is I/R.
    let (x_all, faces_all) = icosphere(radius, 4);
    let faces: Vec<[usize; 3]> = faces_all
        .into_iter()
        .filter(|f| f.iter().all(|&v| x_all[v].z > 0.5 * radius))
        .collect();
    let plate: Vec<Vector2<f64>> = x_all
        .iter()
        .map(|p| {
            let r = p.xy().norm();
            let arc = radius * (p.z / radius).clamp(-1.0, 1.0).acos();
            if r > 0.0 {
                p.xy() * (arc / r)
            } else {
                Vector2::zeros()
            }
        })
        .collect();
    let used: std::collections::HashSet<usize> = faces.iter().flatten().copied().collect();
    let model = shape_model(&plate, &faces);
    let topo = Topology::build(plate.len(), &faces).unwrap();
    let mut worst: f64 = 0.0;
    let mut mean = Matrix2::zeros();
    let mut n = 0;
    for f in 0..faces.len() {
        if topo.face_neighbors[f].iter().any(Option::is_none) {
            continue;
        }
        let fg = model.deformation_gradient(f, &x_all);
        let metric = fg.transpose() * fg;
        let op = metric.try_inverse().unwrap() * model.pulled_back_shape_operator(f, &x_all);
        let err = (op * radius - Matrix2::identity()).abs().max();
        worst = worst.max(err);
        mean += op * radius;
        n += 1;
    }
    mean /= n as f64;
    eprintln!(
        "sphere: {n} faces of {}, worst per-face error {worst:.4}, mean {mean}",
        used.len()
    );
    assert!(n > 200);
    // Per face the fit is first-order accurate on this irregular, non-isometric plate
    // (measured 2.3 %; Grinspun's operator errs by up to 20 % per face here).
    assert!(worst < 0.03, "sphere: worst per-face error {worst}");
    assert!((mean - Matrix2::identity()).abs().max() < 0.005, "{mean}");
}

/// Icosahedron subdivided `levels` times, projected onto the sphere of `radius`.
fn icosphere(radius: f64, levels: usize) -> (Vec<Vector3<f64>>, Vec<[usize; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut x: Vec<Vector3<f64>> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vector3::new(p[0], p[1], p[2]).normalize())
    .collect();
    let mut faces: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
        let mut next = Vec::new();
        for &[a, b, c] in &faces {
            let mut m = |i: usize, j: usize| {
                *mid.entry((i.min(j), i.max(j))).or_insert_with(|| {
                    x.push((0.5 * (x[i] + x[j])).normalize());
                    x.len() - 1
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            next.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        faces = next;
    }
    (x.into_iter().map(|p| p * radius).collect(), faces)
}

/// Sum of angle defects 2π − Σ angles over vertices within `radius_mm` (plate) of the
/// centre: the integrated Gaussian curvature there.
fn angle_defect(
    plate: &[Vector2<f64>],
    faces: &[[usize; 3]],
    x: &[Vector3<f64>],
    boundary: &[bool],
    radius_mm: f64,
) -> f64 {
    let mut angle_sum = vec![0.0; x.len()];
    for f in faces {
        for k in 0..3 {
            let (a, b, c) = (x[f[k]], x[f[(k + 1) % 3]], x[f[(k + 2) % 3]]);
            angle_sum[f[k]] += (b - a).angle(&(c - a));
        }
    }
    (0..x.len())
        .filter(|&v| !boundary[v] && plate[v].norm() < radius_mm)
        .map(|v| std::f64::consts::TAU - angle_sum[v])
        .sum()
}

#[test]
fn circular_paths_make_a_dome_and_radial_paths_a_saddle() {
    let mat = material();
    let (l1, l2) = (mat.shrinkage.lambda1, mat.shrinkage.lambda2);
    // Radial paths make a strong singularity at the centre (an excess angle of 5.4 rad), where
    // the exact Hessian is indefinite for most of the solve: a small disc keeps it quick.
    let disc_radius = 12.0;
    let (pos, faces) = lattice_mesh(1.25, disc_radius, |p| p.norm() <= disc_radius);
    let topo = Topology::build(pos.len(), &faces).unwrap();
    let boundary = topo.boundary_vertex_mask(pos.len());
    for (name, offset, predicted) in [
        // Paths along circles: the circumference shrinks by λ1, the radius grows by λ2, a
        // cone of total angle 2π·λ1/λ2 (defect 2π(1 − λ1/λ2) > 0).
        (
            "dome",
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::TAU * (1.0 - l1 / l2),
        ),
        // Radial paths: excess angle 2π(λ2/λ1 − 1), negative curvature.
        ("saddle", 0.0, std::f64::consts::TAU * (1.0 - l2 / l1)),
    ] {
        let theta1: Vec<f64> = faces
            .iter()
            .map(|f| {
                let c = centroid2(&pos, f);
                c.y.atan2(c.x) + offset
            })
            .collect();
        // The frustrated plate has several equilibria (a flat-ish, strained one among them):
        // the prediction is the lowest-energy one from a few starts, the perturbed flat plate
        // and shrunk plates with two and three waves around the centre.
        let model = ShellModel::new(&pos, &faces, &topo, &theta1, &mat).unwrap();
        let theta2 = vec![0.0; pos.len()];
        let waves = |count: f64| -> Vec<Vector3<f64>> {
            pos.iter()
                .map(|p| {
                    let z = 0.02 * p.norm_squared() * (count * p.y.atan2(p.x)).cos();
                    Vector3::new(l1 * p.x, l1 * p.y, z)
                })
                .collect()
        };
        let mut best: Option<(f64, f64)> = None;
        for (start, x0) in [
            ("flat", perturbed_flat_start(&model)),
            ("2 waves", waves(2.0)),
            ("3 waves", waves(3.0)),
        ] {
            let eq = solve_equilibrium(&model, &theta2, &x0, &NewtonOptions::default()).unwrap();
            assert!(
                eq.converged,
                "{name} from {start}: decrement {}",
                eq.decrement
            );
            let energy = model.energy(&eq.positions, &theta2).unwrap();
            let defect = angle_defect(&pos, &faces, &eq.positions, &boundary, 0.8 * disc_radius);
            eprintln!(
                "{name} from {start}: energy {energy:.3}, integrated Gaussian curvature \
                 {defect:.3} (metric predicts {predicted:.3})"
            );
            if best.is_none_or(|(e, _)| energy < e) {
                best = Some((energy, defect));
            }
        }
        let (_, defect) = best.unwrap();
        assert!(defect * predicted > 0.0, "{name}: wrong sign {defect}");
        if name == "dome" {
            assert!(
                (defect / predicted - 1.0).abs() < 0.2,
                "{name}: {defect} vs {predicted}"
            );
        } else {
            // The excess angle needs a wavy shell; bending stiffness leaves part of it as
            // in-plane strain (measured −4.93 of −5.42).
            assert!(defect / predicted > 0.75, "{name}: {defect} vs {predicted}");
        }
    }
}

#[test]
fn uniform_theta2_twists_a_square_plate_at_45_degrees_to_the_paths() {
    let mut mat = material();
    mat.shrinkage.delta_lambda = 0.0;
    // Small deflections (κ·w²/h ≲ 1): a larger or more twisted plate snaps to a cylinder along
    // one of the two directions instead, as bistable pre-stressed plates do.
    // An equilateral mesh: on a right-triangle grid aligned with the paths the twist bends only
    // the diagonals, which this triangle shape operator cannot combine into a pure twist.
    let (pos, faces) = lattice_mesh(0.5, 5.0, |p| p.x.abs() <= 5.0 && p.y.abs() <= 5.0);
    for theta1 in [0.0f64, 0.3, -1.0] {
        let theta2 = 0.02;
        let (model, eq) = simulate(
            &pos,
            &faces,
            &vec![theta1; faces.len()],
            &vec![theta2; pos.len()],
            &mat,
        );
        let mut curv = Matrix2::zeros();
        let mut n = 0;
        for (f, face) in faces.iter().enumerate() {
            let c = centroid2(&pos, face);
            if c.norm() < 3.0 {
                curv += model.path_frame_curvature(f, &eq.positions);
                n += 1;
            }
        }
        curv /= n as f64;
        let eig = nalgebra::SymmetricEigen::new(curv);
        let twist_sign = curv[(0, 1)].signum();
        eprintln!("θ1 {theta1}: curvature {curv}");
        for i in 0..2 {
            let v = eig.eigenvectors.column(i);
            let angle = v[1].atan2(v[0]).to_degrees().rem_euclid(180.0);
            let off45 = (angle - 45.0).abs().min((angle - 135.0).abs());
            eprintln!(
                "θ1 {theta1}: principal direction {angle:.1}° (κ = {:.4})",
                eig.eigenvalues[i]
            );
            // Measured: exactly 45° at θ1 = 0, 51° at θ1 = 0.3 (the lattice is not symmetric
            // about the paths); a frame error would put them θ1 away (28° or 62°, 102°).
            assert!(
                off45 < 8.0,
                "principal direction at {angle}° from the paths"
            );
        }
        // Opposite principal curvatures: a twist, not a dome or a cylinder.
        assert!(eig.eigenvalues[0] * eig.eigenvalues[1] < 0.0, "{curv}");
        assert!(curv[(0, 1)].abs() > 0.3 * curv[(0, 0)].abs().max(curv[(1, 1)].abs()));
        // The rest form asks for B̄01 of the sign of θ2 (λ2 > λ1): the twist follows it.
        let rest = model.rest_second_form(theta2);
        assert_eq!(twist_sign, rest[(0, 1)].signum());
    }
}

/// A small irregular plate with interior and boundary faces, bent and perturbed.
fn random_problem(seed: u64) -> (ShellModel, Vec<Vector3<f64>>, Vec<f64>) {
    let mut state = seed;
    let mut rnd = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
    };
    let (mut pos, faces) = grid(4.0, 3.0, 1.0);
    for p in pos.iter_mut() {
        *p += Vector2::new(0.15 * rnd(), 0.15 * rnd());
    }
    let theta1: Vec<f64> = (0..faces.len()).map(|_| 1.5 * rnd()).collect();
    let topo = Topology::build(pos.len(), &faces).unwrap();
    let model = ShellModel::new(&pos, &faces, &topo, &theta1, &material()).unwrap();
    let x: Vec<Vector3<f64>> = pos
        .iter()
        .map(|p| {
            Vector3::new(0.7 * p.x, 0.9 * p.y, 0.1 * (p.x - 2.0).powi(2))
                + Vector3::new(rnd(), rnd(), rnd()) * 0.05
        })
        .collect();
    let theta2: Vec<f64> = (0..pos.len()).map(|_| 0.5 * rnd()).collect();
    (model, x, theta2)
}

fn dense(m: &faer::sparse::SparseColMat<usize, f64>) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; m.ncols()]; m.nrows()];
    for (j, col) in (0..m.ncols()).map(|j| (j, m.val_of_col(j))) {
        for (i, v) in m.symbolic().row_idx_of_col_raw(j).iter().zip(col) {
            out[*i][j] += v;
        }
    }
    out
}

#[test]
fn global_gradient_and_hessians_match_finite_differences() {
    for seed in [1u64, 2] {
        let (model, x, theta2) = random_problem(seed);
        let n = x.len();
        let g = model.gradient(&x, &theta2).unwrap();
        let h = dense(&model.hessian_xx(&x, &theta2).unwrap());
        let hxt = dense(&model.hessian_x_theta2(&x, &theta2).unwrap());
        assert_eq!(hxt.len(), 3 * n);
        assert_eq!(hxt[0].len(), n);
        let step = 1e-6;
        let scale_g = g.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let scale_h = h.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        let moved = |i: usize, d: f64| {
            let mut y = x.clone();
            y[i / 3][i % 3] += d;
            y
        };
        for i in 0..3 * n {
            let (xp, xm) = (moved(i, step), moved(i, -step));
            let fd = (model.energy(&xp, &theta2).unwrap() - model.energy(&xm, &theta2).unwrap())
                / (2.0 * step);
            assert!(
                (fd - g[i]).abs() < 1e-6 * scale_g,
                "grad {i}: {fd} vs {}",
                g[i]
            );
            let gp = model.gradient(&xp, &theta2).unwrap();
            let gm = model.gradient(&xm, &theta2).unwrap();
            for j in 0..3 * n {
                let fd = (gp[j] - gm[j]) / (2.0 * step);
                assert!(
                    (fd - h[j][i]).abs() < 1e-6 * scale_h,
                    "hessian ({j},{i}): {fd} vs {}",
                    h[j][i]
                );
                assert!((h[i][j] - h[j][i]).abs() < 1e-9 * scale_h);
            }
        }
        let mut any = 0.0f64;
        for v in 0..n {
            let mut tp = theta2.clone();
            let mut tm = theta2.clone();
            tp[v] += step;
            tm[v] -= step;
            let gp = model.gradient(&x, &tp).unwrap();
            let gm = model.gradient(&x, &tm).unwrap();
            for i in 0..3 * n {
                let fd = (gp[i] - gm[i]) / (2.0 * step);
                assert!(
                    (fd - hxt[i][v]).abs() < 1e-6 * scale_h,
                    "mixed ({i},{v}): {fd} vs {}",
                    hxt[i][v]
                );
                any = any.max(hxt[i][v].abs());
            }
        }
        assert!(any > 1e-3, "the mixed Hessian must not vanish");
    }
}

#[test]
fn bad_model_inputs_are_errors() {
    let (pos, faces) = grid(2.0, 2.0, 1.0);
    let topo = Topology::build(pos.len(), &faces).unwrap();
    let mat = material();
    let theta1 = vec![0.0; faces.len()];
    assert!(ShellModel::new(&pos, &faces, &topo, &theta1[1..], &mat).is_err());
    let mut flat = pos.clone();
    flat[4] = (flat[0] + flat[8]) * 0.5;
    flat[1] = flat[0];
    assert!(ShellModel::new(&flat, &faces, &topo, &theta1, &mat).is_err());
    let mut nan = pos.clone();
    nan[3].x = f64::NAN;
    assert!(ShellModel::new(&nan, &faces, &topo, &theta1, &mat).is_err());
    let model = ShellModel::new(&pos, &faces, &topo, &theta1, &mat).unwrap();
    let x = perturbed_flat_start(&model);
    assert!(model.energy(&x[1..], &vec![0.0; pos.len()]).is_err());
    assert!(solve_equilibrium(&model, &[0.0], &x, &NewtonOptions::default()).is_err());
}

fn count_obj_vertices(path: &std::path::Path) -> usize {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("v "))
        .count()
}

#[test]
fn simulate_command_writes_the_equilibrium_and_rejects_bad_plates() {
    let dir = temp_dir("cmd");
    let (pos, faces) = grid(20.0, 6.0, 1.0);
    let plate = PlateFile::new(
        pos.iter().map(|p| [p.x, p.y]).collect(),
        faces.clone(),
        vec![0.2; faces.len()],
        vec![0.0; pos.len()],
        None,
    );
    let plate_path = dir.join("plate.json");
    plate.write(&plate_path).unwrap();
    let out = dir.join("shape.obj");
    let path = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let simulate = |args: &[String]| {
        let mut argv = vec!["simulate".to_string()];
        argv.extend(args.iter().cloned());
        shrink_morph(&argv.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (code, _, err) = simulate(&[path(&plate_path), "-o".into(), path(&out)]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(count_obj_vertices(&out), pos.len());
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.starts_with("f ")).count(),
        faces.len()
    );
    assert!(text.contains(&format!(
        "f {} {} {}",
        faces[0][0] + 1,
        faces[0][1] + 1,
        faces[0][2] + 1
    )));

    // Restarting from the equilibrium converges at once to the same shape.
    let again = dir.join("again.obj");
    let (code, _, err) = simulate(&[
        path(&plate_path),
        "--init".into(),
        path(&out),
        "--material".into(),
        DEFAULT_MATERIAL.into(),
        "-o".into(),
        path(&again),
    ]);
    assert_eq!(code, 0, "{err}");
    let iterations: usize = err
        .split("simulate: ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no iteration count in {err}"));
    assert!(iterations <= 1, "{iterations} iterations");

    // Bad inputs: exit code 2, no output written.
    type Corruption = Box<dyn Fn(&mut PlateFile)>;
    let cases: Vec<(&str, Corruption)> = vec![
        (
            "sizes",
            Box::new(|p: &mut PlateFile| {
                p.theta1.pop();
            }),
        ),
        (
            "index",
            Box::new(|p: &mut PlateFile| p.faces[3][1] = 10_000),
        ),
        (
            "degenerate",
            Box::new(|p: &mut PlateFile| {
                let f = p.faces[5];
                p.vertices[f[1]] = p.vertices[f[0]];
            }),
        ),
    ];
    for (name, corrupt) in cases {
        let mut bad = plate.clone();
        corrupt(&mut bad);
        let bad_path = dir.join(format!("bad-{name}.json"));
        bad.write(&bad_path).unwrap();
        let out_bad = dir.join(format!("bad-{name}.obj"));
        let (code, _, err) = simulate(&[path(&bad_path), "-o".into(), path(&out_bad)]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains("bad-"), "{name}: {err}");
        assert!(!out_bad.exists());
    }
    // NaN cannot be written as JSON; a literal NaN token is a JSON error (exit 2).
    let nan_path = dir.join("nan.json");
    let text = std::fs::read_to_string(&plate_path).unwrap();
    std::fs::write(&nan_path, text.replacen("0.2", "NaN", 1)).unwrap();
    let (code, _, err) = simulate(&[path(&nan_path), "-o".into(), path(&out)]);
    assert_eq!(code, 2, "{err}");
    // An initial shape with the wrong vertex count is an input error on that file.
    let short = dir.join("short.obj");
    std::fs::write(&short, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let never = dir.join("never.obj");
    let (code, _, err) = simulate(&[
        path(&plate_path),
        "--init".into(),
        path(&short),
        "-o".into(),
        path(&never),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("short.obj"), "{err}");
    assert!(!never.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A 40 mm disc with circular paths (θ1 = azimuth + 90°): the metric of a dome.
fn circular_path_disc(mat: &Material) -> ShellModel {
    let disc = shrink_morph::mesh::shapes::disc(20.0, 5).unwrap();
    let pos: Vec<Vector2<f64>> = disc.positions.iter().map(|p| p.xy()).collect();
    let topo = Topology::build(pos.len(), &disc.faces).unwrap();
    let theta1: Vec<f64> = disc
        .faces
        .iter()
        .map(|f| {
            let c = centroid2(&pos, f);
            c.y.atan2(c.x) + std::f64::consts::FRAC_PI_2
        })
        .collect();
    ShellModel::new(&pos, &disc.faces, &topo, &theta1, mat).unwrap()
}

#[test]
fn a_flat_strained_saddle_of_the_energy_is_reported_unstable_and_the_dome_stable() {
    // Circular paths: the metric of a dome. Without the layers' differential shrinkage (no
    // natural curl) the exactly flat plate is a stationary point by symmetry (no force leaves
    // the plane), strained in-plane, and unstable: buckling out of the plane lowers the
    // energy. The solver must say so, not call it an equilibrium like the dome that the
    // slightly perturbed start reaches.
    let mut mat = material();
    mat.shrinkage.delta_lambda = 0.0;
    let model = circular_path_disc(&mat);
    let pos = model.plate_positions();
    let theta2 = vec![0.0; pos.len()];
    let perturbed = perturbed_flat_start(&model);
    let flat: Vec<Vector3<f64>> = perturbed
        .iter()
        .map(|p| Vector3::new(p.x, p.y, 0.0))
        .collect();
    let options = NewtonOptions::default();
    let saddle = solve_equilibrium(&model, &theta2, &flat, &options).unwrap();
    assert!(saddle.converged, "decrement {}", saddle.decrement);
    let height = |x: &[Vector3<f64>]| x.iter().map(|p| p.z.abs()).fold(0.0, f64::max);
    assert!(
        height(&saddle.positions) < 1e-9,
        "the flat solve left the plane"
    );
    assert!(!saddle.stable, "a strained flat plate is called stable");
    let dome = solve_equilibrium(&model, &theta2, &perturbed, &options).unwrap();
    assert!(
        dome.converged && dome.stable,
        "the dome: converged {}, stable {}, decrement {}",
        dome.converged,
        dome.stable,
        dome.decrement
    );
    assert!(height(&dome.positions) > 1.0);
    let energy = |x: &[Vector3<f64>]| model.energy(x, &theta2).unwrap();
    assert!(energy(&dome.positions) < energy(&saddle.positions));

    // Nudged off the saddle, a solve leaves it for the dome; a line-search trial's solve
    // (`stop_when_snapping`) gives up instead, unconverged, within a few iterations.
    let nudged: Vec<Vector3<f64>> = saddle
        .positions
        .iter()
        .zip(&perturbed)
        .map(|(s, p)| Vector3::new(s.x, s.y, p.z))
        .collect();
    let left = solve_equilibrium(&model, &theta2, &nudged, &options).unwrap();
    assert!(
        left.converged && left.stable && height(&left.positions) > 1.0,
        "converged {} stable {} height {} after {} iterations",
        left.converged,
        left.stable,
        height(&left.positions),
        left.iterations
    );
    let trial = NewtonOptions {
        stop_when_snapping: true,
        ..NewtonOptions::default()
    };
    let snapping = solve_equilibrium(&model, &theta2, &nudged, &trial).unwrap();
    assert!(!snapping.converged, "the trial solve followed the snap");
    assert!(
        snapping.iterations < left.iterations,
        "{} iterations, {} for the full solve",
        snapping.iterations,
        left.iterations
    );

    // The adjoint at the saddle: no Cholesky, but the solver's LDLᵀ solves with the exact
    // Hessian (checked against a product with the assembled matrix over free coordinates).
    let mut solver = EquilibriumSolver::new(&model).unwrap();
    let x = &saddle.positions;
    assert!(!solver.factorize_hessian_at(&model, x, &theta2, 1e-10));
    assert!(solver.factorize_hessian_indefinite_at(&model, x, &theta2, 1e-10));
    let fixed = model.fixed_vertices();
    let free: Vec<usize> = (0..3 * x.len())
        .filter(|i| !fixed.contains(&(i / 3)))
        .collect();
    let mut slot = vec![usize::MAX; 3 * x.len()];
    for (k, &i) in free.iter().enumerate() {
        slot[i] = k;
    }
    let v: Vec<f64> = (0..free.len())
        .map(|k| ((k * 7) % 11) as f64 - 5.0)
        .collect();
    let mut hv = vec![0.0; free.len()];
    for (r, c, a) in shrink_morph::numerics::entries(&model.hessian_xx(x, &theta2).unwrap()) {
        if slot[r] != usize::MAX && slot[c] != usize::MAX {
            hv[slot[r]] += (a + if r == c { 1e-10 } else { 0.0 }) * v[slot[c]];
        }
    }
    let d = solver.solve_free(&hv);
    let error = d
        .iter()
        .zip(&v)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
    assert!(error < 1e-6 * norm, "relative error {}", error / norm);
}

#[test]
fn a_refused_solve_stops_before_its_last_iteration_and_an_accepted_one_is_unchanged() {
    use shrink_morph::simulate::REFUSAL_DECREMENT;
    let model = circular_path_disc(&material());
    let pos = model.plate_positions();
    let theta2 = vec![0.1; pos.len()];
    let start = perturbed_flat_start(&model);
    let options = NewtonOptions::default();
    let mut solver = EquilibriumSolver::new(&model).unwrap();
    let full = solver.solve(&model, &theta2, &start, &options).unwrap();
    assert!(full.converged && !full.gave_up && full.iterations > 2);

    // Never refused: the very same solve.
    let offered = std::cell::Cell::new(0);
    let never = |_: &[Vector3<f64>]| {
        offered.set(offered.get() + 1);
        false
    };
    let kept = solver
        .solve_unless(&model, &theta2, &start, &options, Some(&never))
        .unwrap();
    assert!(kept.converged && !kept.gave_up);
    assert_eq!(kept.iterations, full.iterations);
    assert_eq!(kept.positions, full.positions);
    // Offered only after full steps from small decrements: not on the way from the flat start.
    let late = full
        .history
        .iter()
        .filter(|(decrement, t, _)| *decrement < REFUSAL_DECREMENT && *t == 1.0)
        .count();
    assert_eq!(offered.get(), late);
    assert!(late >= 1 && late < full.iterations);

    // Always refused: it stops at the first offer, without the Hessian that would confirm
    // convergence there: where the same solve capped at as many iterations stops.
    let always = |_: &[Vector3<f64>]| true;
    let refused = solver
        .solve_unless(&model, &theta2, &start, &options, Some(&always))
        .unwrap();
    assert!(refused.gave_up && !refused.converged);
    assert!(refused.iterations < full.iterations);
    let (last_decrement, last_step, _) = *refused.history.last().unwrap();
    assert!(last_decrement < REFUSAL_DECREMENT && last_step == 1.0);
    let capped = NewtonOptions {
        max_iterations: refused.iterations,
        ..NewtonOptions::default()
    };
    let same = solver.solve(&model, &theta2, &start, &capped).unwrap();
    assert_eq!(same.positions, refused.positions);
    // Measured 0.002 mm from the equilibrium on this 40 mm disc (its last decrement 2.1e-3,
    // the next 4.3e-6).
    let apart = refused
        .positions
        .iter()
        .zip(&full.positions)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(apart < 0.01, "{apart} mm from the converged equilibrium");
}

#[test]
fn a_plate_with_its_designed_layer_angles_given_is_the_designed_plate() {
    // The printed-plate path (layer angles per face) and the designed stack (θ1 + t_k·θ2 from
    // the vertices' θ2) are one laminate: same energy and gradient; and θ2 no longer counts.
    let (model, x, theta2) = random_problem(3);
    let layers = model.layer_count();
    let angles: Vec<Vec<f64>> = model
        .faces()
        .iter()
        .enumerate()
        .map(|(f, face)| {
            let t2 = face.iter().map(|&v| theta2[v]).sum::<f64>() / 3.0;
            (0..layers)
                .map(|k| {
                    let t = k as f64 / (layers - 1) as f64 - 0.5;
                    // Add π to some: a line direction, not a vector.
                    model.theta1()[f]
                        + t * t2
                        + if f % 2 == 0 {
                            std::f64::consts::PI
                        } else {
                            0.0
                        }
                })
                .collect()
        })
        .collect();
    let mut printed = random_problem(3).0;
    printed.set_layer_angles(&angles).unwrap();
    let zeros = vec![0.0; theta2.len()];
    let (e_designed, e_printed) = (
        model.energy(&x, &theta2).unwrap(),
        printed.energy(&x, &zeros).unwrap(),
    );
    assert!(
        (e_designed - e_printed).abs() < 1e-9 * e_designed.abs(),
        "{e_designed} vs {e_printed}"
    );
    let (g1, g2) = (
        model.gradient(&x, &theta2).unwrap(),
        printed.gradient(&x, &theta2).unwrap(),
    );
    let scale = g1.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    assert!(g1
        .iter()
        .zip(&g2)
        .all(|(a, b)| (a - b).abs() < 1e-9 * scale));
    assert!(dense(&printed.hessian_x_theta2(&x, &theta2).unwrap())
        .iter()
        .flatten()
        .all(|v| *v == 0.0));
    // Wrong sizes are errors, not panics.
    assert!(printed.set_layer_angles(&angles[1..]).is_err());
    let mut short = angles.clone();
    short[0].pop();
    assert!(printed.set_layer_angles(&short).is_err());
}
