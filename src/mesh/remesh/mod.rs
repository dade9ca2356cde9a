//! Isotropic remeshing to a face count: the working resolution of a design (issue 25).
//!
//! The scheme of Botsch & Kobbelt, "A remeshing approach to multiresolution modeling"
//! (2004), written for this crate: with a target edge length L, each round splits edges
//! longer than 4/3·L, collapses edges shorter than 4/5·L, flips edges toward valence 6
//! (interior) and 4 (boundary), and smooths every vertex tangentially, then projects it back
//! onto the input surface. Boundary vertices move only along the input's boundary polyline
//! and sharp boundary corners stay; collapses that would change the topology (the link
//! condition, an interior edge between two boundary vertices, a hole shrunk to a triangle)
//! are refused, so the disc and every hole stay. Sequential edits and a pure per-vertex
//! smoothing make the result the same for any thread count.

mod closest;
mod editable;
mod quality;

pub use quality::{
    is_badly_shaped, mesh_min_angle_deg, sliver_area_fraction, Deviation, NEEDLE_ANGLE_DEG,
    SLIVER_ANGLE_DEG, SLIVER_AREA_FRACTION,
};

use super::{Topology, TopologyError, TriMesh};
use closest::ClosestGrid;
use editable::EditableMesh;
use nalgebra::Vector3;
use rayon::prelude::*;

/// Settings of [`remesh`].
#[derive(Debug, Clone, PartialEq)]
pub struct RemeshOptions {
    /// Faces the result should have: it ends at most this many, and near it (≥ 1).
    pub target_faces: usize,
    /// Rounds of split, collapse, flip and smoothing at the target edge length (≥ 1).
    pub rounds: usize,
    /// A boundary vertex whose outline turns by more than this (degrees), measured over two
    /// target edge lengths each way (finer steps, such as a staircase of grid cells, are
    /// below the working resolution), is a corner that stays.
    pub corner_angle_deg: f64,
}

impl Default for RemeshOptions {
    fn default() -> Self {
        RemeshOptions {
            target_faces: 10_000,
            rounds: 8,
            corner_angle_deg: 60.0,
        }
    }
}

/// What [`remesh`] did and how far the result is from its input.
#[derive(Debug, Clone, PartialEq)]
pub struct RemeshReport {
    /// Faces of the input.
    pub input_faces: usize,
    /// Faces of the result.
    pub output_faces: usize,
    /// The edge length the rounds aimed at (mm).
    pub target_edge_mm: f64,
    /// Distance between the result and the input surface.
    pub deviation: Deviation,
    /// Largest distance from a boundary vertex of either mesh to the other's boundary (mm).
    pub boundary_deviation_mm: f64,
    /// Smallest corner angle of the input (degrees).
    pub min_angle_before_deg: f64,
    /// Smallest corner angle of the result (degrees).
    pub min_angle_after_deg: f64,
    /// Sharp boundary corners kept in place.
    pub corners: usize,
}

/// Why a mesh could not be remeshed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RemeshError {
    /// The mesh has no faces, or the options ask for none.
    #[error("nothing to remesh: {faces} faces to {target_faces} faces")]
    Empty {
        /// Faces of the input.
        faces: usize,
        /// Faces asked for.
        target_faces: usize,
    },
    /// The input is not an oriented manifold.
    #[error("the mesh to remesh is not an oriented manifold: {0}")]
    Topology(TopologyError),
    /// The result lost or gained a hole or a handle (a bug, reported rather than passed on).
    #[error(
        "remeshing changed the (boundary loops, Euler characteristic) from {before:?} to {after:?}"
    )]
    ChangedTopology {
        /// Boundary loops and Euler characteristic of the input.
        before: (usize, i64),
        /// The same of the result.
        after: (usize, i64),
    },
}

/// The edge length of equilateral triangles that tile `area` (mm²) with `faces` faces.
fn edge_length_for(area: f64, faces: usize) -> f64 {
    (4.0 * area / (3f64.sqrt() * faces as f64)).sqrt()
}

/// The input surface and its boundary, for projections.
struct Surface {
    faces: ClosestGrid,
    boundary: Option<ClosestGrid>,
}

