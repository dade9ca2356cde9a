//! The plate that is printed (METHOD.md "The printed plate"): the shape the plate takes when
//! each face's layers follow the directions of the printed curves, not the designed field.
//!
//! [`predict`] measures the printed direction of every face and layer from a design's ordered
//! paths ([`crate::toolpaths::printed`]), sets the laminate of those angles on the plate's
//! shell model ([`ShellModel::set_layer_angles`]), and solves the equilibrium from the target.
//! With [`RobustnessOptions`], it then solves perturbed copies of that plate (direction noise
//! per face and layer, scatter of λ1 and λ2), warm-started at the as-printed shape, and gives
//! the 90th percentile of their distances (module `robustness`).

mod follow;
mod robustness;

pub use follow::{follow_field, FollowInputs, FollowOptions, Followed, Trace};
pub use robustness::{Robustness, RobustnessOptions};

use crate::formats::report::{distances, Distance};
use crate::formats::{PathsFile, PlateFile};
use crate::mesh::TriMesh;
use crate::profiles::Material;
use crate::simulate::{Equilibrium, EquilibriumSolver, NewtonOptions, ShellModel};
use crate::toolpaths::printed::PrintedError;
use crate::{Error, Result};
use std::time::Instant;

/// Settings of [`predict`].
#[derive(Debug, Clone)]
pub struct AsPrintedOptions {
    /// Newton settings of every solve: bounded in iterations and time, so a plate that does
    /// not settle is reported unconverged instead of running on.
    pub newton: NewtonOptions,
    /// The perturbed solves, or `None` to skip them.
    pub robustness: Option<RobustnessOptions>,
}

/// Iteration bound of an as-printed solve. From the target, the paper's models' θ2 = 0
/// plates settle in 6–51 iterations, the saddle's printed plate in 11.
pub const MAX_ITERATIONS: usize = 300;
/// Wall-time bound of one as-printed solve (seconds).
pub const TIME_LIMIT_S: f64 = 120.0;

impl Default for AsPrintedOptions {
    fn default() -> Self {
        AsPrintedOptions {
            newton: NewtonOptions {
                max_iterations: MAX_ITERATIONS,
                time_limit_s: TIME_LIMIT_S,
                ..NewtonOptions::default()
            },
            robustness: Some(RobustnessOptions::default()),
        }
    }
}

/// The predicted shape of the printed plate.
#[derive(Debug, Clone)]
pub struct AsPrinted {
    /// The solve from the target: positions (mm, the plate's vertex order; the last iterate
    /// when it did not converge within the bounds), iterations, convergence, stability.
    pub equilibrium: Equilibrium,
    /// Distance to the target.
    pub distance: Distance,
    /// Per layer, the faces no printed curve crossed (they took the nearest printed
    /// direction).
    pub filled_per_layer: Vec<usize>,
    /// Wall seconds of the measurement and the solve.
    pub seconds: f64,
    /// The perturbed solves, when asked for.
    pub robustness: Option<Robustness>,
}

/// A plate's printed directions and its shell model with them.
pub struct Measured {
    /// The plate's model with every face's layers along the printed directions.
    pub model: ShellModel,
    /// Printed direction per face and layer (radians).
    pub angles: Vec<Vec<f64>>,
    /// Per layer, faces no printed curve crossed (they took the nearest printed direction).
    pub filled_per_layer: Vec<usize>,
}

