//! `shrink-morph simulate PLATE.json [--material NAME|FILE] [--init SHAPE.obj]
//! [--paths PATHS.json [--target TARGET.obj [--no-robustness]]] -o SHAPE.obj` (CONTRACT.md
//! "Commands"): predicts the shape a printed plate takes, by the forward simulation of
//! METHOD.md §3, and writes it with the plate's vertex order and faces. With `--paths`, the
//! plate's layers follow the printed curves (the as-printed plate, [`shrink_morph::as_printed`]).

use super::args::SimulateArgs;
use shrink_morph::as_printed::{self, AsPrintedOptions, Measured, RobustnessOptions};
use shrink_morph::formats::{PathsFile, PlateFile};
use shrink_morph::mesh::{self, TriMesh};
use shrink_morph::profiles::{load_material, Material, DEFAULT_MATERIAL};
use shrink_morph::simulate::Equilibrium;
use shrink_morph::simulate::{perturbed_flat_start, EquilibriumSolver, NewtonOptions, ShellModel};
use shrink_morph::{Error, Result};

/// Runs `simulate`: reads and checks the inputs, solves, writes the output atomically (nothing
/// is written when anything fails). Returns the solve's statistics.
pub fn run(args: &SimulateArgs, quiet: bool) -> Result<Equilibrium> {
    let plate = PlateFile::read(&args.plate)?;
    let material: Material = match (&args.material, &plate.material) {
        (Some(name), _) => load_material(name)?,
        (None, Some(m)) => m.clone(),
        (None, None) => load_material(DEFAULT_MATERIAL)?,
    };
    let mut model = ShellModel::from_plate(&plate, &material, &args.plate)?;
    let mut newton = NewtonOptions::default();
    if let Some(paths_path) = &args.paths {
        let paths = PathsFile::read(paths_path)?;
        let measured = as_printed::measure(model, &plate, &paths)
            .map_err(|m| Error::input(paths_path, m.to_string()))?;
        if let Some(target_path) = &args.target {
            return simulate_printed(args, target_path, &plate, &material, &measured, quiet);
        }
        model = measured.model;
        newton = AsPrintedOptions::default().newton;
    }
    let x0 = match &args.init {
        Some(path) => {
            let x = mesh::read_mesh(path)?.0.positions;
            if x.len() != model.vertex_count() {
                return Err(Error::input(
                    path,
                    format!(
                        "has {} vertices but the plate has {} (same vertices in the same order expected)",
                        x.len(),
                        model.vertex_count()
                    ),
                ));
            }
            x
        }
        None => perturbed_flat_start(&model),
    };
    let options = newton;
    let mut solver = EquilibriumSolver::new(&model)?;
    let eq = solver.solve(&model, &plate.theta2, &x0, &options)?;
    if !eq.converged {
        return Err(Error::computation(
            "simulate",
            format!(
                "no convergence after {} Newton iterations (decrement {:.3e}, tolerance {:.0e})",
                eq.iterations, eq.decrement, options.tolerance
            ),
        ));
    }
    mesh::write_obj(
        &args.output,
        &TriMesh::new(eq.positions.clone(), model.faces().to_vec()),
    )?;
    if !eq.stable {
        eprintln!(
            "warning: {}: the equilibrium found is a saddle of the energy (unstable): a real \
             plate would not stay in that shape; try another --init",
            args.plate.display()
        );
    }
    if !quiet {
        eprintln!(
            "simulate: {} Newton iterations ({} with a shifted, {} with a projected Hessian), \
             decrement {:.2e}, {:.2} s",
            eq.iterations, eq.shifted_iterations, eq.projected_iterations, eq.decrement, eq.seconds
        );
    }
    Ok(eq)
}

/// `simulate --paths --target`: the as-printed plate solved from the target, its distance
/// and robustness draws printed, the shape written.
fn simulate_printed(
    args: &SimulateArgs,
    target_path: &std::path::Path,
    plate: &PlateFile,
    material: &Material,
    measured: &Measured,
    quiet: bool,
) -> Result<Equilibrium> {
    let started = std::time::Instant::now();
    let (target, _) = mesh::read_mesh(target_path)?;
    if target.vertex_count() != plate.vertices.len() || target.faces != plate.faces {
        return Err(Error::input(
            target_path,
            "does not have the plate's vertices and faces (give the design's target.obj)",
        ));
    }
    let options = AsPrintedOptions {
        robustness: (!args.no_robustness).then(RobustnessOptions::default),
        ..AsPrintedOptions::default()
    };
    let printed = as_printed::solve(&target, plate, material, measured, &options, started)?;
    mesh::write_obj(
        &args.output,
        &TriMesh::new(printed.equilibrium.positions.clone(), plate.faces.clone()),
    )?;
    for warning in shrink_morph::design::unsettled(&printed, &options) {
        eprintln!("warning: {warning}");
    }
    if !quiet {
        let d = &printed.distance;
        eprintln!(
            "simulate as printed: {:.4} % avg, {:.4} % max of the target's bbox diagonal \
             ({} Newton iterations, {} face-layers filled from the nearest printed direction)",
            d.avg_pct,
            d.max_pct,
            printed.equilibrium.iterations,
            printed.filled_per_layer.iter().sum::<usize>()
        );
        if let Some(r) = &printed.robustness {
            eprintln!(
                "robustness: 90th percentile of {} draws {:.4} % avg, {:.4} % max",
                r.draws.len(),
                r.p90.avg_pct,
                r.p90.max_pct
            );
        }
    }
    Ok(printed.equilibrium)
}
