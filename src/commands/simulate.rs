//! `shrink-morph simulate PLATE.json [--material NAME|FILE] [--init SHAPE.obj] -o SHAPE.obj`
//! (CONTRACT.md "Commands"): predicts the shape a printed plate takes, by the forward
//! simulation of METHOD.md §3, and writes it with the plate's vertex order and faces.

use crate::formats::{write_atomic, PlateFile};
use crate::profiles::{load_material, Material, DEFAULT_MATERIAL};
use crate::simulate::Equilibrium;
use crate::simulate::{perturbed_flat_start, EquilibriumSolver, NewtonOptions, ShellModel};
use crate::{Error, Result};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

/// Arguments of `simulate`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimulateArgs {
    /// The plate to simulate (`plate.json`).
    pub plate: PathBuf,
    /// Material profile (shipped name or TOML file); default: the plate's own material, else
    /// the default material.
    #[arg(long)]
    pub material: Option<String>,
    /// Starting 3D shape (OBJ, same vertices in the same order as the plate); default: the
    /// flat plate with a small out-of-plane perturbation.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Output mesh (OBJ).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

/// Runs `simulate`: reads and checks the inputs, solves, writes the output atomically (nothing
/// is written when anything fails). Returns the solve's statistics.
pub fn run(args: &SimulateArgs) -> Result<Equilibrium> {
    let plate = PlateFile::read(&args.plate)?;
    let material: Material = match (&args.material, &plate.material) {
        (Some(name), _) => load_material(name)?,
        (None, Some(m)) => m.clone(),
        (None, None) => load_material(DEFAULT_MATERIAL)?,
    };
    let model = ShellModel::from_plate(&plate, &material, &args.plate)?;
    let x0 = match &args.init {
        Some(path) => {
            let x = read_obj_positions(path)?;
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
    write_obj_mesh(&args.output, &eq.positions, model.faces())?;
    eprintln!(
        "simulate: {} Newton iterations ({} with a projected Hessian), decrement {:.2e}, {:.2} s",
        eq.iterations, eq.projected_iterations, eq.decrement, eq.seconds
    );
    Ok(eq)
}

// TODO(merge): replace by crate::mesh::obj::read_obj (only the positions are used here).
/// Reads the `v` lines of an OBJ file.
fn read_obj_positions(path: &Path) -> Result<Vec<Vector3<f64>>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
    let mut positions = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut tokens = line.split_whitespace();
        if tokens.next() != Some("v") {
            continue;
        }
        let coords: Vec<f64> = tokens.take(3).filter_map(|t| t.parse().ok()).collect();
        if coords.len() != 3 || !coords.iter().all(|c| c.is_finite()) {
            return Err(Error::input(
                path,
                format!(
                    "line {}: a vertex needs three finite coordinates",
                    line_no + 1
                ),
            ));
        }
        positions.push(Vector3::new(coords[0], coords[1], coords[2]));
    }
    Ok(positions)
}

// TODO(merge): replace by crate::mesh::obj::write_obj.
/// Writes positions and faces as an OBJ file, atomically.
fn write_obj_mesh(path: &Path, positions: &[Vector3<f64>], faces: &[[usize; 3]]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "# shrink-morph simulated shape (mm)")?;
        for p in positions {
            writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for f in faces {
            writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        Ok(())
    })
}
