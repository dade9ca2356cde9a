//! θ2 inverse design on the real shell model: the adjoint gradient matches finite differences
//! of the full objective through the equilibrium solve, and the optimizer reaches a target
//! that a known θ2 produces.

use nalgebra::Vector2;
use shrink_morph::inverse::orientation::{bends_against_curl, flip_side};
use shrink_morph::inverse::shell::{
    objective_for_target, to_coordinates, to_points, ShellEquilibrium,
};
use shrink_morph::inverse::{
    adjoint_gradient, gauss_newton_step, optimize, EquilibriumModel, InverseOptions, Objective,
    StepSolvers,
};
use shrink_morph::mesh::{shapes, Topology, TriMesh};
use shrink_morph::profiles::{load_material, Material, DEFAULT_MATERIAL};
use shrink_morph::simulate::{perturbed_flat_start, NewtonOptions, ShellModel};

/// A 40 mm disc with circular paths (θ1 = azimuth + 90°), which domes when activated.
fn dome_model() -> (ShellModel, TriMesh) {
    dome_model_of(&load_material(DEFAULT_MATERIAL).unwrap())
}

/// [`dome_model`] of `material`.
fn dome_model_of(material: &Material) -> (ShellModel, TriMesh) {
    let disc = shapes::disc(20.0, 5).unwrap();
    let plate: Vec<Vector2<f64>> = disc
        .positions
        .iter()
        .map(|p| Vector2::new(p.x, p.y))
        .collect();
    let theta1: Vec<f64> = disc
        .faces
        .iter()
        .map(|f| {
            let c = (plate[f[0]] + plate[f[1]] + plate[f[2]]) / 3.0;
            c.y.atan2(c.x) + std::f64::consts::FRAC_PI_2
        })
        .collect();
    let topology = Topology::build(disc.vertex_count(), &disc.faces).unwrap();
    let model = ShellModel::new(&plate, &disc.faces, &topology, &theta1, material).unwrap();
    (model, disc)
}

fn tight() -> NewtonOptions {
    NewtonOptions {
        tolerance: 1e-12,
        ..NewtonOptions::default()
    }
}

/// θ2 varying smoothly over the plate.
fn smooth_theta2(disc: &TriMesh, amplitude: f64) -> Vec<f64> {
    disc.positions
        .iter()
        .map(|p| amplitude * (0.1 * p.x).sin() * (0.07 * p.y + 0.3).cos())
        .collect()
}

/// Target: the dome's equilibrium for one θ2; returns its objective, another θ2 and the
/// equilibrium for that one.
fn dome_problem(
    model: &ShellModel,
    disc: &TriMesh,
    forward: &mut ShellEquilibrium,
) -> (Objective, Vec<f64>, Vec<f64>) {
    let start = to_coordinates(&perturbed_flat_start(model));
    let target_x = forward
        .equilibrium(&smooth_theta2(disc, 0.4), &start)
        .unwrap();
    let target = TriMesh::new(to_points(&target_x), disc.faces.clone());
    let objective = objective_for_target(&target, 0.01, 0.01, f64::INFINITY);
    let theta = smooth_theta2(disc, -0.2);
    let x = forward.equilibrium(&theta, &target_x).unwrap();
    (objective, theta, x)
}

#[test]
fn adjoint_gradient_matches_finite_differences_of_the_full_objective() {
    let (model, disc) = dome_model();
    let mut forward = ShellEquilibrium::new(&model, tight()).unwrap();
    let (objective, theta, x) = dome_problem(&model, &disc, &mut forward);
    let g = adjoint_gradient(&mut forward, &objective, &x, &theta).unwrap();
    let h = 1e-5;
    let n = theta.len();
    // Not the fixed (central) vertices: their θ2 hardly moves the free ones (the mixed
    // Hessian's column is ~1000× weaker), so a finite difference of the re-solved equilibrium
    // falls below the Newton tolerance and sees only the regularization.
    let fixed = model.fixed_vertices();
    for k in [1 + n / 3, n / 2, n - 1, 7] {
        assert!(!fixed.contains(&k));
        let mut tp = theta.clone();
        tp[k] += h;
        let mut tm = theta.clone();
        tm[k] -= h;
        let fp = objective.value(&forward.equilibrium(&tp, &x).unwrap(), &tp);
        let fm = objective.value(&forward.equilibrium(&tm, &x).unwrap(), &tm);
        let fd = (fp - fm) / (2.0 * h);
        let scale = g.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(
            (fd - g[k]).abs() < 1e-4 * scale,
            "vertex {k}: finite difference {fd:e}, adjoint {:e}",
            g[k]
        );
    }
}