/// Remeshes `mesh` (an oriented manifold) isotropically to at most `options.target_faces`
/// faces, keeping its boundary loops, holes and sharp boundary corners, and reports the
/// deviation from the input. Errors: empty input or target, a non-manifold input, or a
/// result whose topology differs (never expected).
pub fn remesh(
    mesh: &TriMesh,
    options: &RemeshOptions,
) -> Result<(TriMesh, RemeshReport), RemeshError> {
    if mesh.faces.is_empty() || options.target_faces == 0 {
        return Err(RemeshError::Empty {
            faces: mesh.face_count(),
            target_faces: options.target_faces,
        });
    }
    let topology =
        Topology::build(mesh.vertex_count(), &mesh.faces).map_err(RemeshError::Topology)?;
    let surface = Surface {
        faces: ClosestGrid::new(quality::triangles(mesh), quality::grid_cell(mesh)),
        boundary: boundary_grid(mesh, &topology),
    };
    let mut edge = edge_length_for(mesh.total_area(), options.target_faces);
    let boundary = topology.boundary_vertex_mask(mesh.vertex_count());
    let corner = sharp_corners(mesh, &topology, 2.0 * edge, options.corner_angle_deg);
    let corners = corner.iter().filter(|&&c| c).count();
    let mut editable =
        EditableMesh::new(mesh.positions.clone(), mesh.faces.clone(), boundary, corner);
    for _ in 0..options.rounds.max(1) {
        round(&mut editable, edge, &surface);
    }
    settle_face_count(&mut editable, &mut edge, options.target_faces, &surface);
    widen_angles(&mut editable);
    remove_needles(&mut editable, edge);
    let (positions, faces) = editable.compact();
    let result = TriMesh::new(positions, faces);
    check_topology(mesh, &topology, &result)?;
    let report = RemeshReport {
        input_faces: mesh.face_count(),
        output_faces: result.face_count(),
        target_edge_mm: edge,
        deviation: quality::deviation(&result, mesh, &surface.faces),
        boundary_deviation_mm: boundary_deviation(
            mesh,
            &topology,
            &result,
            surface.boundary.as_ref(),
        ),
        min_angle_before_deg: mesh_min_angle_deg(mesh),
        min_angle_after_deg: mesh_min_angle_deg(&result),
        corners,
    };
    Ok((result, report))
}

/// Rescales the edge length by the face count's distance from `target_faces` (boundary
/// triangles, corners and refused collapses keep it off the area's estimate) and settles
/// again, until the count is within [`FACE_COUNT_SLACK`] below `target_faces`, or at most
/// `target_faces` after a few tries.
fn settle_face_count(
    mesh: &mut EditableMesh,
    edge: &mut f64,
    target_faces: usize,
    surface: &Surface,
) {
    for attempt in 0..6 {
        let faces = mesh.face_count() as f64;
        let target = target_faces as f64;
        let close = faces >= (1.0 - FACE_COUNT_SLACK) * target || attempt >= 3;
        if faces <= target && close {
            return;
        }
        // Aim inside the slack, so that the next count lands in it rather than above.
        *edge *= (faces / ((1.0 - 0.5 * FACE_COUNT_SLACK) * target)).sqrt();
        for _ in 0..2 {
            round(mesh, *edge, surface);
        }
    }
}

/// How far below the target face count a result may end (fraction of it).
const FACE_COUNT_SLACK: f64 = 0.08;

/// The boundary loops' edges as degenerate triangles; `None` for a closed mesh.
fn boundary_grid(mesh: &TriMesh, topology: &Topology) -> Option<ClosestGrid> {
    let segments = boundary_segments(mesh, topology);
    (!segments.is_empty()).then(|| ClosestGrid::new(segments, quality::grid_cell(mesh)))
}

fn boundary_segments(mesh: &TriMesh, topology: &Topology) -> Vec<[Vector3<f64>; 3]> {
    topology
        .boundary_loops
        .iter()
        .flat_map(|lp| {
            (0..lp.len()).map(move |i| {
                let a = mesh.positions[lp[i]];
                let b = mesh.positions[lp[(i + 1) % lp.len()]];
                [a, b, b]
            })
        })
        .collect()
}

