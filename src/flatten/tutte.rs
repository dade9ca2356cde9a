//! Tutte initialisation of the flattening (METHOD.md §2, first bullet): the longest boundary
//! loop is laid on a circle by arc length, every other hole is closed by a fan around an
//! added centre vertex (for this step only), and interior vertices come from a harmonic
//! solve with the circle as Dirichlet data: cotangent weights when they give an embedding
//! without turned-over faces, positive (graph) weights otherwise, which always do.

use nalgebra::{Vector2, Vector3};

use super::geometry::{signed_area_2d, SurfaceFrames};
use crate::numerics::{
    parallelism_for, CholeskyVariant, FactorError, FactorParams, FreeDofs, Storage,
    SymmetricFactor, SymmetricPattern,
};

/// Why a Tutte embedding could not be computed.
#[derive(Debug, Clone, PartialEq)]
pub enum TutteError {
    /// The mesh has no boundary loop to pin.
    NoBoundary,
    /// A face (index in the mesh, or ≥ face count for a hole-filling face) has no area.
    DegenerateFace(usize),
    /// The harmonic system could not be factorized.
    Solver(FactorError),
}

impl std::fmt::Display for TutteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TutteError::NoBoundary => write!(f, "the mesh has no boundary (a closed surface)"),
            TutteError::DegenerateFace(i) => write!(f, "face {} has zero area", i + 1),
            TutteError::Solver(m) => write!(f, "harmonic solve failed: {m}"),
        }
    }
}

/// Computes a Tutte embedding of the surface. `boundary_loops[0]` must be the outer loop (the
/// longest); its vertices go counter-clockwise on a circle whose perimeter equals the loop's
/// length, so the embedding keeps the faces' orientation and roughly the surface's scale.
pub fn tutte_embedding(
    positions: &[Vector3<f64>],
    faces: &[[usize; 3]],
    boundary_loops: &[Vec<usize>],
) -> Result<Vec<Vector2<f64>>, TutteError> {
    let outer = boundary_loops.first().ok_or(TutteError::NoBoundary)?;
    if outer.len() < 3 {
        return Err(TutteError::NoBoundary);
    }
    // Close the holes: a centre vertex per hole, one triangle per hole edge.
    let mut all_positions = positions.to_vec();
    let mut all_faces = faces.to_vec();
    for hole in &boundary_loops[1..] {
        let centre = all_positions.len();
        let mean = hole.iter().map(|&v| positions[v]).sum::<Vector3<f64>>() / hole.len() as f64;
        all_positions.push(mean);
        for i in 0..hole.len() {
            // Boundary loops run with the faces, so the filling face runs each edge backwards.
            all_faces.push([hole[(i + 1) % hole.len()], hole[i], centre]);
        }
    }
    let n = all_positions.len();
    let mut plate = vec![Vector2::zeros(); n];
    let mut pinned = vec![false; n];
    let edge_length = |i: usize| -> f64 {
        (positions[outer[(i + 1) % outer.len()]] - positions[outer[i]]).norm()
    };
    let perimeter: f64 = (0..outer.len()).map(edge_length).sum();
    let radius = perimeter / std::f64::consts::TAU;
    let mut arc = 0.0;
    for (i, &v) in outer.iter().enumerate() {
        let angle = std::f64::consts::TAU * arc / perimeter;
        plate[v] = Vector2::new(radius * angle.cos(), radius * angle.sin());
        pinned[v] = true;
        arc += edge_length(i);
    }
    let free = FreeDofs::new(n, |v| !pinned[v]);

    // Cotangent weights follow the surface's shape best but can be negative (obtuse
    // triangles) and then fold the embedding; positive weights never do (Tutte's theorem:
    // a convex boundary and positive weights give an embedding without turned-over faces).
    let injective = |plate: &[Vector2<f64>]| faces.iter().all(|f| signed_area_2d(plate, f) > 0.0);
    match SurfaceFrames::new(&all_positions, &all_faces) {
        Ok(frames) => {
            let mut cotangent = plate.clone();
            harmonic(&mut cotangent, &free, &all_faces, |f| {
                frames.laplacian_block(f)
            })?;
            if injective(&cotangent) {
                cotangent.truncate(positions.len());
                return Ok(cotangent);
            }
        }
        Err(f) if f < faces.len() => return Err(TutteError::DegenerateFace(f)),
        // A degenerate hole-filling face: only the positive weights can do without it.
        Err(_) => {}
    }
    harmonic(&mut plate, &free, &all_faces, |_| UNIFORM_BLOCK)?;
    plate.truncate(positions.len());
    Ok(plate)
}

