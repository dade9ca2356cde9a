//! Printed directions: the direction the printed curves of `paths.json` actually take in
//! every plate face and layer, measured by clipping every segment to the faces it crosses.
//!
//! Directions are line directions (α ≡ α + π), so a face averages doubled angles e^{2iα}
//! weighted by the length printed inside it, never raw angles.

use super::field::wrap_line_angle;
use crate::formats::{PathLayer, PathsFile};
use rayon::prelude::*;

/// Why [`printed_angles`] cannot measure: a bad plate mesh or a layer it cannot measure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrintedError {
    /// The plate has no faces.
    #[error("printed angles: the plate has no faces")]
    NoFaces,
    /// A face uses a vertex the plate does not have.
    #[error(
        "printed angles: face {face} uses vertex {vertex}, out of range ({vertex_count} vertices)"
    )]
    VertexOutOfRange {
        /// The face (0-based).
        face: usize,
        /// The vertex it names.
        vertex: usize,
        /// Vertices of the plate.
        vertex_count: usize,
    },
    /// Plate vertex `.0` (0-based) has a NaN or infinite coordinate.
    #[error("printed angles: vertex {0} is not finite")]
    NonFiniteVertex(usize),
    /// A path of layer `.0` (1-based) has a NaN or infinite coordinate.
    #[error("printed angles: layer {0} has a non-finite point")]
    NonFinitePoint(u32),
    /// No segment of layer `layer` crosses the plate with a measurable direction.
    #[error(
        "printed angles: layer {layer} (z {z_mm} mm) has no printed segment inside the plate \
         (or none with a measurable direction)"
    )]
    NothingInside {
        /// The layer (1-based).
        layer: u32,
        /// Its height.
        z_mm: f64,
    },
}

/// Printed direction of every face and layer.
#[derive(Debug, Clone, PartialEq)]
pub struct PrintedAngles {
    /// `angles[f][k]`: direction (radians, a line direction in (−π/2, π/2]) of layer k's
    /// (0-based, bottom first) printed segments inside plate face f: the length-weighted mean
    /// of doubled angles (arg of Σ ℓ·e^{2iα}, halved).
    pub angles: Vec<Vec<f64>>,
    /// Per layer, the number of faces no segment of that layer crossed (or whose doubled-angle
    /// sum vanished), which took the direction of the nearest measured face (centroid
    /// distance) of that layer.
    pub filled: Vec<usize>,
}

/// Measures `paths` over the plate mesh (`vertices` in mm, counter-clockwise `faces`;
/// clockwise ones are measured the same).
/// Errors: a layer with no segment at all inside the plate, no faces, an index out of range
/// (and a non-finite coordinate).
pub fn printed_angles(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    paths: &PathsFile,
) -> Result<PrintedAngles, PrintedError> {
    let plate = Plate::new(vertices, faces)?;
    let grid = Grid::build(&plate);
    let centroids: Vec<[f64; 2]> = faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| vertices[i]);
            [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0]
        })
        .collect();
    // Layers are independent; inside a layer the order is fixed, so results are deterministic.
    let layers = paths
        .layers
        .par_iter()
        .map(|layer| measure_layer(&plate, &grid, &centroids, layer))
        .collect::<Result<Vec<_>, PrintedError>>()?;
    let mut angles = vec![Vec::with_capacity(layers.len()); faces.len()];
    let mut filled = Vec::with_capacity(layers.len());
    for (layer_angles, layer_filled) in layers {
        for (per_face, a) in angles.iter_mut().zip(layer_angles) {
            per_face.push(a);
        }
        filled.push(layer_filled);
    }
    Ok(PrintedAngles { angles, filled })
}

/// One edge of one face, in the orientation shared by both faces of the edge.
#[derive(Debug, Clone, Copy)]
struct FaceEdge {
    /// Lower-index endpoint, then the higher one: both faces of an edge evaluate the same side
    /// function, so they split a crossing segment at the bitwise same parameter.
    u: usize,
    v: usize,
    /// +1 when the face's interior lies left of u→v (a counter-clockwise face running u→v),
    /// −1 when it lies right.
    sign: f64,
    /// No other face shares this edge.
    boundary: bool,
    /// Side-function value (mm², the collinear distance tolerance × edge length) under which
    /// a segment end counts as on the edge's line.
    tol: f64,
}

/// The plate mesh with what exact, consistent clipping needs.
struct Plate<'a> {
    vertices: &'a [[f64; 2]],
    faces: &'a [[usize; 3]],
    edges: Vec<[FaceEdge; 3]>,
    /// Distance (mm) under which a segment counts as lying along an edge.
    collinear_tol: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    mean_edge: f64,
}