/// Why [`measure`] fails; the messages are about the paths file (callers name it).
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    /// The paths have another number of layers than the plate's material prints.
    #[error("has {paths} layers, the plate's material {material}")]
    LayerCount {
        /// Layers in the paths.
        paths: usize,
        /// Layers of the material.
        material: usize,
    },
    /// The printed directions cannot be measured (a layer misses the plate, …).
    #[error(transparent)]
    Printed(#[from] PrintedError),
    /// The shell model refuses the measured directions.
    #[error(transparent)]
    Model(#[from] Error),
}

/// Measures the printed directions of `paths` (one layer per layer of `model`) over `plate`
/// and gives them to `model`, the plate's shell model. Errors, about the paths: a layer count
/// other than the model's, a layer that misses the plate.
pub fn measure(
    mut model: ShellModel,
    plate: &PlateFile,
    paths: &PathsFile,
) -> std::result::Result<Measured, MeasureError> {
    let layers = model.layer_count();
    if paths.layers.len() != layers {
        return Err(MeasureError::LayerCount {
            paths: paths.layers.len(),
            material: layers,
        });
    }
    let measured = crate::toolpaths::printed::printed_angles(&plate.vertices, &plate.faces, paths)?;
    model.set_layer_angles(&measured.angles)?;
    Ok(Measured {
        model,
        angles: measured.angles,
        filled_per_layer: measured.filled,
    })
}

/// Predicts the shape of `plate` printed along `paths` (see [`measure`]), solved from
/// `target` (same vertices and faces as the plate). Errors: those of [`measure`], a target
/// that does not match the plate.
pub fn predict(
    target: &TriMesh,
    plate: &PlateFile,
    material: &Material,
    paths: &PathsFile,
    options: &AsPrintedOptions,
) -> Result<AsPrinted> {
    let started = Instant::now();
    let model = plate_model(plate, material)?;
    let measured = measure(model, plate, paths)
        .map_err(|m| Error::computation("as-printed", m.to_string()))?;
    solve(target, plate, material, &measured, options, started)
}

/// Solves a measured plate from `target` (and the robustness draws); `started` is when the
/// measurement began.
pub fn solve(
    target: &TriMesh,
    plate: &PlateFile,
    material: &Material,
    measured: &Measured,
    options: &AsPrintedOptions,
    started: Instant,
) -> Result<AsPrinted> {
    check_target(target, plate)?;
    let mut solver = EquilibriumSolver::new(&measured.model)?;
    let (eq, distance) = settle(&mut solver, measured, target, &options.newton)?;
    let robustness = draws(target, plate, material, measured, &eq, &mut solver, options)?;
    Ok(AsPrinted {
        equilibrium: eq,
        distance,
        filled_per_layer: measured.filled_per_layer.clone(),
        seconds: started.elapsed().as_secs_f64(),
        robustness,
    })
}

/// An error unless `target` has the vertices and faces of `plate`.
fn check_target(target: &TriMesh, plate: &PlateFile) -> Result<()> {
    if target.vertex_count() != plate.vertices.len() || target.faces != plate.faces {
        return Err(Error::computation(
            "as-printed",
            "the target and the plate do not share vertices and faces",
        ));
    }
    Ok(())
}

/// The equilibrium of a measured plate solved from `target` with `solver` (one of the plate's
/// mesh), and its distance to the target.
fn settle(
    solver: &mut EquilibriumSolver,
    measured: &Measured,
    target: &TriMesh,
    newton: &NewtonOptions,
) -> Result<(Equilibrium, Distance)> {
    let zero = vec![0.0; measured.model.vertex_count()];
    let eq = solver.solve(&measured.model, &zero, &target.positions, newton)?;
    let distance = distances(target, &eq.positions).1;
    Ok((eq, distance))
}

/// The robustness draws around the settled `equilibrium` of `measured`, when `options` asks
/// for them.
fn draws(
    target: &TriMesh,
    plate: &PlateFile,
    material: &Material,
    measured: &Measured,
    equilibrium: &Equilibrium,
    solver: &mut EquilibriumSolver,
    options: &AsPrintedOptions,
) -> Result<Option<Robustness>> {
    let Some(o) = &options.robustness else {
        return Ok(None);
    };
    let inputs = robustness::Inputs {
        target,
        plate,
        material,
        angles: &measured.angles,
        start: &equilibrium.positions,
        newton: &options.newton,
    };
    robustness::run(&inputs, solver, o).map(Some)
}

/// The shell model of `plate` with `material` (the designed stack until layer angles are set).
fn plate_model(plate: &PlateFile, material: &Material) -> Result<ShellModel> {
    ShellModel::of_plate(plate, material)
        .map_err(|e| Error::computation("as-printed", e.to_string()))
}
