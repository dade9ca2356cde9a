//! Stripe curves from the stripe solution ψ (METHOD.md §6): per-corner texture coordinates,
//! isolines at multiples of 2π, singular faces, chaining into polylines and
//! Ramer–Douglas–Peucker simplification.
//!
//! Phases are kept in turns (2π = 1). Each vertex has τ_v = arg ψ_v / 2π; in a face, a
//! corner's texture coordinate is `σ·τ_v + n` with a sign σ (the line field's orientation
//! in that face) and an integer lift n, found by walking the face's edges with the integers
//! of each edge. Because only integers and exact negations are involved, every edge
//! crossing is computed once, per edge, and the two faces of an edge agree on it exactly.

use crate::mesh::PlateMesh;
use crate::solve::OneForm;

/// Curves and counts from one extraction.
pub(crate) struct Extraction {
    /// Polylines (before simplification), open or closed (first point repeated).
    pub polylines: Vec<Vec<[f64; 2]>>,
    /// Per polyline: whether its start / end lies inside a singular face (a stripe that
    /// ends inside the plate, at a fork) rather than on the plate outline.
    pub ends_inside: Vec<[bool; 2]>,
    /// Faces whose texture coordinates wind around a zero of ψ (stripe forks/ends).
    pub zero_faces: usize,
    /// Faces where the line field itself is singular (its orientation cannot be chosen).
    pub field_singular_faces: usize,
}

/// Sign and integer lift of a vertex's phase in a face frame: value = `sign·τ + lift`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Frame {
    sign: i64,
    lift: i64,
}

/// Per-edge integer data: hi's phase in lo's frame is `sign·τ_hi + lift` (turns), the
/// crossing levels m ∈ [first_level, first_level + count) and their node ids.
struct EdgeCrossings {
    sign: i64,
    lift: i64,
    first_level: i64,
    count: i64,
    first_node: usize,
}

/// Vertex phase in turns, nudged off exact integers so that no vertex lies on an isoline.
fn vertex_turns(psi: &[f64]) -> Vec<f64> {
    psi.chunks_exact(2)
        .map(|p| {
            let t = p[1].atan2(p[0]) / std::f64::consts::TAU;
            if t == 0.0 {
                1e-12
            } else {
                t
            }
        })
        .collect()
}

fn floor_of(frame: Frame, turns: f64) -> i64 {
    frame.lift + (frame.sign as f64 * turns).floor() as i64
}

