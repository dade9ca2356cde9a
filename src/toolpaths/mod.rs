//! Toolpaths (METHOD.md §6–7): per-layer direction fields on the plate, curves from the
//! trajectory plugin, order and direction from the ordering plugin, one SVG picture per
//! layer. The plate's θ1 and θ2 are used exactly as optimized.

pub mod field;
pub mod printed;
mod trace_mesh;

pub use trace_mesh::TraceMesh;

use crate::formats::{PathLayer, PathsFile, PlateFile};
use crate::mesh::Topology;
use crate::plugin_host::{apply_ordering, OrderingPlugin, TrajectoryPlugin, TrajectoryRequest};
use crate::profiles::Material;
use crate::{Error, Result};
use rayon::prelude::*;
use std::time::Instant;

/// Ordered paths of every layer and the time spent.
#[derive(Debug, Clone)]
pub struct Toolpaths {
    /// Layers in print order, in plate coordinates.
    pub paths: PathsFile,
    /// Wall seconds of tracing every layer (the fields and the trajectory plugin).
    pub trajectory_s: f64,
    /// Seconds in the ordering plugin, summed over layers.
    pub ordering_s: f64,
}

/// Plate outline and holes as closed polygons (outline first).
pub fn plate_outlines(plate: &PlateFile) -> Result<Vec<Vec<[f64; 2]>>> {
    let mut topology = Topology::build(plate.vertices.len(), &plate.faces)
        .map_err(|e| Error::computation("toolpaths", format!("plate mesh: {e}")))?;
    let v = &plate.vertices;
    topology.sort_loops_by_length(|a, b| (v[a][0] - v[b][0]).hypot(v[a][1] - v[b][1]));
    Ok(topology
        .boundary_loops
        .iter()
        .map(|l| l.iter().map(|&i| v[i]).collect())
        .collect())
}

/// Runs the trajectory and ordering plugins on every layer of `plate`.
pub fn generate(
    plate: &PlateFile,
    material: &Material,
    trajectory: &TrajectoryPlugin,
    ordering: &OrderingPlugin,
    mut on_layer: impl FnMut(u32),
) -> Result<Toolpaths> {
    let traced = trace(plate, material, trajectory, None, &mut on_layer)?;
    order(traced, plate, ordering)
}

/// Every layer's curves as the trajectory plugin gave them (not yet ordered).
#[derive(Debug, Clone)]
pub struct Traced {
    /// Layers bottom first, in plate coordinates.
    pub paths: PathsFile,
    /// Wall seconds of tracing every layer (the fields and the trajectory plugin).
    pub trajectory_s: f64,
}

/// Runs the trajectory plugin on every layer of `plate`, on the plate split 1:4
/// ([`TraceMesh`]) with the field whose mean over each face is the face's designed direction
/// θ1 + t_k·θ2, plus the mean of its corners' `corrections[k][v]` (radians, one per layer
/// and plate vertex) when given. A plugin that traces every layer of a plate in one call gets
/// them all at once; any other traces as many layers at a time as the thread pool has
/// threads (the ABI requires plugins to be thread-safe and deterministic). `on_layer` hears
/// of each layer, in order, once it is traced.
pub fn trace(
    plate: &PlateFile,
    material: &Material,
    trajectory: &TrajectoryPlugin,
    corrections: Option<&[Vec<f64>]>,
    mut on_layer: impl FnMut(u32),
) -> Result<Traced> {
    let layers = material.print.layers;
    let mesh = TraceMesh::new(plate)?;
    let designed = field::designed_face_angles(plate, layers as usize);
    let face_angles = |layer: usize| -> Vec<f64> {
        designed
            .iter()
            .enumerate()
            .map(|(f, angles)| {
                let correction = corrections.map_or(0.0, |c| {
                    plate.faces[f].iter().map(|&v| c[layer][v]).sum::<f64>() / 3.0
                });
                angles[layer] + correction
            })
            .collect()
    };
    let started = Instant::now();
    let all: Vec<u32> = (1..=layers).collect();
    let out = if trajectory.traces_layers_together() {
        let fields: Vec<Vec<f64>> = all
            .par_iter()
            .map(|&k| mesh.field(&face_angles(k as usize - 1)))
            .collect();
        let requests: Vec<TrajectoryRequest> = all
            .iter()
            .zip(&fields)
            .map(|(&k, field)| layer_request(&mesh, field, material, k))
            .collect();
        let traced = trajectory.generate_layers(&requests)?;
        let mut out = Vec::with_capacity(traced.len());
        for (request, paths) in requests.iter().zip(traced) {
            on_layer(request.layer_index);
            out.push(PathLayer {
                index: request.layer_index,
                z: request.layer_z_mm,
                paths,
            });
        }
        out
    } else {
        let mut out = Vec::with_capacity(layers as usize);
        for group in all.chunks(rayon::current_num_threads().max(1)) {
            let traced: Vec<Result<PathLayer>> = group
                .par_iter()
                .map(|&k| {
                    let field = mesh.field(&face_angles(k as usize - 1));
                    let request = layer_request(&mesh, &field, material, k);
                    let paths = trajectory.generate(&request)?;
                    Ok(PathLayer {
                        index: k,
                        z: request.layer_z_mm,
                        paths,
                    })
                })
                .collect();
            for layer in traced {
                let layer = layer?;
                on_layer(layer.index);
                out.push(layer);
            }
        }
        out
    };
    Ok(Traced {
        paths: PathsFile { layers: out },
        trajectory_s: started.elapsed().as_secs_f64(),
    })
}