/// The graph Laplacian's share of one triangle: weight ½ on each of its edges (an interior
/// edge gets 1 from its two faces).
const UNIFORM_BLOCK: [f64; 9] = [1.0, -0.5, -0.5, -0.5, 1.0, -0.5, -0.5, -0.5, 1.0];

/// Solves the Laplacian system assembled from the per-face 3×3 `block`s (row-major, over
/// the face's corners) for the free vertices of `plate`, the others being Dirichlet data.
fn harmonic(
    plate: &mut [Vector2<f64>],
    free: &FreeDofs,
    faces: &[[usize; 3]],
    block: impl Fn(usize) -> [f64; 9],
) -> Result<(), TutteError> {
    let free_count = free.count();
    if free_count == 0 {
        return Ok(());
    }
    let elements: Vec<_> = faces.iter().map(|f| free.of_element(f)).collect();
    let pattern = SymmetricPattern::new(free_count, &elements, Storage::Lower);
    let mut values = pattern.zero_values();
    // Right-hand side: −L_free,pinned · x_pinned, per coordinate.
    let mut rhs = faer::Mat::<f64>::zeros(free_count, 2);
    for (f, face) in faces.iter().enumerate() {
        let block = block(f);
        pattern.add_element(&mut values, f, &block);
        for i in 0..3 {
            let Some(r) = free.get(face[i]) else {
                continue;
            };
            for j in 0..3 {
                if free.get(face[j]).is_none() {
                    let p = plate[face[j]];
                    rhs[(r, 0)] -= block[3 * i + j] * p.x;
                    rhs[(r, 1)] -= block[3 * i + j] * p.y;
                }
            }
        }
    }
    let par = parallelism_for(free_count);
    let params = FactorParams {
        variant: CholeskyVariant::Supernodal,
        rhs_columns: 2,
        max_parallelism: par,
    };
    let mut factor = SymmetricFactor::new(&pattern, &params).map_err(TutteError::Solver)?;
    factor.llt(&values, par).map_err(TutteError::Solver)?;
    factor.solve_in_place(rhs.as_mut(), par);
    for (v, p) in plate.iter_mut().enumerate() {
        if let Some(r) = free.get(v) {
            *p = Vector2::new(rhs[(r, 0)], rhs[(r, 1)]);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat square grid with `n`×`n` cells over [0, 1]², counter-clockwise faces.
    fn grid(n: usize) -> (Vec<Vector3<f64>>, Vec<[usize; 3]>) {
        let mut pos = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                pos.push(Vector3::new(i as f64 / n as f64, j as f64 / n as f64, 0.0));
            }
        }
        let id = |i: usize, j: usize| j * (n + 1) + i;
        let mut faces = Vec::new();
        for j in 0..n {
            for i in 0..n {
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (pos, faces)
    }

    #[test]
    fn tutte_of_grid_is_injective_and_counter_clockwise() {
        let (pos, faces) = grid(6);
        let topo = crate::mesh::Topology::build(pos.len(), &faces).unwrap();
        let plate = tutte_embedding(&pos, &faces, &topo.boundary_loops).unwrap();
        for face in &faces {
            assert!(signed_area_2d(&plate, face) > 0.0);
        }
        // Boundary on a circle of perimeter 4.
        let r = 4.0 / std::f64::consts::TAU;
        for &v in &topo.boundary_loops[0] {
            assert!((plate[v].norm() - r).abs() < 1e-12);
        }
    }

    #[test]
    fn tutte_with_a_hole_is_injective() {
        // Remove the two triangles of an interior cell to make a hole.
        let (pos, mut faces) = grid(6);
        faces.retain(|f| !(f[0] == 3 * 7 + 3 && (f[1] == 3 * 7 + 4 || f[1] == 4 * 7 + 4)));
        assert_eq!(faces.len(), 70);
        let mut topo = crate::mesh::Topology::build(pos.len(), &faces).unwrap();
        topo.sort_loops_by_length(|a, b| (pos[a] - pos[b]).norm());
        assert_eq!(topo.boundary_loops.len(), 2);
        let plate = tutte_embedding(&pos, &faces, &topo.boundary_loops).unwrap();
        for face in &faces {
            assert!(signed_area_2d(&plate, face) > 0.0);
        }
    }

    #[test]
    fn closed_mesh_has_no_boundary() {
        let pos = vec![Vector3::zeros(); 4];
        assert_eq!(
            tutte_embedding(&pos, &[[0, 1, 2]], &[]),
            Err(TutteError::NoBoundary)
        );
    }
}