/// Largest distance from the boundary vertices of `result` to `input`'s boundary and back.
fn boundary_deviation(
    input: &TriMesh,
    input_topology: &Topology,
    result: &TriMesh,
    input_boundary: Option<&ClosestGrid>,
) -> f64 {
    let Some(input_boundary) = input_boundary else {
        return 0.0;
    };
    let Ok(result_topology) = Topology::build(result.vertex_count(), &result.faces) else {
        return f64::INFINITY;
    };
    let Some(result_boundary) = boundary_grid(result, &result_topology) else {
        return f64::INFINITY;
    };
    let farthest = |loops: &[Vec<usize>], mesh: &TriMesh, grid: &ClosestGrid| {
        loops
            .iter()
            .flatten()
            .map(|&v| grid.closest(&mesh.positions[v]).1)
            .fold(0.0, f64::max)
    };
    farthest(&result_topology.boundary_loops, result, input_boundary).max(farthest(
        &input_topology.boundary_loops,
        input,
        &result_boundary,
    ))
}

/// Boundary loops and Euler characteristic V − E + F.
fn topology_signature(mesh: &TriMesh, topology: &Topology) -> (usize, i64) {
    let euler =
        mesh.vertex_count() as i64 - topology.edge_count() as i64 + mesh.face_count() as i64;
    (topology.boundary_loops.len(), euler)
}

fn check_topology(
    input: &TriMesh,
    topology: &Topology,
    result: &TriMesh,
) -> Result<(), RemeshError> {
    let before = topology_signature(input, topology);
    let result_topology =
        Topology::build(result.vertex_count(), &result.faces).map_err(RemeshError::Topology)?;
    let after = topology_signature(result, &result_topology);
    if before != after {
        return Err(RemeshError::ChangedTopology { before, after });
    }
    Ok(())
}

/// Per vertex: a boundary vertex where the outline turns by more than `angle_deg` between
/// the points one `length` (mm, along the loop) before and after it, and by more than its
/// neighbours within that length (one corner per bend).
fn sharp_corners(mesh: &TriMesh, topology: &Topology, length: f64, angle_deg: f64) -> Vec<bool> {
    let mut corner = vec![false; mesh.vertex_count()];
    for lp in &topology.boundary_loops {
        let n = lp.len();
        let at = |i: isize| mesh.positions[lp[i.rem_euclid(n as isize) as usize]];
        // Steps along the loop to cover `length` from i in direction `dir` (at most n/3).
        let reach = |i: isize, dir: isize| {
            let (mut walked, mut k) = (0.0, 0isize);
            while walked < length && (k as usize) < n / 3 {
                walked += (at(i + dir * (k + 1)) - at(i + dir * k)).norm();
                k += 1;
            }
            k
        };
        let turns: Vec<(f64, isize)> = (0..n as isize)
            .map(|i| {
                let (back, ahead) = (reach(i, -1), reach(i, 1));
                let turn = (at(i) - at(i - back)).angle(&(at(i + ahead) - at(i)));
                (turn.to_degrees(), back.max(ahead))
            })
            .collect();
        for i in 0..n as isize {
            let (turn, window) = turns[i as usize];
            let strongest = (-window..=window).filter(|&k| k != 0).all(|k| {
                let other = turns[(i + k).rem_euclid(n as isize) as usize].0;
                turn > other || (turn == other && k > 0)
            });
            if turn > angle_deg && strongest {
                corner[lp[i as usize]] = true;
            }
        }
    }
    corner
}

/// One round at edge length `edge`: splits, collapses, flips, then smoothing and projection.
fn round(mesh: &mut EditableMesh, edge: f64, surface: &Surface) {
    let long = 4.0 / 3.0 * edge;
    for [a, b] in mesh.edges() {
        let (p, q) = (mesh.positions[a], mesh.positions[b]);
        if (p - q).norm() > long {
            mesh.split(a, b, 0.5 * (p + q));
        }
    }
    for [a, b] in mesh.edges() {
        if !(mesh.vertex_alive[a] && mesh.vertex_alive[b]) {
            continue;
        }
        if (mesh.positions[a] - mesh.positions[b]).norm() < 0.8 * edge {
            if let Some((remove, keep, point)) = plan_collapse(mesh, a, b) {
                mesh.collapse(remove, keep, point, long);
            }
        }
    }
    for [a, b] in mesh.edges() {
        mesh.flip_toward_regular(a, b);
    }
    smooth_and_project(mesh, surface);
}