impl<'a> Plate<'a> {
    /// Checks the mesh and finds each edge's neighbour. Errors: no faces, an index out of
    /// range, a non-finite vertex.
    fn new(vertices: &'a [[f64; 2]], faces: &'a [[usize; 3]]) -> Result<Self, PrintedError> {
        if faces.is_empty() {
            return Err(PrintedError::NoFaces);
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut keys = Vec::with_capacity(3 * faces.len());
        let mut edge_sum = 0.0;
        for (f, face) in faces.iter().enumerate() {
            for (c, &i) in face.iter().enumerate() {
                let p = vertices.get(i).ok_or(PrintedError::VertexOutOfRange {
                    face: f,
                    vertex: i,
                    vertex_count: vertices.len(),
                })?;
                if !p[0].is_finite() || !p[1].is_finite() {
                    return Err(PrintedError::NonFiniteVertex(i));
                }
                lo = [lo[0].min(p[0]), lo[1].min(p[1])];
                hi = [hi[0].max(p[0]), hi[1].max(p[1])];
                let j = face[(c + 1) % 3];
                keys.push((i.min(j), i.max(j)));
                if let Some(q) = vertices.get(j) {
                    edge_sum += (q[0] - p[0]).hypot(q[1] - p[1]);
                }
            }
        }
        keys.sort_unstable();
        let collinear_tol = 1e-10 * (hi[0] - lo[0]).hypot(hi[1] - lo[1]).max(1e-300);
        let shared = |key: &(usize, usize)| {
            let first = keys.partition_point(|k| k < key);
            keys.get(first + 1) == Some(key)
        };
        let edges = faces
            .iter()
            .map(|face| {
                // A clockwise face is treated as run backwards, so its interior is still left.
                let [a, b, c] = face.map(|i| vertices[i]);
                let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
                let turn = if area2 < 0.0 { -1.0 } else { 1.0 };
                [0, 1, 2].map(|c| {
                    let (i, j) = (face[c], face[(c + 1) % 3]);
                    let key = (i.min(j), i.max(j));
                    FaceEdge {
                        u: key.0,
                        v: key.1,
                        sign: turn * if i < j { 1.0 } else { -1.0 },
                        boundary: !shared(&key),
                        tol: collinear_tol * distance2(vertices[key.0], vertices[key.1]).sqrt(),
                    }
                })
            })
            .collect();
        Ok(Plate {
            vertices,
            faces,
            edges,
            collinear_tol,
            lo,
            hi,
            mean_edge: edge_sum / (3 * faces.len()) as f64,
        })
    }

    /// Parameter interval [t0, t1] ⊂ [0, 1] of segment p0→p1 inside face `f` (closed), None
    /// when empty. A segment lying along an interior edge belongs only to the face on its
    /// left, along a boundary edge to its only face, so shared edges count once.
    fn clip(&self, f: usize, p0: [f64; 2], p1: [f64; 2]) -> Option<(f64, f64)> {
        let d = [p1[0] - p0[0], p1[1] - p0[1]];
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for e in &self.edges[f] {
            let (a, b) = (self.vertices[e.u], self.vertices[e.v]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let s0 = e.sign * (ex * (p0[1] - a[1]) - ey * (p0[0] - a[0]));
            let s1 = e.sign * (ex * (p1[1] - a[1]) - ey * (p1[0] - a[0]));
            if s0.abs() <= e.tol && s1.abs() <= e.tol {
                let along = e.sign * (ex * d[0] + ey * d[1]);
                let owner = along > 0.0 || (along == 0.0 && e.sign > 0.0);
                if !(e.boundary || owner) {
                    return None;
                }
                continue;
            }
            match (s0 >= 0.0, s1 >= 0.0) {
                (true, true) => {}
                (false, false) => return None,
                (false, true) => lo = lo.max(s0 / (s0 - s1)),
                (true, false) => hi = hi.min(s0 / (s0 - s1)),
            }
            if lo > hi {
                return None;
            }
        }
        Some((lo, hi))
    }
}

/// Uniform grid over the plate's bounding box; each cell lists the faces whose bounding box
/// overlaps it.
struct Grid {
    origin: [f64; 2],
    cell: f64,
    n: [usize; 2],
    /// Faces of cell c: `items[start[c]..start[c + 1]]` (cells row by row).
    start: Vec<usize>,
    items: Vec<u32>,
    /// Per face: bounding box [x_lo, y_lo, x_hi, y_hi], widened by the collinear tolerance
    /// so that rejecting by box never drops what `Plate::clip` would keep.
    boxes: Vec<[f64; 4]>,
}

impl Grid {
    /// Cell size about the mean edge length, capped at a few cells per face.
    fn build(plate: &Plate) -> Grid {
        let extent = [plate.hi[0] - plate.lo[0], plate.hi[1] - plate.lo[1]];
        let mut cell = plate.mean_edge;
        if !(cell > 0.0 && cell.is_finite()) {
            cell = extent[0].max(extent[1]).max(1e-9);
        }
        let cap = (4 * plate.faces.len() + 64) as f64;
        let cells = |c: f64| (extent[0] / c + 1.0) * (extent[1] / c + 1.0);
        if cells(cell) > cap {
            cell *= (cells(cell) / cap).sqrt();
        }
        // A cell of margin keeps rounding at the box's edges inside the grid.
        let origin = [plate.lo[0] - cell, plate.lo[1] - cell];
        let n = [0, 1].map(|a| (extent[a] / cell).ceil() as usize + 2);
        let mut grid = Grid {
            origin,
            cell,
            n,
            start: vec![0; n[0] * n[1] + 1],
            items: Vec::new(),
            boxes: Vec::with_capacity(plate.faces.len()),
        };
        let widen = 2.0 * plate.collinear_tol;
        for face in plate.faces {
            let p = face.map(|i| plate.vertices[i]);
            let lo = [0, 1].map(|a| p[0][a].min(p[1][a]).min(p[2][a]) - widen);
            let hi = [0, 1].map(|a| p[0][a].max(p[1][a]).max(p[2][a]) + widen);
            grid.boxes.push([lo[0], lo[1], hi[0], hi[1]]);
        }
        let boxes: Vec<_> = grid
            .boxes
            .iter()
            .map(|b| grid.cell_range([b[0], b[1]], [b[2], b[3]]))
            .collect();
        for &(lo, hi) in &boxes {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    grid.start[y * n[0] + x + 1] += 1;
                }
            }
        }
        for c in 1..grid.start.len() {
            grid.start[c] += grid.start[c - 1];
        }
        let mut next = grid.start.clone();
        grid.items = vec![0; grid.start[n[0] * n[1]]];
        for (f, &(lo, hi)) in boxes.iter().enumerate() {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let c = y * n[0] + x;
                    grid.items[next[c]] = f as u32;
                    next[c] += 1;
                }
            }
        }
        grid
    }

    /// Inclusive cell index ranges covering the box [lo, hi], clamped to the grid.
    fn cell_range(&self, lo: [f64; 2], hi: [f64; 2]) -> ([usize; 2], [usize; 2]) {
        // Monotone in the coordinate, so overlapping boxes always share a cell.
        let index = |x: f64, a: usize| {
            let i = ((x - self.origin[a]) / self.cell).floor().max(0.0) as usize;
            i.min(self.n[a] - 1)
        };
        (
            [index(lo[0], 0), index(lo[1], 1)],
            [index(hi[0], 0), index(hi[1], 1)],
        )
    }

    /// Calls `visit(face, t0, t1)` once for every face that segment p0→p1 crosses over a
    /// parameter interval of positive length. Walks the segment in pieces of at most one cell.
    fn for_each_face(
        &self,
        plate: &Plate,
        p0: [f64; 2],
        p1: [f64; 2],
        scratch: &mut Scratch,
        mut visit: impl FnMut(usize, f64, f64),
    ) {
        let box_hi = [0, 1].map(|a| self.origin[a] + self.n[a] as f64 * self.cell);
        let Some((ta, tb)) = clip_to_box(p0, p1, self.origin, box_hi) else {
            return;
        };
        let stamp = scratch.next_stamp();
        let d = [p1[0] - p0[0], p1[1] - p0[1]];
        let seg = [
            p0[0].min(p1[0]),
            p0[1].min(p1[1]),
            p0[0].max(p1[0]),
            p0[1].max(p1[1]),
        ];
        let length = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let pieces = ((tb - ta) * length / self.cell).ceil().clamp(1.0, 1e9) as usize;
        // Pieces' ends are recomputed per piece: a tiny overlap keeps them from leaving gaps.
        let eps = 1e-9 * self.cell;
        for k in 0..pieces {
            let s0 = ta + (tb - ta) * k as f64 / pieces as f64;
            let s1 = ta + (tb - ta) * (k + 1) as f64 / pieces as f64;
            let (q0, q1) = (
                [0, 1].map(|a| p0[a] + s0 * d[a]),
                [0, 1].map(|a| p0[a] + s1 * d[a]),
            );
            let lo = [0, 1].map(|a| q0[a].min(q1[a]) - eps);
            let hi = [0, 1].map(|a| q0[a].max(q1[a]) + eps);
            let (clo, chi) = self.cell_range(lo, hi);
            for y in clo[1]..=chi[1] {
                for x in clo[0]..=chi[0] {
                    let c = y * self.n[0] + x;
                    if std::mem::replace(&mut scratch.cell[c], stamp) == stamp {
                        continue;
                    }
                    for &f in &self.items[self.start[c]..self.start[c + 1]] {
                        let f = f as usize;
                        if std::mem::replace(&mut scratch.face[f], stamp) == stamp {
                            continue;
                        }
                        // Most candidates miss the segment's box: skip them before clipping.
                        let b = &self.boxes[f];
                        if b[0] > seg[2] || b[2] < seg[0] || b[1] > seg[3] || b[3] < seg[1] {
                            continue;
                        }
                        // Slivers below rounding (a segment grazing a vertex) measure nothing.
                        match plate.clip(f, p0, p1) {
                            Some((t0, t1)) if t1 - t0 > 1e-12 => visit(f, t0, t1),
                            _ => {}
                        }
                    }
                }
            }
        }
    }
}

