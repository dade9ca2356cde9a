//! `shrink-morph simulate PLATE.json [--material NAME|FILE] [--init SHAPE.obj] -o SHAPE.obj`
//! (CONTRACT.md "Commands"): predicts the shape a printed plate takes, by the forward
//! simulation of METHOD.md §3, and writes it with the plate's vertex order and faces.

use super::args::SimulateArgs;
use crate::formats::PlateFile;
use crate::mesh::{self, TriMesh};
use crate::profiles::{load_material, Material, DEFAULT_MATERIAL};
use crate::simulate::Equilibrium;
use crate::simulate::{perturbed_flat_start, EquilibriumSolver, NewtonOptions, ShellModel};
use crate::{Error, Result};

/// Runs `simulate`: reads and checks the inputs, solves, writes the output atomically (nothing
/// is written when anything fails). Returns the solve's statistics.
pub fn run(args: &SimulateArgs, quiet: bool) -> Result<Equilibrium> {
    let plate = PlateFile::read(&args.plate)?;
    let material: Material = match (&args.material, &plate.material) {
        (Some(name), _) => load_material(name)?,
        (None, Some(m)) => m.clone(),
        (None, None) => load_material(DEFAULT_MATERIAL)?,
    };
    let model = ShellModel::from_plate(&plate, &material, &args.plate)?;
    let x0 = match &args.init {
        Some(path) => {
            let x = mesh::read_obj(path)?.positions;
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
    let options = NewtonOptions::default();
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
