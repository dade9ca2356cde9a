//! The flat plate of a target, ready to simulate (METHOD.md §1–2 and the print side).

use super::DesignConfig;
use crate::flatten::{self, FlattenOptions};
use crate::formats::report;
use crate::inverse::orientation;
use crate::mesh::{self, remesh, RemeshOptions, Topology, TriMesh};
use crate::profiles::Material;
use crate::simulate::ShellModel;
use crate::{Error, Result};
use nalgebra::Vector2;
use std::path::Path;
use std::time::Instant;

/// The flat plate of a target, ready to simulate.
pub struct PreparedPlate {
    /// Target at the final scale (same vertices and faces as the plate).
    pub target: TriMesh,
    /// Plate positions (mm).
    pub plate_positions: Vec<Vector2<f64>>,
    /// θ1 per face (radians).
    pub theta1: Vec<f64>,
    /// The shell model of the plate.
    pub model: ShellModel,
    /// Distortion figures of the flattening.
    pub distortion: report::Distortion,
    /// Time of the parameterization (s), remeshing included.
    pub parameterization_s: f64,
    /// What remeshing the target to its working resolution did, when it was remeshed.
    pub remeshing: Option<report::Remeshing>,
}

/// Loads, scales to `config.width_mm`, remeshes above `config.max_faces()` faces or when
/// its triangles are badly shaped ([`working_resolution`]), subdivides to `config.min_faces`
/// and flattens the target at `target_path`, and turns the plate the side up that curls
/// like the target. Fails on an unreadable or invalid target file, or a remeshing or
/// flattening that does not succeed.
pub fn prepare_plate(
    target_path: &Path,
    config: &DesignConfig,
    material: &Material,
) -> Result<PreparedPlate> {
    let (input, _topology, _summary) = mesh::load_target(target_path)?;
    let t = Instant::now();
    let scaled = flatten::scale_to_width(&input, config.width_mm)?;
    let (scaled, remeshing) = working_resolution(scaled, config)?;
    let (prepared, _subdivision) = mesh::subdivide_to_min_faces(&scaled, config.min_faces)?;
    let prepared_topology = Topology::build(prepared.vertex_count(), &prepared.faces)
        .map_err(|e| Error::computation("subdivide", e.to_string()))?;
    let flat_options = FlattenOptions {
        width_mm: config.width_mm,
        smoothing_wd: config.smoothing,
        ..FlattenOptions::default()
    };
    let flat = flatten::flatten(
        &prepared,
        &prepared_topology,
        material.shrinkage.lambda1,
        material.shrinkage.lambda2,
        &flat_options,
    )?;
    let parameterization_s = t.elapsed().as_secs_f64();
    let mut target = flat.target;
    let mut plate_positions = flat.plate_positions;
    let mut theta1 = flat.theta1;

    let mut model = shell_model(&target, &plate_positions, &theta1, material)?;
    // The plate curls one way only: print it the side up that bends like the target.
    if orientation::bends_against_curl(&model, &target) {
        orientation::flip_side(&mut plate_positions, &mut theta1, &mut target);
        model = shell_model(&target, &plate_positions, &theta1, material)?;
    }
    Ok(PreparedPlate {
        target,
        plate_positions,
        theta1,
        model,
        distortion: flat.distortion,
        parameterization_s,
        remeshing,
    })
}

/// The target at its working resolution: remeshed to `config.max_faces()` faces when it has
/// more, remeshed at its own face count (within `config.min_faces..=config.max_faces()`)
/// when more than [`remesh::SLIVER_AREA_FRACTION`] of its area is in slivers or needles or a
/// face has an angle below [`remesh::NEEDLE_ANGLE_DEG`],
/// and unchanged otherwise (the paper's models).
fn working_resolution(
    target: TriMesh,
    config: &DesignConfig,
) -> Result<(TriMesh, Option<report::Remeshing>)> {
    let started = Instant::now();
    let max_faces = config.max_faces();
    let target_faces = if target.face_count() > max_faces {
        max_faces
    } else if remesh::is_badly_shaped(&target) {
        target.face_count().clamp(config.min_faces, max_faces)
    } else {
        return Ok((target, None));
    };
    let options = RemeshOptions {
        target_faces,
        ..RemeshOptions::default()
    };
    let (remeshed, done) =
        mesh::remesh(&target, &options).map_err(|e| Error::computation("remesh", e.to_string()))?;
    let summary = report::Remeshing::new(
        &done,
        remeshed.bounding_box_diagonal(),
        started.elapsed().as_secs_f64(),
    );
    Ok((remeshed, Some(summary)))
}

/// The shell model of a plate whose faces are the target's.
pub(super) fn shell_model(
    target: &TriMesh,
    plate: &[Vector2<f64>],
    theta1: &[f64],
    material: &Material,
) -> Result<ShellModel> {
    let topology = Topology::build(target.vertex_count(), &target.faces)
        .map_err(|e| Error::computation("flatten", e.to_string()))?;
    ShellModel::new(plate, &target.faces, &topology, theta1, material)
}