/// The request of layer `k` (1-based) of `mesh` along `field` (one angle per vertex of
/// `mesh`).
fn layer_request<'a>(
    mesh: &'a TraceMesh,
    field: &'a [f64],
    material: &Material,
    k: u32,
) -> TrajectoryRequest<'a> {
    let height = material.print.layer_height_mm;
    TrajectoryRequest {
        plate_vertices: &mesh.vertices,
        faces: &mesh.faces,
        field_angle_rad: field,
        spacing_mm: material.print.path_spacing_mm,
        layer_index: k,
        layer_count: material.print.layers,
        layer_height_mm: height,
        layer_z_mm: f64::from(k) * height,
        options: "",
        seed: u64::from(k),
    }
}

/// Orders every traced layer with the ordering plugin: the first layer starts from the
/// plate's corner nearest the bed origin, each next one where the previous one ended.
pub fn order(traced: Traced, plate: &PlateFile, ordering: &OrderingPlugin) -> Result<Toolpaths> {
    let mut start = plate.vertices.iter().fold([f64::INFINITY; 2], |lo, p| {
        [lo[0].min(p[0]), lo[1].min(p[1])]
    });
    let mut ordering_s = 0.0;
    let mut layers = traced.paths.layers;
    for layer in &mut layers {
        let t = Instant::now();
        let seed = u64::from(layer.index);
        let order = ordering.order(&layer.paths, start, "", seed)?;
        layer.paths = apply_ordering(&layer.paths, &order);
        ordering_s += t.elapsed().as_secs_f64();
        if let Some(last) = layer.paths.last().and_then(|c| c.last()) {
            start = *last;
        }
    }
    Ok(Toolpaths {
        paths: PathsFile { layers },
        trajectory_s: traced.trajectory_s,
        ordering_s,
    })
}

/// Writes `layers/layer-NN.svg` pictures into `dir`.
pub fn write_layer_pictures(
    dir: &std::path::Path,
    plate: &PlateFile,
    paths: &PathsFile,
) -> Result<()> {
    let outlines = plate_outlines(plate)?;
    let layers_dir = dir.join("layers");
    std::fs::create_dir_all(&layers_dir).map_err(|e| Error::io(&layers_dir, &e))?;
    for layer in &paths.layers {
        let title = format!(
            "layer {} of {}, top at z = {:.2} mm, {} paths",
            layer.index,
            paths.layers.len(),
            layer.z,
            layer.paths.len()
        );
        // Drawn by the stripes crate, which the host links as a built-in plugin anyway.
        let svg = shrink_morph_stripes::layer_svg(&outlines, &layer.paths, &title);
        let path = layers_dir.join(format!("layer-{:02}.svg", layer.index));
        crate::formats::write_atomic(&path, |w| w.write_all(svg.as_bytes()))?;
    }
    Ok(())
}
