//! Synthetic flat plates for tests and benchmarks of the stripes plugin (METHOD.md §6) until
//! real plates from the flattening stage are at hand: a disc, an annulus (a plate with a
//! hole) and a rectangle, meshed with nearly equilateral triangles of a chosen size, all
//! counter-clockwise.

use std::f64::consts::TAU;

/// A plate mesh: positions (mm) and counter-clockwise triangles.
#[derive(Debug, Clone)]
pub struct Plate {
    /// Vertex positions in mm.
    pub vertices: Vec<[f64; 2]>,
    /// Triangles.
    pub faces: Vec<[usize; 3]>,
}

/// A disc of `radius_mm` centred at the origin with edges of about `edge_mm`, meshed by
/// concentric rings of 6k vertices.
pub fn disc(radius_mm: f64, edge_mm: f64) -> Plate {
    let rings = (radius_mm / edge_mm).ceil().max(1.0) as usize;
    let mut vertices = vec![[0.0, 0.0]];
    let mut ring_start = vec![0usize];
    let mut ring_len = vec![1usize];
    for k in 1..=rings {
        let r = radius_mm * k as f64 / rings as f64;
        ring_start.push(vertices.len());
        ring_len.push(6 * k);
        push_ring(&mut vertices, r, 6 * k, 0.0);
    }
    let mut faces = Vec::new();
    for j in 0..6 {
        faces.push([0, 1 + j, 1 + (j + 1) % 6]);
    }
    for k in 2..=rings {
        stitch_rings(
            (ring_start[k - 1], ring_len[k - 1], 0.0),
            (ring_start[k], ring_len[k], 0.0),
            &mut faces,
        );
    }
    Plate { vertices, faces }
}

/// An annulus between `inner_mm` and `outer_mm` centred at the origin with edges of about
/// `edge_mm`.
pub fn annulus(inner_mm: f64, outer_mm: f64, edge_mm: f64) -> Plate {
    let rings = ((outer_mm - inner_mm) / edge_mm).ceil().max(1.0) as usize;
    let mut vertices = Vec::new();
    let mut rings_info = Vec::new();
    for k in 0..=rings {
        let r = inner_mm + (outer_mm - inner_mm) * k as f64 / rings as f64;
        let n = ((TAU * r / edge_mm).round() as usize).max(6);
        // Staggering alternate rings keeps the triangles close to equilateral.
        let offset = 0.5 * (k % 2) as f64;
        rings_info.push((vertices.len(), n, offset));
        push_ring(&mut vertices, r, n, offset);
    }
    let mut faces = Vec::new();
    for k in 1..=rings {
        stitch_rings(rings_info[k - 1], rings_info[k], &mut faces);
    }
    Plate { vertices, faces }
}