/// Flips toward wider angles until no flip helps (at most a few sweeps): the last touch,
/// which moves no vertex.
fn widen_angles(mesh: &mut EditableMesh) {
    for _ in 0..4 {
        let mut flipped = false;
        for [a, b] in mesh.edges() {
            flipped |= mesh.flip_toward_wider_angles(a, b);
        }
        if !flipped {
            break;
        }
    }
}

/// Collapses the shortest edge it can of every face still narrower than a needle's angle
/// after the flips (where a vertex lies almost on the opposite edge and that edge cannot be
/// flipped), allowing edges up to twice `edge` long; a few sweeps.
fn remove_needles(mesh: &mut EditableMesh, edge: f64) {
    for _ in 0..4 {
        let needles = mesh.needles();
        if needles.is_empty() {
            return;
        }
        for face in needles {
            if !mesh.has_face(face) {
                continue;
            }
            let mut sides = [0, 1, 2].map(|k| [face[k], face[(k + 1) % 3]]);
            let length = |[a, b]: [usize; 2]| (mesh.positions[a] - mesh.positions[b]).norm();
            sides.sort_by(|&s, &t| length(s).total_cmp(&length(t)));
            for [a, b] in sides {
                let collapsed = plan_collapse(mesh, a, b).is_some_and(|(remove, keep, point)| {
                    mesh.collapse(remove, keep, point, 2.0 * edge)
                });
                if collapsed {
                    break;
                }
            }
        }
        widen_angles(mesh);
    }
}

/// Which end of a–b goes, which stays and where: a boundary or corner vertex keeps its
/// place, otherwise both meet at the midpoint. `None` when both are corners.
fn plan_collapse(mesh: &EditableMesh, a: usize, b: usize) -> Option<(usize, usize, Vector3<f64>)> {
    let (pa, pb) = (mesh.positions[a], mesh.positions[b]);
    match (mesh.corner[a], mesh.corner[b]) {
        (true, true) => None,
        (true, false) => Some((b, a, pa)),
        (false, true) => Some((a, b, pb)),
        _ if mesh.boundary[a] && !mesh.boundary[b] => Some((b, a, pa)),
        _ if mesh.boundary[b] && !mesh.boundary[a] => Some((a, b, pb)),
        _ => Some((a, b, 0.5 * (pa + pb))),
    }
}

/// Moves every live vertex but the corners halfway to its neighbours' centroid (within the
/// tangent plane inside, along the outline on the boundary), then onto the input surface or
/// its boundary, unless that folds or narrows a face ([`EditableMesh::move_vertex`]).
fn smooth_and_project(mesh: &mut EditableMesh, surface: &Surface) {
    let moved: Vec<Option<Vector3<f64>>> = (0..mesh.positions.len())
        .into_par_iter()
        .map(|v| {
            if !mesh.vertex_alive[v] || mesh.corner[v] {
                return None;
            }
            let p = mesh.positions[v];
            if mesh.boundary[v] {
                let ends = mesh.boundary_neighbours(v);
                let grid = surface.boundary.as_ref()?;
                let [s, t] = ends[..] else { return None };
                let q = 0.5 * (mesh.positions[s] + mesh.positions[t]);
                return Some(grid.closest(&(p + 0.5 * (q - p))).0);
            }
            let around = mesh.neighbours(v);
            let q = around
                .iter()
                .map(|&u| mesh.positions[u])
                .sum::<Vector3<f64>>()
                / around.len() as f64;
            let n = mesh.vertex_normal(v).try_normalize(0.0).unwrap_or_default();
            let step = (q - p) - n * n.dot(&(q - p));
            Some(surface.faces.closest(&(p + 0.5 * step)).0)
        })
        .collect();
    // One vertex at a time, each checked against its neighbours' current places, so that no
    // two moves fold a face between them.
    for (v, p) in moved.into_iter().enumerate() {
        if let Some(p) = p {
            mesh.move_vertex(v, p);
        }
    }
}