/// The free block of a full matrix (rows, and with `square` columns, of free coordinates) as
/// dense rows.
fn free_block(
    m: &shrink_morph::numerics::SparseMatrix,
    fixed: &[usize],
    square: bool,
) -> Vec<Vec<f64>> {
    let free: Vec<usize> = (0..m.nrows()).filter(|i| !fixed.contains(i)).collect();
    let cols: Vec<usize> = if square {
        free.clone()
    } else {
        (0..m.ncols()).collect()
    };
    let dense = m.to_dense();
    free.iter()
        .map(|&r| cols.iter().map(|&c| dense[(r, c)]).collect())
        .collect()
}

fn assert_same_dense(a: &[Vec<f64>], b: &shrink_morph::numerics::SparseMatrix, what: &str) {
    let dense = b.to_dense();
    assert_eq!(
        (a.len(), a[0].len()),
        (dense.nrows(), dense.ncols()),
        "{what}"
    );
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    for (r, row) in a.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            assert!(
                (v - dense[(r, c)]).abs() <= 1e-12 * scale,
                "{what} ({r}, {c}): {v:e} against {:e}",
                dense[(r, c)]
            );
        }
    }
}

#[test]
fn free_second_derivatives_are_the_free_blocks_of_the_full_ones() {
    let (model, disc) = dome_model();
    let mut forward = ShellEquilibrium::new(&model, NewtonOptions::default()).unwrap();
    let (_, theta, x) = dome_problem(&model, &disc, &mut forward);
    let fixed = forward.fixed_coordinates();
    // Right after the solve (the solver's own last Hessian), then at a point it has not
    // factorized (assembled anew).
    let moved: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, v)| v + 0.01 * ((i as f64) * 0.37).sin())
        .collect();
    for (at, label) in [(&x, "at the equilibrium"), (&moved, "elsewhere")] {
        let (hxx, hxt) = forward.second_derivatives(at, &theta).unwrap();
        let (hxx_free, hxt_free) = forward.free_second_derivatives(at, &theta).unwrap();
        assert_same_dense(&free_block(&hxx, &fixed, true), &hxx_free, label);
        assert_same_dense(&free_block(&hxt, &fixed, false), &hxt_free, label);
    }
}

#[test]
fn optimization_approaches_a_reachable_target() {
    let (model, disc) = dome_model();
    let mut forward = ShellEquilibrium::new(&model, NewtonOptions::default()).unwrap();
    let start = to_coordinates(&perturbed_flat_start(&model));
    let target_x = forward
        .equilibrium(&smooth_theta2(&disc, 0.6), &start)
        .unwrap();
    let target = TriMesh::new(to_points(&target_x), disc.faces.clone());
    // Light regularization so that the target is (almost) reachable.
    let objective = objective_for_target(&target, 1e-6, 1e-6, f64::INFINITY);
    let zero = vec![0.0; disc.vertex_count()];
    let initial = objective.distance_term(&forward.equilibrium(&zero, &target_x).unwrap());
    let result = optimize(
        &mut forward,
        &objective,
        &zero,
        &target_x,
        &InverseOptions::default(),
        |_| {},
    )
    .unwrap();
    let fin = objective.distance_term(&result.positions);
    assert!(
        fin < 1e-3 * initial,
        "distance term {initial:e} → {fin:e} after {} steps",
        result.iterations
    );
    for w in result.objective_history.windows(2) {
        assert!(w[1] <= w[0]);
    }
}