/// A `width_mm` × `height_mm` rectangle centred at the origin, meshed by a staggered
/// (equilateral-like) lattice with edges of about `edge_mm`.
pub fn rectangle(width_mm: f64, height_mm: f64, edge_mm: f64) -> Plate {
    let columns = (width_mm / edge_mm).ceil().max(1.0) as usize;
    let rows = (height_mm / (edge_mm * 0.866)).ceil().max(1.0) as usize;
    let dx = width_mm / columns as f64;
    let dy = height_mm / rows as f64;
    let mut vertices = Vec::new();
    let mut row_start = Vec::new();
    for j in 0..=rows {
        row_start.push(vertices.len());
        let y = -0.5 * height_mm + j as f64 * dy;
        // Odd rows are shifted by half a cell, with an extra vertex at each end.
        if j % 2 == 0 {
            for i in 0..=columns {
                vertices.push([-0.5 * width_mm + i as f64 * dx, y]);
            }
        } else {
            vertices.push([-0.5 * width_mm, y]);
            for i in 0..columns {
                vertices.push([-0.5 * width_mm + (i as f64 + 0.5) * dx, y]);
            }
            vertices.push([0.5 * width_mm, y]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..rows {
        let (lower, upper) = (row_start[j], row_start[j + 1]);
        let lower_len = row_start[j + 1] - lower;
        let upper_len = if j + 2 <= rows {
            row_start[j + 2] - upper
        } else {
            vertices.len() - upper
        };
        stitch_rows(
            (lower, lower_len),
            (upper, upper_len),
            &vertices,
            &mut faces,
        );
    }
    Plate { vertices, faces }
}

/// A `columns` × `rows` grid of `cell_x_mm` × `cell_y_mm` cells from the origin, each cell
/// split along its rising diagonal (right triangles: a deliberately plain mesh for tests).
pub fn grid(columns: usize, rows: usize, cell_x_mm: f64, cell_y_mm: f64) -> Plate {
    let mut vertices = Vec::with_capacity((columns + 1) * (rows + 1));
    for j in 0..=rows {
        for i in 0..=columns {
            vertices.push([i as f64 * cell_x_mm, j as f64 * cell_y_mm]);
        }
    }
    let id = |i: usize, j: usize| j * (columns + 1) + i;
    let mut faces = Vec::with_capacity(2 * columns * rows);
    for j in 0..rows {
        for i in 0..columns {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Plate { vertices, faces }
}

fn push_ring(vertices: &mut Vec<[f64; 2]>, r: f64, n: usize, phase_cells: f64) {
    for j in 0..n {
        let a = TAU * (j as f64 + phase_cells) / n as f64;
        vertices.push([r * a.cos(), r * a.sin()]);
    }
}

/// Triangulates the band between two closed rings given as (first vertex, count, angular
/// offset in cells), advancing along whichever ring's next vertex comes first in angle.
fn stitch_rings(
    inner: (usize, usize, f64),
    outer: (usize, usize, f64),
    faces: &mut Vec<[usize; 3]>,
) {
    let (is, il, io) = inner;
    let (os, ol, oo) = outer;
    let (mut i, mut j) = (0usize, 0usize);
    while i < il || j < ol {
        let next_inner = (i as f64 + 1.0 + io) / il as f64;
        let next_outer = (j as f64 + 1.0 + oo) / ol as f64;
        let (a, b) = (is + i % il, os + j % ol);
        if j < ol && (i >= il || next_outer <= next_inner) {
            faces.push([a, b, os + (j + 1) % ol]);
            j += 1;
        } else {
            faces.push([a, b, is + (i + 1) % il]);
            i += 1;
        }
    }
}

/// Triangulates the strip between two rows of increasing x (lower, upper).
fn stitch_rows(
    lower: (usize, usize),
    upper: (usize, usize),
    vertices: &[[f64; 2]],
    faces: &mut Vec<[usize; 3]>,
) {
    let (ls, ll) = lower;
    let (us, ul) = upper;
    let (mut i, mut j) = (0usize, 0usize);
    while i + 1 < ll || j + 1 < ul {
        let advance_upper = if i + 1 >= ll {
            true
        } else if j + 1 >= ul {
            false
        } else {
            vertices[us + j + 1][0] <= vertices[ls + i + 1][0]
        };
        if advance_upper {
            faces.push([ls + i, us + j + 1, us + j]);
            j += 1;
        } else {
            faces.push([ls + i, ls + i + 1, us + j]);
            i += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signed_area(p: &Plate, f: [usize; 3]) -> f64 {
        let [a, b, c] = f.map(|v| p.vertices[v]);
        0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    }

    fn check(p: &Plate, area: f64, tolerance: f64) {
        assert!(p.faces.iter().all(|&f| signed_area(p, f) > 0.0));
        let total: f64 = p.faces.iter().map(|&f| signed_area(p, f)).sum();
        assert!((total - area).abs() < tolerance * area, "{total} vs {area}");
        crate::mesh::PlateMesh::new(p.vertices.clone(), p.faces.clone()).unwrap();
    }

    #[test]
    fn plates_are_ccw_and_cover_their_shape() {
        use std::f64::consts::PI;
        check(&disc(50.0, 2.0), PI * 2500.0, 0.005);
        check(&annulus(10.0, 50.0, 2.0), PI * (2500.0 - 100.0), 0.005);
        check(&rectangle(100.0, 60.0, 2.0), 6000.0, 1e-12);
        check(&grid(5, 3, 2.0, 1.5), 45.0, 1e-12);
    }
}
