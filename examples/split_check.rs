//! Whether a design holds at a finer resolution: for each design directory (`plate.json`,
//! `target.obj` and a paths file, as `shrink-morph design` writes them) splits every plate
//! triangle into four (edge midpoints; each child keeps its parent's θ1, θ2 at a midpoint is
//! the mean of the edge's ends, the target's midpoints are the target edges' midpoints) and
//! solves both plates from their targets: with the designed field, then along the printed
//! curves (measured on each plate's own faces). A design that only holds at its own mesh
//! moves when θ2 is really linear inside each face. The designed split plate is also
//! solved from the coarse plate's equilibrium (split the same way): when that lands
//! elsewhere than the solve from the target, the split plate has two equilibria.
//!
//! Run: `cargo run --release --example split_check -- DIR [DIR ...] [--paths NAME]`
//! (`NAME` defaults to `paths.json`).

use std::collections::HashMap;
use std::path::Path;

use nalgebra::Vector3;
use shrink_morph::as_printed::{self, AsPrintedOptions};
use shrink_morph::formats::report::{distances, Distance};
use shrink_morph::formats::{PathsFile, PlateFile};
use shrink_morph::mesh::{read_obj, TriMesh};
use shrink_morph::profiles::{load_material, Material};
use shrink_morph::simulate::{EquilibriumSolver, ShellModel};
use shrink_morph::toolpaths::field::designed_face_angles;

/// The plate and target with every triangle split into four at the edge midpoints.
fn split(plate: &PlateFile, target: &TriMesh) -> (PlateFile, TriMesh) {
    let mut vertices = plate.vertices.clone();
    let mut theta2 = plate.theta2.clone();
    let mut positions = target.positions.clone();
    let mut midpoints: HashMap<(usize, usize), usize> = HashMap::new();
    let mut midpoint = |a: usize, b: usize| {
        *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
            let (p, q) = (plate.vertices[a], plate.vertices[b]);
            vertices.push([0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])]);
            theta2.push(0.5 * (plate.theta2[a] + plate.theta2[b]));
            positions.push(0.5 * (target.positions[a] + target.positions[b]));
            vertices.len() - 1
        })
    };
    let mut faces = Vec::with_capacity(4 * plate.faces.len());
    let mut theta1 = Vec::with_capacity(4 * plate.faces.len());
    for (&[a, b, c], &t1) in plate.faces.iter().zip(&plate.theta1) {
        let (ab, bc, ca) = (midpoint(a, b), midpoint(b, c), midpoint(c, a));
        faces.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        theta1.extend([t1; 4]);
    }
    let plate = PlateFile::new(
        vertices,
        faces.clone(),
        theta1,
        theta2,
        plate.material.clone(),
    );
    (plate, TriMesh::new(positions, faces))
}

/// The designed plate solved from `start`: its distance to `target` and its shape.
fn designed(
    plate: &PlateFile,
    target: &TriMesh,
    start: &[Vector3<f64>],
    material: &Material,
    options: &AsPrintedOptions,
) -> shrink_morph::Result<(Distance, Vec<Vector3<f64>>)> {
    let mut model = ShellModel::of_plate(plate, material)
        .map_err(|e| shrink_morph::Error::computation("simulate", e.to_string()))?;
    model.set_layer_angles(&designed_face_angles(plate, model.layer_count()))?;
    let mut solver = EquilibriumSolver::new(&model)?;
    let zero: Vec<f64> = vec![0.0; model.vertex_count()];
    let eq = solver.solve(&model, &zero, start, &options.newton)?;
    Ok((distances(target, &eq.positions).1, eq.positions))
}

fn row(name: &str, coarse: &Distance, fine: &Distance) {
    println!(
        "{name:>9}: {:.3} / {:.3} % → split {:.3} / {:.3} % ({:.2}× / {:.2}×)",
        coarse.avg_pct,
        coarse.max_pct,
        fine.avg_pct,
        fine.max_pct,
        fine.avg_pct / coarse.avg_pct,
        fine.max_pct / coarse.max_pct
    );
}

fn measure(dir: &Path, paths_name: &str) -> shrink_morph::Result<()> {
    let plate = PlateFile::read(&dir.join("plate.json"))?;
    let target = read_obj(&dir.join("target.obj"))?;
    let paths = PathsFile::read(&dir.join(paths_name))?;
    let material: Material = match &plate.material {
        Some(m) => m.clone(),
        None => load_material("polymax-pla-grey")?,
    };
    let options = AsPrintedOptions {
        robustness: None,
        ..AsPrintedOptions::default()
    };
    let (fine_plate, fine_target) = split(&plate, &target);
    println!(
        "{}: {} faces → {}",
        dir.display(),
        plate.faces.len(),
        fine_plate.faces.len()
    );
    let (coarse, shape) = designed(&plate, &target, &target.positions, &material, &options)?;
    let start = &fine_target.positions;
    let (fine, _) = designed(&fine_plate, &fine_target, start, &material, &options)?;
    row("designed", &coarse, &fine);
    // The same split plate started from the coarse plate's shape, split: a second
    // equilibrium there means the split plate is multistable, not that the design moved.
    let coarse_shape = split(&plate, &TriMesh::new(shape, plate.faces.clone())).1;
    let start = &coarse_shape.positions;
    let (from_coarse, _) = designed(&fine_plate, &fine_target, start, &material, &options)?;
    row("from it", &coarse, &from_coarse);
    let coarse = as_printed::predict(&target, &plate, &material, &paths, &options)?.distance;
    let fine =
        as_printed::predict(&fine_target, &fine_plate, &material, &paths, &options)?.distance;
    row("printed", &coarse, &fine);
    Ok(())
}

fn main() {
    let mut paths_name = String::from("paths.json");
    let mut dirs = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--paths" => paths_name = args.next().unwrap_or_default(),
            _ => dirs.push(a),
        }
    }
    for dir in &dirs {
        if let Err(e) = measure(Path::new(dir), &paths_name) {
            eprintln!("error: {dir}: {e}");
            std::process::exit(2);
        }
    }
}