#[test]
fn gauss_newton_dx_is_the_first_order_change_of_the_equilibrium() {
    let (model, disc) = dome_model();
    let mut forward = ShellEquilibrium::new(&model, tight()).unwrap();
    let (objective, theta, x) = dome_problem(&model, &disc, &mut forward);
    let step = gauss_newton_step(
        &mut forward,
        &objective,
        &x,
        &theta,
        &mut StepSolvers::default(),
    )
    .unwrap();
    assert!(!step.steepest_descent && step.slope < 0.0);
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let dx_norm = norm(&step.dx);
    assert!(dx_norm > 0.0);
    // Relative error of the linearization: x(θ + εΔθ) − x(θ) against εΔx. First order means
    // it shrinks in proportion to ε.
    let error = |eps: f64, forward: &mut ShellEquilibrium| {
        let trial: Vec<f64> = theta
            .iter()
            .zip(&step.dtheta)
            .map(|(t, d)| t + eps * d)
            .collect();
        let xe = forward.equilibrium(&trial, &x).unwrap();
        let diff: Vec<f64> = xe
            .iter()
            .zip(&x)
            .zip(&step.dx)
            .map(|((a, b), d)| a - b - eps * d)
            .collect();
        norm(&diff) / (eps * dx_norm)
    };
    let coarse = error(1e-2, &mut forward);
    let fine = error(1e-3, &mut forward);
    assert!(
        fine < 1e-2,
        "relative linearization error {fine:e} at ε = 1e-3"
    );
    assert!(
        fine < 0.2 * coarse,
        "error does not shrink with ε: {coarse:e} at 1e-2, {fine:e} at 1e-3"
    );
}

#[test]
fn design_is_turned_to_the_side_that_curls_like_the_target() {
    let (model, disc) = dome_model();
    let plate: Vec<Vector2<f64>> = model.plate_positions().to_vec();
    let theta1 = model.theta1().to_vec();
    let mut forward = ShellEquilibrium::new(&model, NewtonOptions::default()).unwrap();
    let start = to_coordinates(&perturbed_flat_start(&model));
    let zero = vec![0.0; disc.vertex_count()];
    // The natural shape of this plate is, by construction, reachable: the right side.
    let dome = TriMesh::new(
        to_points(&forward.equilibrium(&zero, &start).unwrap()),
        disc.faces.clone(),
    );
    assert!(!bends_against_curl(&model, &dome));

    // The same surface seen from its other side: plate mirrored, faces reversed.
    let (mut plate_b, mut theta1_b, mut dome_b) = (plate.clone(), theta1.clone(), dome.clone());
    flip_side(&mut plate_b, &mut theta1_b, &mut dome_b);
    let topology_b = Topology::build(dome_b.vertex_count(), &dome_b.faces).unwrap();
    let material = load_material(DEFAULT_MATERIAL).unwrap();
    let model_b =
        ShellModel::new(&plate_b, &dome_b.faces, &topology_b, &theta1_b, &material).unwrap();
    assert!(bends_against_curl(&model_b, &dome_b));
    // Simulated from the target, that design holds a shape that fights its natural curl: its
    // energy is well above that of the design the right side up.
    let mut forward_b = ShellEquilibrium::new(&model_b, NewtonOptions::default()).unwrap();
    let shape_b = forward_b
        .equilibrium(&zero, &to_coordinates(&dome_b.positions))
        .unwrap();
    let shape_a = forward
        .equilibrium(&zero, &to_coordinates(&dome.positions))
        .unwrap();
    let energy_a = model.energy(&to_points(&shape_a), &zero).unwrap();
    let energy_b = model_b.energy(&to_points(&shape_b), &zero).unwrap();
    assert!(energy_b > 1.5 * energy_a, "{energy_b:e} vs {energy_a:e}");

    // Flipping twice is the identity.
    flip_side(&mut plate_b, &mut theta1_b, &mut dome_b);
    assert_eq!(dome_b.faces, dome.faces);
    for (a, b) in plate_b.iter().zip(&plate) {
        assert_eq!(a, b);
    }
    // Same line directions (θ and θ + π are one path direction).
    for (a, b) in theta1_b.iter().zip(&theta1) {
        assert!((a - b).sin().abs() < 1e-12, "θ1 {a} vs {b}");
    }
}