/// Per-segment visit marks of cells and faces, so each is examined once per segment.
struct Scratch {
    cell: Vec<u32>,
    face: Vec<u32>,
    stamp: u32,
}

impl Scratch {
    fn new(grid: &Grid, faces: usize) -> Self {
        Scratch {
            cell: vec![0; grid.n[0] * grid.n[1]],
            face: vec![0; faces],
            stamp: 0,
        }
    }

    fn next_stamp(&mut self) -> u32 {
        if self.stamp == u32::MAX {
            self.cell.fill(0);
            self.face.fill(0);
            self.stamp = 0;
        }
        self.stamp += 1;
        self.stamp
    }
}

/// Parameter interval of segment p0→p1 inside the box [lo, hi] (Liang–Barsky), None if none.
fn clip_to_box(p0: [f64; 2], p1: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for a in 0..2 {
        let d = p1[a] - p0[a];
        if d == 0.0 {
            if p0[a] < lo[a] || p0[a] > hi[a] {
                return None;
            }
            continue;
        }
        let (mut ta, mut tb) = ((lo[a] - p0[a]) / d, (hi[a] - p0[a]) / d);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    (t0 <= t1).then_some((t0, t1))
}

/// One layer's direction per face and the number of faces filled from a neighbour.
/// Errors: a non-finite point, no measurable segment inside the plate.
fn measure_layer(
    plate: &Plate,
    grid: &Grid,
    centroids: &[[f64; 2]],
    layer: &PathLayer,
) -> Result<(Vec<f64>, usize), PrintedError> {
    let faces = plate.faces.len();
    // Σ ℓ·cos 2α, Σ ℓ·sin 2α and Σ ℓ per face.
    let mut sums = vec![[0.0f64; 3]; faces];
    let mut scratch = Scratch::new(grid, faces);
    for path in &layer.paths {
        if path.iter().flatten().any(|x| !x.is_finite()) {
            return Err(PrintedError::NonFinitePoint(layer.index));
        }
        for pair in path.windows(2) {
            let (p0, p1) = (pair[0], pair[1]);
            let (dx, dy) = (p1[0] - p0[0], p1[1] - p0[1]);
            let length = (dx * dx + dy * dy).sqrt();
            if length == 0.0 {
                continue;
            }
            // ℓ·e^{2iα} with ℓ = (t1 − t0)·length: (dx + i·dy)²/length² needs no trigonometry.
            let (c, s) = ((dx * dx - dy * dy) / length, 2.0 * dx * dy / length);
            grid.for_each_face(plate, p0, p1, &mut scratch, |f, t0, t1| {
                let w = t1 - t0;
                sums[f][0] += w * c;
                sums[f][1] += w * s;
                sums[f][2] += w * length;
            });
        }
    }
    // atan2 rounds to exactly −π for a line just off vertical; the wrap reports it as +π/2.
    let measured: Vec<Option<f64>> = sums
        .iter()
        .map(|&[c, s, l]| {
            (l > 0.0 && c * c + s * s > 1e-24 * l * l).then(|| wrap_line_angle(0.5 * s.atan2(c)))
        })
        .collect();
    let points: Vec<([f64; 2], usize)> = (0..faces)
        .filter(|&f| measured[f].is_some())
        .map(|f| (centroids[f], f))
        .collect();
    if points.is_empty() {
        return Err(PrintedError::NothingInside {
            layer: layer.index,
            z_mm: layer.z,
        });
    }
    let filled = faces - points.len();
    // Fully covered layers (the usual case) need no tree.
    let tree = NearestPoints::new(if filled > 0 { points } else { Vec::new() });
    let angles = (0..faces)
        .map(|f| match measured[f] {
            Some(a) => a,
            // Some face is unmeasured, so the tree holds every measured face (at least one).
            None => tree
                .nearest(centroids[f])
                .and_then(|g| measured[g])
                .unwrap_or(0.0),
        })
        .collect();
    Ok((angles, filled))
}

/// Exact nearest-point queries over a fixed set of points: a k-d tree stored in place (each
/// slice's median is its node, the two halves its subtrees).
struct NearestPoints {
    items: Vec<([f64; 2], usize)>,
}

impl NearestPoints {
    fn new(mut items: Vec<([f64; 2], usize)>) -> Self {
        build_kd(&mut items, 0);
        NearestPoints { items }
    }

    /// Id of the point nearest `q` by Euclidean distance (ties: the lowest id); None if empty.
    fn nearest(&self, q: [f64; 2]) -> Option<usize> {
        let mut best = (f64::INFINITY, usize::MAX);
        search_kd(&self.items, 0, q, &mut best);
        (best.1 != usize::MAX).then_some(best.1)
    }
}

fn build_kd(items: &mut [([f64; 2], usize)], axis: usize) {
    if items.len() <= 1 {
        return;
    }
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]));
    let (left, right) = items.split_at_mut(mid);
    build_kd(left, 1 - axis);
    build_kd(&mut right[1..], 1 - axis);
}