/// Extracts the isolines at multiples of 2π of the phase of `psi` on `mesh`.
pub(crate) fn extract_isolines(mesh: &PlateMesh, form: &OneForm, psi: &[f64]) -> Extraction {
    let turns = vertex_turns(psi);
    let mut node_positions: Vec<[f64; 2]> = Vec::new();
    let mut crossings = Vec::with_capacity(mesh.edges.len());
    for (e, &[lo, hi]) in mesh.edges.iter().enumerate() {
        let sign = i64::from(form.sign[e]);
        let omega_turns = form.omega_rad[e] / std::f64::consts::TAU;
        let lift = (turns[lo] + omega_turns - sign as f64 * turns[hi]).round() as i64;
        let start = turns[lo];
        let end_minus_start = (sign as f64 * turns[hi] - turns[lo]) + lift as f64;
        let floor_start = start.floor() as i64;
        let floor_end = floor_of(Frame { sign, lift }, turns[hi]);
        let first_level = floor_start.min(floor_end) + 1;
        let count = (floor_end - floor_start).abs();
        let first_node = node_positions.len();
        let (p, q) = (mesh.positions[lo], mesh.positions[hi]);
        for m in first_level..first_level + count {
            let t = ((m as f64 - start) / end_minus_start).clamp(0.0, 1.0);
            node_positions.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
        }
        crossings.push(EdgeCrossings {
            sign,
            lift,
            first_level,
            count,
            first_node,
        });
    }

    // Nodes past this index are the interior ends placed in singular faces.
    let crossing_nodes = node_positions.len();
    let mut segments: Vec<[usize; 2]> = Vec::new();
    let mut zero_faces = 0;
    let mut field_singular_faces = 0;
    // (level in face frame, step along the face boundary, node)
    let mut face_crossings: Vec<(i64, usize, usize)> = Vec::new();
    for (f, face) in mesh.faces.iter().enumerate() {
        face_crossings.clear();
        let mut frame = Frame { sign: 1, lift: 0 };
        for step in 0..3 {
            let (u, w) = (face[step], face[(step + 1) % 3]);
            let e = mesh.face_edges[f][(step + 2) % 3];
            let c = &crossings[e];
            let lo_frame;
            let next = if u < w {
                lo_frame = frame;
                Frame {
                    sign: frame.sign * c.sign,
                    lift: frame.sign * c.lift + frame.lift,
                }
            } else {
                let next = Frame {
                    sign: frame.sign * c.sign,
                    lift: -frame.sign * c.sign * c.lift + frame.lift,
                };
                lo_frame = next;
                next
            };
            for k in 0..c.count {
                let level = lo_frame.sign * (c.first_level + k) + lo_frame.lift;
                face_crossings.push((level, step, c.first_node + k as usize));
            }
            frame = next;
        }
        let singular = frame != Frame { sign: 1, lift: 0 };
        if frame.sign != 1 {
            field_singular_faces += 1;
        } else if frame.lift != 0 {
            zero_faces += 1;
        }
        face_crossings.sort_unstable();
        let mut centroid = None;
        let mut i = 0;
        while i < face_crossings.len() {
            let level = face_crossings[i].0;
            let mut j = i;
            while j < face_crossings.len() && face_crossings[j].0 == level {
                j += 1;
            }
            let group = &face_crossings[i..j];
            if group.len() >= 2 {
                segments.push([group[0].2, group[1].2]);
            }
            if group.len() % 2 == 1 {
                // Only a singular face leaves a level unpaired: that stripe ends inside the
                // face, at its centroid (where ψ vanishes or the field turns).
                let last = group[group.len() - 1].2;
                let c = *centroid.get_or_insert_with(|| {
                    let [a, b, d] = face.map(|v| mesh.positions[v]);
                    [(a[0] + b[0] + d[0]) / 3.0, (a[1] + b[1] + d[1]) / 3.0]
                });
                node_positions.push(c);
                segments.push([last, node_positions.len() - 1]);
            }
            i = j;
        }
        debug_assert!(singular || face_crossings.len().is_multiple_of(2));
    }
    let chains = chain_segments(&node_positions, &segments);
    let ends_inside = chains
        .iter()
        .map(|c| c.end_nodes.map(|n| n >= crossing_nodes))
        .collect();
    Extraction {
        polylines: chains.into_iter().map(|c| c.points).collect(),
        ends_inside,
        zero_faces,
        field_singular_faces,
    }
}

/// A chained polyline and the nodes at its two ends.
struct Chain {
    points: Vec<[f64; 2]>,
    end_nodes: [usize; 2],
}

/// Chains segments sharing nodes into polylines; every node has at most two segments.
/// Open chains start at a node with one segment; the rest are closed loops.
fn chain_segments(positions: &[[f64; 2]], segments: &[[usize; 2]]) -> Vec<Chain> {
    const NONE: usize = usize::MAX;
    let mut neighbors = vec![[NONE; 2]; positions.len()];
    for &[a, b] in segments {
        for (from, to) in [(a, b), (b, a)] {
            let slots = &mut neighbors[from];
            if slots[0] == NONE {
                slots[0] = to;
            } else if slots[1] == NONE {
                slots[1] = to;
            }
        }
    }
    let degree = |n: usize| neighbors[n].iter().filter(|&&x| x != NONE).count();
    let mut visited = vec![false; positions.len()];
    let mut polylines = Vec::new();
    let walk = |start: usize, visited: &mut Vec<bool>| {
        let mut line = vec![positions[start]];
        visited[start] = true;
        let mut current = start;
        loop {
            let next = neighbors[current]
                .iter()
                .copied()
                .find(|&n| n != NONE && !visited[n]);
            match next {
                Some(n) => {
                    visited[n] = true;
                    line.push(positions[n]);
                    current = n;
                }
                None => {
                    if line.len() > 2 && neighbors[current].contains(&start) {
                        line.push(positions[start]);
                        current = start;
                    }
                    break;
                }
            }
        }
        Chain {
            points: line,
            end_nodes: [start, current],
        }
    };
    for start in 0..positions.len() {
        if !visited[start] && degree(start) == 1 {
            polylines.push(walk(start, &mut visited));
        }
    }
    for start in 0..positions.len() {
        if !visited[start] && degree(start) == 2 {
            polylines.push(walk(start, &mut visited));
        }
    }
    polylines
}