#[test]
fn line_search_trials_refuse_unstable_equilibria() {
    // Without the layers' differential shrinkage, the exactly flat dome plate converges, by
    // symmetry, to a strained flat saddle of the energy: a full solve reports it, a
    // line-search trial must refuse it (no plate stays there), and accept a start near the
    // dome, the stable equilibrium reached from the perturbed flat plate.
    let mut material = load_material(DEFAULT_MATERIAL).unwrap();
    material.shrinkage.delta_lambda = 0.0;
    let (model, disc) = dome_model_of(&material);
    let mut forward = ShellEquilibrium::new(&model, NewtonOptions::default()).unwrap();
    let theta2 = vec![0.0; disc.vertex_count()];
    let perturbed = perturbed_flat_start(&model);
    let flat: Vec<f64> = to_coordinates(&perturbed)
        .chunks(3)
        .flat_map(|p| [p[0], p[1], 0.0])
        .collect();
    assert!(forward.equilibrium(&theta2, &flat).is_ok());
    let refused = forward.trial_equilibrium(&theta2, &flat, 1000, &|_| false);
    assert!(refused.is_err(), "the flat saddle was accepted as a trial");
    let dome = forward
        .equilibrium(&theta2, &to_coordinates(&perturbed))
        .unwrap();
    let near_dome: Vec<f64> = dome
        .chunks(3)
        .flat_map(|p| [p[0], p[1], 0.98 * p[2]])
        .collect();
    let dome = forward
        .trial_equilibrium(&theta2, &near_dome, 1000, &|_| false)
        .unwrap();
    let height = to_points(&dome)
        .iter()
        .map(|p| p.z.abs())
        .fold(0.0, f64::max);
    assert!(height > 1.0, "dome height {height}");
}

/// A 2.5 mm disc, paths along x, raised into the quadratic surface whose second fundamental
/// form in plate coordinates is `form` (slopes below 0.1, so that the form is nearly exact).
fn quadratic_target(form: &nalgebra::Matrix2<f64>) -> (ShellModel, TriMesh) {
    let disc = shapes::disc(1.25, 6).unwrap();
    let plate: Vec<Vector2<f64>> = disc
        .positions
        .iter()
        .map(|p| Vector2::new(p.x, p.y))
        .collect();
    let topology = Topology::build(disc.vertex_count(), &disc.faces).unwrap();
    let material = load_material(DEFAULT_MATERIAL).unwrap();
    let theta1 = vec![0.0; disc.face_count()];
    let model = ShellModel::new(&plate, &disc.faces, &topology, &theta1, &material).unwrap();
    // Λ is positive where the surface curves away from its normal (+z for these faces).
    let raised = plate
        .iter()
        .map(|p| nalgebra::Vector3::new(p.x, p.y, -0.5 * p.dot(&(form * p))))
        .collect();
    (model, TriMesh::new(raised, disc.faces.clone()))
}

#[test]
fn curvature_matched_theta2_recovers_the_theta2_whose_rest_curvature_the_target_has() {
    use shrink_morph::inverse::start::curvature_matched_theta2;
    for wanted in [0.35, -0.6, 0.0] {
        let (model, _) = quadratic_target(&nalgebra::Matrix2::zeros());
        let (model, target) = quadratic_target(&model.rest_second_form(wanted));
        let theta2 = curvature_matched_theta2(&model, &target, 1.0);
        let topology = Topology::build(target.vertex_count(), &target.faces).unwrap();
        let boundary = topology.boundary_vertex_mask(target.vertex_count());
        let worst = theta2
            .iter()
            .enumerate()
            .filter(|(v, _)| !boundary[*v])
            .map(|(_, t)| (t - wanted).abs())
            .fold(0.0, f64::max);
        // Measured: within 0.01 rad (the slopes reach 0.15, the grid step is 0.005 rad).
        // Measured 0.005 (the grid step) and 0.020 at -0.6; the error falls as the square of
        // the slopes (0.046 and 0.178 on a 5 mm disc).
        assert!(
            worst < 0.03,
            "θ2 {wanted}: interior vertices off by {worst}"
        );
        assert!(theta2.iter().all(|t| t.abs() <= 1.0));
        // The limit bounds the fit.
        let bounded = curvature_matched_theta2(&model, &target, 0.2);
        assert!(bounded.iter().all(|t| t.abs() <= 0.2 + 1e-12));
    }
}
