//! Physics tests of the forward simulation (METHOD.md §3; issue 3, item 5).

use nalgebra::{Matrix2, Vector2, Vector3};
use shrink_morph::mesh::Topology;
use shrink_morph::profiles::{load_material, Material, DEFAULT_MATERIAL};
use shrink_morph::simulate::{
    perturbed_flat_start, solve_equilibrium, Equilibrium, NewtonOptions, ShellModel,
};

/// A rectangle `[0, w] × [0, h]` cut into squares of side `cell`, two triangles each (CCW).
fn grid(w: f64, h: f64, cell: f64) -> (Vec<Vector2<f64>>, Vec<[usize; 3]>) {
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
            // Alternate the diagonal so the mesh has no preferred diagonal direction.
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

/// A rectangle `[0, w] × [0, h]` covered by near-equilateral triangles of side about `side`
/// (rows offset by half a side; the ends of odd rows are clipped to the rectangle).
fn equilateral_grid(w: f64, h: f64, side: f64) -> (Vec<Vector2<f64>>, Vec<[usize; 3]>) {
    let nx = (w / side).round() as usize;
    let ny = (h / (side * 3f64.sqrt() / 2.0)).round() as usize;
    let dx = w / nx as f64;
    let dy = h / ny as f64;
    let mut pos = Vec::new();
    let mut rows: Vec<Vec<usize>> = Vec::new();
    for j in 0..=ny {
        let mut row = Vec::new();
        let y = j as f64 * dy;
        if j % 2 == 0 {
            for i in 0..=nx {
                row.push(pos.len());
                pos.push(Vector2::new(i as f64 * dx, y));
            }
        } else {
            row.push(pos.len());
            pos.push(Vector2::new(0.0, y));
            for i in 0..nx {
                row.push(pos.len());
                pos.push(Vector2::new((i as f64 + 0.5) * dx, y));
            }
            row.push(pos.len());
            pos.push(Vector2::new(w, y));
        }
        rows.push(row);
    }
    let mut faces = Vec::new();
    for j in 0..ny {
        let (even, odd, even_below) = if j % 2 == 0 {
            (&rows[j], &rows[j + 1], true)
        } else {
            (&rows[j + 1], &rows[j], false)
        };
        let mut push = |t: [usize; 3]| {
            faces.push(if even_below { t } else { [t[0], t[2], t[1]] });
        };
        // Even rows hold points at i·dx; odd rows at 0, (i + ½)·dx and w.
        for i in 0..nx {
            push([even[i], even[i + 1], odd[i + 1]]);
        }
        for i in 0..=nx {
            push([even[i], odd[i + 1], odd[i]]);
        }
    }
    (pos, faces)
}

/// A ribbon `[0, w] × [0, h]` meshed so that its triangles become near-equilateral with sides
/// of about `side` after shrinking by λ1 along `phi` and λ2 across it, as the simulated plates
/// of the design pipeline (whose deformed mesh is the well-shaped target) are: lattice
/// triangles mapped to the plate, kept when inside the rectangle (ragged free edges).
fn prestretched_ribbon(
    w: f64,
    h: f64,
    side: f64,
    phi: f64,
    lambda: (f64, f64),
) -> (Vec<Vector2<f64>>, Vec<[usize; 3]>) {
    let rot = nalgebra::Rotation2::new(phi);
    let stretch = nalgebra::Matrix2::new(1.0 / lambda.0, 0.0, 0.0, 1.0 / lambda.1);
    let map = rot.matrix() * stretch * rot.matrix().transpose();
    let inv = map.try_inverse().unwrap();
    let a = Vector2::new(side, 0.0);
    let b = Vector2::new(0.5 * side, 0.5 * 3f64.sqrt() * side);
    let lattice = nalgebra::Matrix2::from_columns(&[a, b]);
    let to_ij = (inv_lattice(&lattice)) * inv;
    // Range of lattice indices covering the rectangle.
    let corners = [
        Vector2::new(0.0, 0.0),
        Vector2::new(w, 0.0),
        Vector2::new(0.0, h),
        Vector2::new(w, h),
    ];
    let ij: Vec<Vector2<f64>> = corners.iter().map(|c| to_ij * c).collect();
    let lo = ij
        .iter()
        .fold(Vector2::repeat(f64::INFINITY), |m, p| m.inf(p))
        .map(|v| v.floor() as i64 - 1);
    let hi = ij
        .iter()
        .fold(Vector2::repeat(f64::NEG_INFINITY), |m, p| m.sup(p))
        .map(|v| v.ceil() as i64 + 1);
    let inside =
        |p: &Vector2<f64>| p.x >= -1e-9 && p.x <= w + 1e-9 && p.y >= -1e-9 && p.y <= h + 1e-9;
    let point = |i: i64, j: i64| map * (lattice * Vector2::new(i as f64, j as f64));
    let mut index = std::collections::HashMap::new();
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    let mut id = |i: i64, j: i64, pos: &mut Vec<Vector2<f64>>| {
        *index.entry((i, j)).or_insert_with(|| {
            pos.push(point(i, j));
            pos.len() - 1
        })
    };
    for i in lo.x..hi.x {
        for j in lo.y..hi.y {
            for tri in [
                [(i, j), (i + 1, j), (i, j + 1)],
                [(i + 1, j), (i + 1, j + 1), (i, j + 1)],
            ] {
                if tri.iter().all(|&(a, b)| inside(&point(a, b))) {
                    faces.push(tri.map(|(a, b)| id(a, b, &mut pos)));
                }
            }
        }
    }
    (pos, faces)
}

fn inv_lattice(m: &nalgebra::Matrix2<f64>) -> nalgebra::Matrix2<f64> {
    m.try_inverse().unwrap()
}

fn material() -> Material {
    load_material(DEFAULT_MATERIAL).unwrap()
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
    eprintln!(
        "{} faces: {} iterations ({} projected), decrement {:.2e}, {:.2} s",
        faces.len(),
        eq.iterations,
        eq.projected_iterations,
        eq.decrement,
        eq.seconds
    );
    assert!(eq.converged, "no convergence: decrement {}", eq.decrement);
    (model, eq)
}

#[test]
fn free_ribbon_stretches_and_curls_along_the_paths() {
    let mat = material();
    let h = mat.simulation_thickness_mm();
    let (l1, l2) = (mat.shrinkage.lambda1, mat.shrinkage.lambda2);
    let kappa = mat.shrinkage.delta_lambda / (l1 * h);
    assert!((kappa - 0.0321).abs() < 1e-3);
    for phi_deg in [0.0f64, 30.0, 45.0, 90.0] {
        let phi = phi_deg.to_radians();
        let (pos, faces) = if std::env::var("EQ").is_ok() {
            equilateral_grid(80.0, 20.0, 1.0)
        } else if std::env::var("PRE").is_ok() {
            prestretched_ribbon(80.0, 20.0, 0.8, phi, (l1, l2))
        } else {
            grid(80.0, 20.0, 1.0)
        };
        let theta1 = vec![phi; faces.len()];
        let theta2 = vec![0.0; pos.len()];
        let (model, eq) = simulate(&pos, &faces, &theta1, &theta2, &mat);
        let interior: Vec<usize> = (0..faces.len())
            .filter(|&f| {
                let c = faces[f].iter().map(|&v| pos[v]).sum::<Vector2<f64>>() / 3.0;
                c.x > 10.0 && c.x < 70.0 && c.y > 5.0 && c.y < 15.0
            })
            .collect();
        let mut stretch = Vector2::zeros();
        let mut curv = Matrix2::zeros();
        for &f in &interior {
            let fg = model.deformation_gradient(f, &eq.positions);
            stretch += Vector2::new(fg.column(0).norm(), fg.column(1).norm());
            curv += model.path_frame_curvature(f, &eq.positions);
        }
        stretch /= interior.len() as f64;
        curv /= interior.len() as f64;
        eprintln!("phi {phi_deg}: stretch {stretch:?} curvature {curv:?} (expected {kappa})");
        let fit = fitted_curvature(
            &model,
            &eq.positions,
            &pos,
            |c| c.x > 15.0 && c.x < 65.0 && c.y > 6.0 && c.y < 14.0,
            3.0,
        );
        eprintln!("   fitted {fit:?}");
    }
}

/// Mean curvature tensor `[[κ_path, τ], [τ, κ_across]]` (mm⁻¹, sign convention of the model:
/// negative when bending towards the normal), measured geometrically: a quadratic height
/// function is fitted to the deformed vertices within `radius_mm` (plate distance) of each
/// sample vertex, in the frame of the deformed path direction.
fn fitted_curvature(
    model: &ShellModel,
    x: &[Vector3<f64>],
    plate: &[Vector2<f64>],
    keep: impl Fn(Vector2<f64>) -> bool,
    radius_mm: f64,
) -> Matrix2<f64> {
    let faces = model.faces();
    let mut sum = Matrix2::zeros();
    let mut count = 0;
    for (f, face) in faces.iter().enumerate() {
        let c = face.iter().map(|&v| plate[v]).sum::<Vector2<f64>>() / 3.0;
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
    sum / count as f64
}

/// Rotates plate points by `angle` about `centre`.
fn rotate_points(pos: &[Vector2<f64>], angle: f64, centre: Vector2<f64>) -> Vec<Vector2<f64>> {
    let r = nalgebra::Rotation2::new(angle);
    pos.iter().map(|p| centre + r * (p - centre)).collect()
}

#[test]
fn scratch_cylinder_operator() {
    use shrink_morph::simulate::triangle_shape_operator;
    let radius = 20.0;
    for (name, (pos, faces)) in [
        ("eq", equilateral_grid(40.0, 40.0, 1.0)),
        ("grid", grid(40.0, 40.0, 1.0)),
    ] {
        for alpha_deg in [0.0f64, 30.0, 45.0, 90.0] {
            let plate = rotate_points(&pos, alpha_deg.to_radians(), Vector2::new(20.0, 20.0));
            // Wrap u = x around a cylinder with axis along y.
            let x: Vec<Vector3<f64>> = plate
                .iter()
                .map(|p| {
                    let a = (p.x - 20.0) / radius;
                    Vector3::new(radius * a.sin(), p.y, radius * (1.0 - a.cos()))
                })
                .collect();
            let topo = Topology::build(x.len(), &faces).unwrap();
            let mut m = Matrix2::zeros();
            let mut n = 0;
            for f in 0..faces.len() {
                let c = faces[f].iter().map(|&v| plate[v]).sum::<Vector2<f64>>() / 3.0;
                if (c - Vector2::new(20.0, 20.0)).norm() > 8.0 {
                    continue;
                }
                let op = triangle_shape_operator(&x, &faces, &topo, f);
                let cc = faces[f].iter().map(|&v| x[v]).sum::<Vector3<f64>>() / 3.0;
                let a = cc.x.atan2(radius - cc.z);
                let e1 = Vector3::new(a.cos(), 0.0, a.sin());
                let e2 = Vector3::new(0.0, 1.0, 0.0);
                let mm = Matrix2::new(
                    e1.dot(&(op * e1)),
                    e1.dot(&(op * e2)),
                    e2.dot(&(op * e1)),
                    e2.dot(&(op * e2)),
                );
                if n < 4 {
                    eprintln!("   face {f}: {:?}", mm * radius);
                }
                m += mm;
                n += 1;
            }
            eprintln!("{name} {alpha_deg}: {:?}", m * (radius / n as f64));
        }
    }
}

#[test]
fn scratch_cylinder_start() {
    let mat = material();
    let h = mat.simulation_thickness_mm();
    let (l1, l2) = (mat.shrinkage.lambda1, mat.shrinkage.lambda2);
    let kappa = mat.shrinkage.delta_lambda / (l1 * h);
    let phi = std::f64::consts::FRAC_PI_2;
    let (pos, faces) = if std::env::var("EQ").is_ok() {
        equilateral_grid(80.0, 20.0, 1.0)
    } else {
        prestretched_ribbon(80.0, 20.0, 0.8, phi, (l1, l2))
    };
    let topo = Topology::build(pos.len(), &faces).unwrap();
    let model = ShellModel::new(&pos, &faces, &topo, &vec![phi; faces.len()], &mat).unwrap();
    let theta2 = vec![0.0; pos.len()];
    let r = 1.0 / kappa;
    let cyl: Vec<Vector3<f64>> = pos
        .iter()
        .map(|p| {
            let a = l1 * (p.y - 10.0) / r;
            Vector3::new(l2 * p.x, r * a.sin(), r * (1.0 - a.cos()))
        })
        .collect();
    eprintln!("cylinder energy {}", model.energy(&cyl, &theta2).unwrap());
    let eq = solve_equilibrium(&model, &theta2, &cyl, &NewtonOptions::default()).unwrap();
    eprintln!(
        "from cylinder: energy {} iters {}",
        eq.energy, eq.iterations
    );
    let fit = fitted_curvature(
        &model,
        &eq.positions,
        &pos,
        |c| c.x > 15.0 && c.x < 65.0 && c.y > 6.0 && c.y < 14.0,
        3.0,
    );
    eprintln!("   fitted {fit:?}");
    let eq2 = solve_equilibrium(
        &model,
        &theta2,
        &perturbed_flat_start(&model),
        &NewtonOptions::default(),
    )
    .unwrap();
    eprintln!("from flat: energy {} iters {}", eq2.energy, eq2.iterations);
    for (name, e) in [("cyl", &eq), ("flat", &eq2)] {
        let mut worst = Vec::new();
        for f in 0..faces.len() {
            let c = model.path_frame_curvature(f, &e.positions);
            let fg = model.deformation_gradient(f, &e.positions);
            let cen = faces[f].iter().map(|&v| pos[v]).sum::<Vector2<f64>>() / 3.0;
            worst.push((
                (c[(0, 0)] + kappa).abs() + (fg.column(0).norm() - l1).abs(),
                f,
                cen,
                c,
                fg.column(0).norm(),
                fg.column(1).norm(),
            ));
        }
        worst.sort_by(|a, b| b.0.total_cmp(&a.0));
        for w in worst.iter().take(5) {
            eprintln!("{name}: {w:?}");
        }
    }
}
