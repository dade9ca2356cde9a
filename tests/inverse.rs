//! θ2 inverse design on the real shell model: the adjoint gradient matches finite differences
//! of the full objective through the equilibrium solve, and the optimizer reaches a target
//! that a known θ2 produces.

use nalgebra::Vector2;
use shrink_morph::inverse::shell::{
    objective_for_target, to_coordinates, to_points, ShellEquilibrium,
};
use shrink_morph::inverse::{adjoint_gradient, optimize, EquilibriumModel, InverseOptions};
use shrink_morph::mesh::{shapes, Topology, TriMesh};
use shrink_morph::profiles::{load_material, DEFAULT_MATERIAL};
use shrink_morph::simulate::{perturbed_flat_start, NewtonOptions, ShellModel};

/// A 40 mm disc with circular paths (θ1 = azimuth + 90°), which domes when activated.
fn dome_model() -> (ShellModel, TriMesh) {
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
    let material = load_material(DEFAULT_MATERIAL).unwrap();
    let model = ShellModel::new(&plate, &disc.faces, &topology, &theta1, &material).unwrap();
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

#[test]
fn adjoint_gradient_matches_finite_differences_of_the_full_objective() {
    let (model, disc) = dome_model();
    let mut forward = ShellEquilibrium::new(&model, tight()).unwrap();
    let start = to_coordinates(&perturbed_flat_start(&model));
    // Target: the equilibrium for one θ2; gradient checked at another.
    let target_x = forward
        .equilibrium(&smooth_theta2(&disc, 0.4), &start)
        .unwrap();
    let target = TriMesh::new(to_points(&target_x), disc.faces.clone());
    let objective = objective_for_target(&target, 0.01, 0.01);
    let theta = smooth_theta2(&disc, -0.2);
    let x = forward.equilibrium(&theta, &target_x).unwrap();
    let g = adjoint_gradient(&forward, &objective, &x, &theta).unwrap();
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
    let objective = objective_for_target(&target, 1e-6, 1e-6);
    let zero = vec![0.0; disc.vertex_count()];
    let initial = objective.distance_term(&forward.equilibrium(&zero, &target_x).unwrap());
    let result = optimize(
        &mut forward,
        &objective,
        &zero,
        &target_x,
        &InverseOptions::default(),
        |_, _, _, _| {},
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