fn distance2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

fn search_kd(items: &[([f64; 2], usize)], axis: usize, q: [f64; 2], best: &mut (f64, usize)) {
    if items.is_empty() {
        return;
    }
    let mid = items.len() / 2;
    let (p, id) = items[mid];
    let d2 = distance2(p, q);
    if d2 < best.0 || (d2 == best.0 && id < best.1) {
        *best = (d2, id);
    }
    let diff = q[axis] - p[axis];
    let (near, far) = if diff < 0.0 {
        (&items[..mid], &items[mid + 1..])
    } else {
        (&items[mid + 1..], &items[..mid])
    };
    search_kd(near, 1 - axis, q, best);
    // Every point beyond the splitting line is at least |diff| away (rounding is monotone,
    // so this bound holds in floating point too); `<=` keeps ties, hence lowest-id ties.
    if diff * diff <= best.0 {
        search_kd(far, 1 - axis, q, best);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    /// Square [0, size]² of n×n cells, each split along its (0,0)–(1,1) diagonal, CCW.
    fn grid_mesh(n: usize, size: f64) -> (Vec<[f64; 2]>, Vec<[usize; 3]>) {
        let h = size / n as f64;
        let mut vertices = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                vertices.push([i as f64 * h, j as f64 * h]);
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
        (vertices, faces)
    }

    /// Deterministic numbers in [0, 1).
    fn rng(mut state: u64) -> impl FnMut() -> f64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Straight lines at angle `alpha`, `spacing` apart, clipped to the box [lo, hi].
    fn parallel_lines(alpha: f64, spacing: f64, lo: [f64; 2], hi: [f64; 2]) -> Vec<Vec<[f64; 2]>> {
        let (d, n) = ([alpha.cos(), alpha.sin()], [-alpha.sin(), alpha.cos()]);
        let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let r = (hi[0] - lo[0]).hypot(hi[1] - lo[1]);
        let count = (r / spacing).ceil() as i64;
        let mut out = Vec::new();
        for j in -count..=count {
            let o = j as f64 * spacing;
            let a = [0, 1].map(|k| c[k] + o * n[k] - r * d[k]);
            let b = [0, 1].map(|k| c[k] + o * n[k] + r * d[k]);
            if let Some((t0, t1)) = clip_to_box(a, b, lo, hi) {
                let p = |t: f64| [0, 1].map(|k| a[k] + t * (b[k] - a[k]));
                if (t1 - t0) * 2.0 * r > 1e-6 {
                    out.push(vec![p(t0), p(t1)]);
                }
            }
        }
        out
    }

    fn layers(paths: Vec<Vec<Vec<[f64; 2]>>>) -> PathsFile {
        PathsFile {
            layers: paths
                .into_iter()
                .enumerate()
                .map(|(k, paths)| PathLayer {
                    index: k as u32 + 1,
                    z: 0.1 * (k + 1) as f64,
                    paths,
                })
                .collect(),
        }
    }

    #[test]
    fn uniform_lines_give_their_angle_in_every_face_and_layer() {
        let (v, f) = grid_mesh(10, 10.0);
        // Lines at 0, ±π/4 and π/2 run along edges; π/2 ± ε and 2.5 exercise the wrap.
        let alphas = [
            0.0,
            0.3,
            FRAC_PI_4,
            -FRAC_PI_4,
            1.0,
            -1.2,
            FRAC_PI_2,
            FRAC_PI_2 - 1e-7,
            -FRAC_PI_2 + 1e-7,
            2.5,
        ];
        let paths = layers(
            alphas
                .iter()
                .map(|&a| parallel_lines(a, 0.4, [0.0, 0.0], [10.0, 10.0]))
                .collect(),
        );
        let r = printed_angles(&v, &f, &paths).unwrap();
        // Every triangle is wider (0.707 mm) than the spacing, so every face is crossed.
        assert_eq!(r.filled, vec![0; alphas.len()]);
        // Clockwise faces are measured the same.
        let cw: Vec<[usize; 3]> = f.iter().map(|&[a, b, c]| [a, c, b]).collect();
        assert_eq!(printed_angles(&v, &cw, &paths).unwrap(), r);
        assert_eq!(r.angles.len(), f.len());
        for (face, per_layer) in r.angles.iter().enumerate() {
            assert_eq!(per_layer.len(), alphas.len());
            for (k, (&got, &alpha)) in per_layer.iter().zip(&alphas).enumerate() {
                assert!(
                    got > -FRAC_PI_2 && got <= FRAC_PI_2,
                    "face {face} layer {k}: {got}"
                );
                let d = wrap_line_angle(got - alpha);
                assert!(d.abs() < 1e-9, "face {face} layer {k}: {got} vs {alpha}");
            }
        }
    }

    #[test]
    fn directions_are_weighted_by_the_length_inside_the_face() {
        let v = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]];
        let f = [[0, 1, 2]];
        let c60 = [60f64.to_radians().cos(), 60f64.to_radians().sin()];
        let paths = layers(vec![vec![
            // Length 2 at 0.
            vec![[0.5, 0.5], [2.5, 0.5]],
            // Length √2 at 45°.
            vec![[0.5, 1.0], [1.5, 2.0]],
            // At 60°, leaving through x + y = 4 after 3 / (cos 60° + sin 60°).
            vec![[0.5, 0.5], [0.5 + 10.0 * c60[0], 0.5 + 10.0 * c60[1]]],
        ]]);
        let l60 = 3.0 / (c60[0] + c60[1]);
        let (c, s) = (
            2.0 + 2f64.sqrt() * FRAC_PI_2.cos() + l60 * (120f64.to_radians()).cos(),
            2f64.sqrt() * FRAC_PI_2.sin() + l60 * (120f64.to_radians()).sin(),
        );
        let expected = 0.5 * s.atan2(c);
        let r = printed_angles(&v, &f, &paths).unwrap();
        assert_eq!(r.filled, vec![0]);
        assert!(
            (r.angles[0][0] - expected).abs() < 1e-12,
            "{} vs {expected}",
            r.angles[0][0]
        );
        // Unweighted, the three directions would average differently.
        let unweighted =
            0.5 * (120f64.to_radians().sin() + 1.0).atan2(1.0 + 120f64.to_radians().cos());
        assert!((unweighted - expected).abs() > 1e-3);
    }

    #[test]
    fn a_direction_rounding_to_minus_half_pi_is_reported_as_half_pi() {
        let v = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]];
        // Leaning left by 2⁻⁵⁵ rad: atan2 of the doubled angle rounds to exactly −π.
        let x = 0.5 - f64::EPSILON / 4.0;
        let paths = layers(vec![vec![vec![[0.5, 0.5], [x, 2.5]]]]);
        let r = printed_angles(&v, &[[0, 1, 2]], &paths).unwrap();
        assert_eq!(r.angles[0][0], FRAC_PI_2);
    }

    type FaceLengths = Vec<(usize, f64)>;

    /// Per-face clipped lengths of p0→p1 through the grid walk and by trying every face.
    fn lengths(
        plate: &Plate,
        grid: &Grid,
        p0: [f64; 2],
        p1: [f64; 2],
    ) -> (FaceLengths, FaceLengths) {
        let length = (p1[0] - p0[0]).hypot(p1[1] - p0[1]);
        let mut walked = Vec::new();
        let mut scratch = Scratch::new(grid, plate.faces.len());
        grid.for_each_face(plate, p0, p1, &mut scratch, |f, t0, t1| {
            walked.push((f, (t1 - t0) * length))
        });
        walked.sort_by_key(|w| w.0);
        let brute = (0..plate.faces.len())
            .filter_map(|f| match plate.clip(f, p0, p1) {
                Some((t0, t1)) if t1 - t0 > 1e-12 => Some((f, (t1 - t0) * length)),
                _ => None,
            })
            .collect();
        (walked, brute)
    }

    #[test]
    fn clipped_lengths_sum_to_the_length_inside_the_plate() {
        let (v, f) = grid_mesh(5, 5.0);
        let plate = Plate::new(&v, &f).unwrap();
        let grid = Grid::build(&plate);
        let r2 = 2f64.sqrt();
        let cases = [
            // Along an interior edge, both directions.
            ([0.3, 2.0], [4.2, 2.0], 3.9),
            ([4.2, 2.0], [0.3, 2.0], 3.9),
            // Along boundary edges, both directions.
            ([0.3, 0.0], [4.2, 0.0], 3.9),
            ([4.2, 0.0], [0.3, 0.0], 3.9),
            ([5.0, 0.5], [5.0, 4.5], 4.0),
            ([5.0, 4.5], [5.0, 0.5], 4.0),
            // Along the diagonals, and through vertices across them.
            ([0.0, 0.0], [5.0, 5.0], 5.0 * r2),
            ([5.0, 5.0], [0.0, 0.0], 5.0 * r2),
            ([0.0, 5.0], [5.0, 0.0], 5.0 * r2),
            // Partly outside: only the inside counts.
            ([-2.0, 2.5], [7.0, 2.5], 5.0),
            ([-1.0, 1.0], [6.0, 4.5], 5.0 * 1.25f64.sqrt()),
            ([6.0, 1.0], [9.0, 4.0], 0.0),
        ];
        for (p0, p1, expected) in cases {
            let (walked, brute) = lengths(&plate, &grid, p0, p1);
            let total: f64 = walked.iter().map(|w| w.1).sum();
            assert!(
                (total - expected).abs() < 1e-9,
                "{p0:?}→{p1:?}: {total} vs {expected}"
            );
            assert_eq!(walked, brute, "{p0:?}→{p1:?}");
            if expected > 0.0 {
                assert!(walked.len() >= 3, "{p0:?}→{p1:?} crosses several faces");
            }
        }
    }

    #[test]
    fn clipped_lengths_sum_on_an_irregular_mesh() {
        let (mut v, f) = grid_mesh(8, 5.0);
        let mut next = rng(7);
        for (i, p) in v.iter_mut().enumerate() {
            let (x, y) = (i % 9, i / 9);
            // Interior vertices move, so the plate stays the square and edges are skewed.
            if x > 0 && x < 8 && y > 0 && y < 8 {
                p[0] += (next() - 0.5) * 0.3;
                p[1] += (next() - 0.5) * 0.3;
            }
        }
        let plate = Plate::new(&v, &f).unwrap();
        let grid = Grid::build(&plate);
        for _ in 0..200 {
            let p0 = [next() * 5.0, next() * 5.0];
            let p1 = [next() * 5.0, next() * 5.0];
            let (walked, brute) = lengths(&plate, &grid, p0, p1);
            let total: f64 = walked.iter().map(|w| w.1).sum();
            let expected = (p1[0] - p0[0]).hypot(p1[1] - p0[1]);
            assert!(
                (total - expected).abs() < 1e-9 * expected.max(1.0),
                "{total} vs {expected}"
            );
            assert_eq!(walked, brute);
        }
        // Along a skewed interior edge, both ways: counted once.
        let (a, b) = (v[f[20][0]], v[f[20][1]]);
        for (p0, p1) in [(a, b), (b, a)] {
            let (walked, _) = lengths(&plate, &grid, p0, p1);
            let total: f64 = walked.iter().map(|w| w.1).sum();
            let expected = (b[0] - a[0]).hypot(b[1] - a[1]);
            assert!((total - expected).abs() < 1e-9, "{total} vs {expected}");
        }
    }

    #[test]
    fn empty_parts_take_the_nearest_measured_face() {
        let (v, f) = grid_mesh(10, 10.0);
        let mut layer = parallel_lines(0.3, 0.4, [0.0, 0.0], [4.0, 5.0]);
        layer.extend(parallel_lines(-0.7, 0.4, [0.0, 5.0], [4.0, 10.0]));
        let r = printed_angles(&v, &f, &layers(vec![layer.clone()])).unwrap();
        // Independent reference: every face against every segment, trigonometric sums.
        let plate = Plate::new(&v, &f).unwrap();
        let mut sums = vec![[0.0f64; 3]; f.len()];
        for pair in layer.iter().flat_map(|p| p.windows(2)) {
            let (p0, p1) = (pair[0], pair[1]);
            let (length, alpha) = (
                (p1[0] - p0[0]).hypot(p1[1] - p0[1]),
                (p1[1] - p0[1]).atan2(p1[0] - p0[0]),
            );
            for (face, sum) in sums.iter_mut().enumerate() {
                if let Some((t0, t1)) = plate.clip(face, p0, p1).filter(|(t0, t1)| t1 - t0 > 1e-12)
                {
                    let l = (t1 - t0) * length;
                    sum[0] += l * (2.0 * alpha).cos();
                    sum[1] += l * (2.0 * alpha).sin();
                    sum[2] += l;
                }
            }
        }
        let centroid = |face: usize| {
            let [a, b, c] = f[face].map(|i| v[i]);
            [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0]
        };
        let measured: Vec<usize> = (0..f.len()).filter(|&i| sums[i][2] > 0.0).collect();
        let mut expected: Vec<f64> = sums.iter().map(|s| 0.5 * s[1].atan2(s[0])).collect();
        for face in 0..f.len() {
            if sums[face][2] == 0.0 {
                let q = centroid(face);
                let near = measured
                    .iter()
                    .copied()
                    .min_by(|&a, &b| {
                        distance2(centroid(a), q)
                            .total_cmp(&distance2(centroid(b), q))
                            .then(a.cmp(&b))
                    })
                    .unwrap();
                expected[face] = expected[near];
            }
        }
        let unmeasured = f.len() - measured.len();
        assert!(unmeasured > 80, "{unmeasured}");
        assert_eq!(r.filled, vec![unmeasured]);
        for (face, (got, want)) in r.angles.iter().zip(&expected).enumerate() {
            assert!((got[0] - want).abs() < 1e-9, "face {face}");
        }
        // Far right: bottom faces copy the bottom lines, top faces the top ones.
        let at = |x: f64, y: f64| {
            (0..f.len())
                .min_by(|&a, &b| {
                    distance2(centroid(a), [x, y]).total_cmp(&distance2(centroid(b), [x, y]))
                })
                .unwrap()
        };
        assert!((r.angles[at(9.7, 0.3)][0] - 0.3).abs() < 1e-9);
        assert!((r.angles[at(9.7, 9.7)][0] + 0.7).abs() < 1e-9);
    }

    #[test]
    fn nearest_points_match_brute_force() {
        let mut next = rng(3);
        // Points on a coarse lattice, so exact distance ties and duplicates occur.
        let points: Vec<([f64; 2], usize)> = (0..500)
            .map(|i| ([(next() * 20.0).floor(), (next() * 20.0).floor()], i))
            .collect();
        let tree = NearestPoints::new(points.clone());
        for _ in 0..2000 {
            let q = [
                (next() * 44.0).floor() / 2.0 - 1.0,
                (next() * 44.0).floor() / 2.0 - 1.0,
            ];
            let brute = points
                .iter()
                .min_by(|a, b| {
                    distance2(a.0, q)
                        .total_cmp(&distance2(b.0, q))
                        .then(a.1.cmp(&b.1))
                })
                .unwrap()
                .1;
            assert_eq!(tree.nearest(q), Some(brute), "{q:?}");
        }
        assert_eq!(NearestPoints::new(Vec::new()).nearest([0.0, 0.0]), None);
    }

    #[test]
    fn invalid_inputs_are_errors() {
        let (v, f) = grid_mesh(4, 4.0);
        let inside = vec![vec![[0.5, 0.5], [3.5, 0.7]]];
        // Second layer entirely outside the plate, third with no segment at all.
        for bad in [
            vec![vec![[10.0, 10.0], [12.0, 11.0]]],
            vec![vec![[1.0, 1.0]]],
            Vec::new(),
        ] {
            let e = printed_angles(&v, &f, &layers(vec![inside.clone(), bad]))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("layer 2") && e.contains("no printed segment"),
                "{e}"
            );
        }
        assert!(printed_angles(&v, &f, &layers(vec![inside.clone()])).is_ok());
        let e = printed_angles(&v, &[], &layers(vec![inside.clone()]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no faces"), "{e}");
        let e = printed_angles(&v, &[[0, 1, 99]], &layers(vec![inside]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("99") && e.contains("out of range"), "{e}");
    }

    /// Gently waving lines at angle `alpha`, sampled every `step` mm, cut to the square
    /// [0, size]² keeping one point beyond each end so the border is covered too.
    fn waving_lines(alpha: f64, spacing: f64, step: f64, size: f64) -> Vec<Vec<[f64; 2]>> {
        let (d, n) = ([alpha.cos(), alpha.sin()], [-alpha.sin(), alpha.cos()]);
        let r = size * 0.75;
        let inside = |p: [f64; 2]| p.iter().all(|&x| (0.0..=size).contains(&x));
        let mut out = Vec::new();
        for j in -((r / spacing) as i64)..=(r / spacing) as i64 {
            let points: Vec<[f64; 2]> = (0..=(2.0 * r / step) as usize)
                .map(|i| {
                    let u = -r + i as f64 * step;
                    let o = j as f64 * spacing + 0.3 * (u / 5.0).sin();
                    [0, 1].map(|k| size / 2.0 + u * d[k] + o * n[k])
                })
                .collect();
            let mut run = Vec::new();
            for i in 0..points.len() {
                let near = (i.saturating_sub(1)..=(i + 1).min(points.len() - 1))
                    .any(|m| inside(points[m]));
                if near {
                    run.push(points[i]);
                } else if run.len() >= 2 {
                    out.push(std::mem::take(&mut run));
                } else {
                    run.clear();
                }
            }
            if run.len() >= 2 {
                out.push(run);
            }
        }
        out
    }

    #[test]
    fn large_plate_is_fast_and_follows_the_lines() {
        let (v, f) = grid_mesh(158, 100.0);
        let alphas: Vec<f64> = (0..10).map(|k| -1.4 + 0.3 * k as f64).collect();
        let paths = layers(
            alphas
                .iter()
                .map(|&a| waving_lines(a, 0.4, 0.25, 100.0))
                .collect(),
        );
        let segments: usize = paths
            .layers
            .iter()
            .flat_map(|l| &l.paths)
            .map(|p| p.len() - 1)
            .sum();
        let start = std::time::Instant::now();
        let r = printed_angles(&v, &f, &paths).unwrap();
        eprintln!(
            "printed_angles: {} faces, {} layers, {segments} segments: {:.3} s",
            f.len(),
            alphas.len(),
            start.elapsed().as_secs_f64()
        );
        for (k, &alpha) in alphas.iter().enumerate() {
            assert!(
                r.filled[k] < f.len() / 100,
                "layer {k}: {} filled",
                r.filled[k]
            );
            for (face, per_layer) in r.angles.iter().enumerate() {
                // The waves tilt the lines by at most atan(0.3 / 5) ≈ 0.06 rad.
                let d = wrap_line_angle(per_layer[k] - alpha);
                assert!(d.abs() < 0.065, "face {face} layer {k}: {d}");
            }
        }
    }
}
