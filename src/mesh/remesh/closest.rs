//! Closest points on a fixed set of triangles or segments through a uniform grid of cells:
//! what the remeshing projects its vertices onto and measures its deviation with.

use nalgebra::Vector3;

type Point = Vector3<f64>;

/// Most cells a grid allocates; coarser cells beyond it keep its memory bounded.
const MAX_CELLS: usize = 1 << 21;

/// Triangles (or segments, as triangles with a repeated corner) bucketed by the cells their
/// bounding boxes overlap.
pub(super) struct ClosestGrid {
    primitives: Vec<[Point; 3]>,
    origin: Point,
    cell: f64,
    dims: [usize; 3],
    /// `items[starts[c]..starts[c + 1]]` are the primitives overlapping cell `c`.
    starts: Vec<usize>,
    items: Vec<usize>,
}

impl ClosestGrid {
    /// A grid over `primitives` with cells of about `cell_mm` (enlarged when the box would
    /// need more than [`MAX_CELLS`]). `primitives` must not be empty; `cell_mm > 0`.
    pub(super) fn new(primitives: Vec<[Point; 3]>, cell_mm: f64) -> Self {
        let mut lo = Point::repeat(f64::INFINITY);
        let mut hi = Point::repeat(f64::NEG_INFINITY);
        for p in primitives.iter().flatten() {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let extent = hi - lo;
        let mut cell = cell_mm.max(1e-9 * extent.norm()).max(f64::MIN_POSITIVE);
        let dims_for = |cell: f64| extent.map(|e| (e / cell).floor() as usize + 1);
        while dims_for(cell).iter().product::<usize>() > MAX_CELLS {
            cell *= 1.25;
        }
        let d = dims_for(cell);
        let mut grid = ClosestGrid {
            primitives,
            origin: lo,
            cell,
            dims: [d.x, d.y, d.z],
            starts: Vec::new(),
            items: Vec::new(),
        };
        grid.bucket();
        grid
    }

    /// Fills `starts` and `items` (two passes: count, then place).
    fn bucket(&mut self) {
        let cell_count = self.dims.iter().product::<usize>();
        let mut counts = vec![0usize; cell_count + 1];
        for pass in 0..2 {
            for (i, prim) in self.primitives.iter().enumerate() {
                let (lo, hi) = self.cell_range(prim);
                for z in lo[2]..=hi[2] {
                    for y in lo[1]..=hi[1] {
                        for x in lo[0]..=hi[0] {
                            let c = self.cell_index([x, y, z]);
                            if pass == 0 {
                                counts[c + 1] += 1;
                            } else {
                                self.items[counts[c]] = i;
                                counts[c] += 1;
                            }
                        }
                    }
                }
            }
            if pass == 0 {
                for c in 0..cell_count {
                    counts[c + 1] += counts[c];
                }
                self.starts = counts.clone();
                self.items = vec![0; counts[cell_count]];
            }
        }
    }

    fn cell_of(&self, p: &Point) -> [usize; 3] {
        let mut c = [0; 3];
        for (k, slot) in c.iter_mut().enumerate() {
            let t = ((p[k] - self.origin[k]) / self.cell).floor();
            *slot = (t.max(0.0) as usize).min(self.dims[k] - 1);
        }
        c
    }

    fn cell_range(&self, prim: &[Point; 3]) -> ([usize; 3], [usize; 3]) {
        let lo = prim[0].inf(&prim[1]).inf(&prim[2]);
        let hi = prim[0].sup(&prim[1]).sup(&prim[2]);
        (self.cell_of(&lo), self.cell_of(&hi))
    }

    fn cell_index(&self, [x, y, z]: [usize; 3]) -> usize {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    /// The closest point to `p` on the primitives and its distance (mm).
    pub(super) fn closest(&self, p: &Point) -> (Point, f64) {
        let centre = self.cell_of(p);
        let mut best = (self.primitives[0][0], f64::INFINITY);
        let max_ring = self.dims.iter().copied().max().unwrap_or(1);
        for ring in 0..=max_ring {
            self.search_ring(p, centre, ring, &mut best);
            // Every primitive not yet seen lies beyond the searched block of cells.
            if best.1 <= ring as f64 * self.cell {
                break;
            }
        }
        best
    }

    /// Tests the primitives of the cells at Chebyshev distance exactly `ring` from `centre`.
    fn search_ring(&self, p: &Point, centre: [usize; 3], ring: usize, best: &mut (Point, f64)) {
        let range = |k: usize| {
            let lo = centre[k].saturating_sub(ring);
            let hi = (centre[k] + ring).min(self.dims[k] - 1);
            lo..=hi
        };
        for z in range(2) {
            for y in range(1) {
                for x in range(0) {
                    let on_shell = [x, y, z]
                        .iter()
                        .zip(centre)
                        .any(|(&c, m)| c.abs_diff(m) == ring);
                    if !on_shell {
                        continue;
                    }
                    let c = self.cell_index([x, y, z]);
                    for &i in &self.items[self.starts[c]..self.starts[c + 1]] {
                        let q = closest_on_triangle(p, &self.primitives[i]);
                        let d = (q - p).norm();
                        if d < best.1 {
                            *best = (q, d);
                        }
                    }
                }
            }
        }
    }
}

/// The closest point to `p` on triangle `[a, b, c]` (a segment when two corners coincide),
/// by the Voronoi regions of its corners, edges and face.
pub(super) fn closest_on_triangle(p: &Point, [a, b, c]: &[Point; 3]) -> Point {
    let ab = b - a;
    let ac = c - a;
    let n = ab.cross(&ac);
    if n.norm_squared() <= 1e-24 * (ab.norm_squared() + ac.norm_squared()).powi(2) {
        // Degenerate: the closest of its three edges.
        return [(a, b), (b, c), (c, a)]
            .iter()
            .map(|(s, t)| closest_on_segment(p, s, t))
            .min_by(|q, r| (q - p).norm_squared().total_cmp(&(r - p).norm_squared()))
            .expect("three edges");
    }
    // Barycentric coordinates of p's projection onto the plane.
    let ap = p - a;
    let n2 = n.norm_squared();
    let v = ap.cross(&ac).dot(&n) / n2;
    let w = ab.cross(&ap).dot(&n) / n2;
    if v >= 0.0 && w >= 0.0 && v + w <= 1.0 {
        return a + ab * v + ac * w;
    }
    [(a, b), (b, c), (c, a)]
        .iter()
        .map(|(s, t)| closest_on_segment(p, s, t))
        .min_by(|q, r| (q - p).norm_squared().total_cmp(&(r - p).norm_squared()))
        .expect("three edges")
}

fn closest_on_segment(p: &Point, a: &Point, b: &Point) -> Point {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return *a;
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    a + ab * t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_finds_the_same_point_as_a_search_of_every_triangle() {
        let tri = |x: f64, y: f64| {
            [
                Point::new(x, y, 0.1 * x),
                Point::new(x + 1.0, y, 0.0),
                Point::new(x, y + 1.0, 0.3),
            ]
        };
        let prims: Vec<_> = (0..20)
            .flat_map(|i| (0..7).map(move |j| tri(i as f64 * 1.3, j as f64 * 2.1)))
            .collect();
        let grid = ClosestGrid::new(prims.clone(), 0.7);
        for k in 0..200 {
            let t = k as f64;
            let p = Point::new((t * 0.37) % 30.0 - 2.0, (t * 0.71) % 17.0, (t * 0.13) % 3.0);
            let brute = prims
                .iter()
                .map(|tr| (closest_on_triangle(&p, tr) - p).norm())
                .fold(f64::INFINITY, f64::min);
            assert!((grid.closest(&p).1 - brute).abs() < 1e-12, "{p:?}");
        }
    }
}