/// Ramer–Douglas–Peucker simplification: keeps the fewest points such that no removed point
/// is farther than `tolerance_mm` from the simplified polyline. Endpoints are kept.
pub fn simplify_polyline(points: &[[f64; 2]], tolerance_mm: f64) -> Vec<[f64; 2]> {
    if points.len() <= 2 {
        return points.to_vec();
    }
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut stack = vec![(0usize, points.len() - 1)];
    while let Some((first, last)) = stack.pop() {
        if last <= first + 1 {
            continue;
        }
        let (mut worst, mut worst_distance) = (first, -1.0);
        for (i, p) in points.iter().enumerate().take(last).skip(first + 1) {
            let d = point_segment_distance(*p, points[first], points[last]);
            if d > worst_distance {
                worst_distance = d;
                worst = i;
            }
        }
        if worst_distance > tolerance_mm {
            keep[worst] = true;
            stack.push((first, worst));
            stack.push((worst, last));
        }
    }
    points
        .iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

/// Distance from `p` to the segment `a`–`b`.
pub(crate) fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// `points` with `start_mm` of arc length cut from its start and `end_mm` from its end
/// (empty when nothing is left).
pub(crate) fn trim_polyline(points: &[[f64; 2]], start_mm: f64, end_mm: f64) -> Vec<[f64; 2]> {
    let length = polyline_length(points);
    if start_mm + end_mm >= length {
        return Vec::new();
    }
    let (from, to) = (start_mm, length - end_mm);
    let mut out = Vec::with_capacity(points.len());
    let mut arc = 0.0;
    for w in points.windows(2) {
        let l = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        let at = |s: f64| {
            let t = if l > 0.0 { (s - arc) / l } else { 0.0 };
            [
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ]
        };
        if out.is_empty() && arc + l >= from {
            out.push(at(from));
        }
        if !out.is_empty() {
            if arc + l >= to {
                out.push(at(to));
                break;
            }
            out.push(w[1]);
        }
        arc += l;
    }
    out
}

/// Length of a polyline in mm.
pub fn polyline_length(points: &[[f64; 2]]) -> f64 {
    points
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// True when edge `e` of `mesh` is a boundary edge; kept here for the chaining tests.
#[cfg(test)]
fn is_boundary(mesh: &PlateMesh, e: usize) -> bool {
    mesh.is_boundary_edge(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::one_form;
    use std::f64::consts::PI;

    fn square_grid(n: usize, h: f64) -> PlateMesh {
        let plate = crate::synthetic::grid(n, n, h, h);
        PlateMesh::new(plate.vertices, plate.faces).unwrap()
    }

    #[test]
    fn plane_wave_gives_straight_evenly_spaced_lines() {
        // Horizontal stripes 0.4 mm apart on a 6 mm square with 1.5 mm triangles: several
        // stripes per triangle, chained across faces into full-width lines.
        let mesh = square_grid(4, 1.5);
        let spacing = 0.4;
        let theta = 0.0;
        let form = one_form(&mesh, &vec![theta; mesh.positions.len()], spacing);
        let offset = 0.013;
        let psi: Vec<f64> = mesh
            .positions
            .iter()
            .flat_map(|p| {
                let phase = 2.0 * PI * (p[1] - offset) / spacing;
                [phase.cos(), phase.sin()]
            })
            .collect();
        let out = extract_isolines(&mesh, &form, &psi);
        assert_eq!(out.zero_faces + out.field_singular_faces, 0);
        // Levels at y = 0.013 + 0.4 m inside (0, 6): 15 lines.
        assert_eq!(out.polylines.len(), 15);
        let mut ys: Vec<f64> = out
            .polylines
            .iter()
            .map(|l| {
                let line = simplify_polyline(l, 0.01);
                assert_eq!(line.len(), 2, "straight line collapses to its ends");
                assert!((polyline_length(&line) - 6.0).abs() < 1e-9);
                assert!((line[0][1] - line[1][1]).abs() < 1e-9);
                line[0][1]
            })
            .collect();
        ys.sort_by(f64::total_cmp);
        for (m, y) in ys.iter().enumerate() {
            assert!((y - (offset + spacing * m as f64)).abs() < 1e-9, "{m}: {y}");
        }
        assert!((0..mesh.edges.len()).any(|e| is_boundary(&mesh, e)));
    }

    #[test]
    fn wave_with_a_vortex_ends_one_stripe_in_the_singular_face() {
        // ψ = (x + iy)·e^{iνy}: one extra turn around the origin, so one stripe more on one
        // side than the other and exactly one zero face.
        let mut mesh = square_grid(8, 1.0);
        for p in &mut mesh.positions {
            p[0] -= 3.9;
            p[1] -= 4.05;
        }
        let spacing = 0.5;
        let form = one_form(&mesh, &vec![0.0; mesh.positions.len()], spacing);
        let psi: Vec<f64> = mesh
            .positions
            .iter()
            .flat_map(|p| {
                let phase = 2.0 * PI * p[1] / spacing + p[1].atan2(p[0]);
                let r = p[0].hypot(p[1]);
                [r * phase.cos(), r * phase.sin()]
            })
            .collect();
        let out = extract_isolines(&mesh, &form, &psi);
        assert_eq!(out.zero_faces, 1);
        assert_eq!(out.field_singular_faces, 0);
        // Exactly one curve ends inside the plate (at a face centroid), and is flagged.
        let flagged: usize = out
            .ends_inside
            .iter()
            .map(|e| usize::from(e[0]) + usize::from(e[1]))
            .sum();
        assert_eq!(flagged, 1);
        let inside = |p: [f64; 2]| p[0] > -3.85 && p[0] < 4.05 && p[1] > -4.0 && p[1] < 3.9;
        let interior_ends: usize = out
            .polylines
            .iter()
            .map(|l| usize::from(inside(l[0])) + usize::from(inside(l[l.len() - 1])))
            .sum();
        assert_eq!(interior_ends, 1);
    }

    #[test]
    fn trimming_cuts_arc_length_from_either_end() {
        let line = [[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]];
        let t = trim_polyline(&line, 0.25, 0.5);
        assert_eq!(t, vec![[0.25, 0.0], [1.0, 0.0], [1.0, 1.5]]);
        assert!((polyline_length(&t) - 2.25).abs() < 1e-12);
        assert_eq!(trim_polyline(&line, 0.0, 0.0), line.to_vec());
        let t = trim_polyline(&line, 1.5, 0.0);
        assert_eq!(t, vec![[1.0, 0.5], [1.0, 2.0]]);
        assert!(trim_polyline(&line, 2.0, 1.0).is_empty());
    }

    #[test]
    fn rdp_drops_only_points_within_tolerance() {
        let line = [
            [0.0, 0.0],
            [1.0, 0.005],
            [2.0, -0.004],
            [3.0, 0.5],
            [4.0, 0.0],
        ];
        let s = simplify_polyline(&line, 0.01);
        assert_eq!(s, vec![[0.0, 0.0], [2.0, -0.004], [3.0, 0.5], [4.0, 0.0]]);
        for p in &line {
            let d = s
                .windows(2)
                .map(|w| point_segment_distance(*p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(d <= 0.01);
        }
    }
}
