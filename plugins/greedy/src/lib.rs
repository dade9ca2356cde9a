//! The `greedy` ordering plugin (METHOD.md §7, what the reference code uses): from the start
//! point, repeatedly print the unprinted curve with the nearest endpoint, entering it at that
//! endpoint (reversing it if that is its last point).
//!
//! Also owns the tools the `2opt` plugin builds on: [`EndpointGrid`], a uniform grid over
//! curve endpoints with removal, nearest and k-nearest queries, and [`travel_mm`].
//!
//! Endpoint ids: endpoint `2c` is the first point of curve `c`, `2c + 1` its last point.

use shrink_morph_plugin_api::{Options, Ordering, OrderingRequest, PluginError};

shrink_morph_plugin_api::ordering_plugin! {
    name: "greedy",
    version: "0.1.0",
    description: "nearest endpoint first from the start point; no options",
    order: order,
}

/// Orders the curves of a request greedily (the plugin entry point).
pub fn order(request: &OrderingRequest<'_>) -> Result<Ordering, PluginError> {
    Options::parse(request.options, &[])?;
    let endpoints = request_endpoints(request)?;
    Ok(greedy_ordering(&endpoints, request.start))
}

/// First and last point of every curve of `request`, checking that they and the start point
/// are finite (a NaN would make every comparison meaningless).
pub fn request_endpoints(request: &OrderingRequest<'_>) -> Result<Vec<[[f64; 2]; 2]>, PluginError> {
    if request.start.iter().any(|c| !c.is_finite()) {
        return Err(PluginError::InvalidRequest(
            "the start point is not finite".to_string(),
        ));
    }
    let endpoints: Vec<[[f64; 2]; 2]> = (0..request.curve_count())
        .map(|i| request.endpoints(i))
        .collect();
    if let Some(i) = endpoints
        .iter()
        .position(|e| e.iter().flatten().any(|c| !c.is_finite()))
    {
        return Err(PluginError::InvalidRequest(format!(
            "curve {i} has a non-finite endpoint"
        )));
    }
    Ok(endpoints)
}

/// Distance between two points. Plain `sqrt` rather than `hypot`: coordinates are in mm,
/// far from overflow, and `hypot` dominated the 2opt search time.
#[inline]
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// Total travel (mm, pen-up moves only) of printing the curves in `ordering` from `start`.
pub fn travel_mm(endpoints: &[[[f64; 2]; 2]], start: [f64; 2], ordering: &Ordering) -> f64 {
    let mut at = start;
    let mut total = 0.0;
    for &c in &ordering.order {
        let r = ordering.reversed[c] as usize;
        total += dist(at, endpoints[c][r]);
        at = endpoints[c][1 - r];
    }
    total
}

/// Greedy nearest-endpoint ordering of curves given by their endpoints.
pub fn greedy_ordering(endpoints: &[[[f64; 2]; 2]], start: [f64; 2]) -> Ordering {
    let n = endpoints.len();
    let mut grid = EndpointGrid::new(endpoints);
    let mut ordering = Ordering {
        order: Vec::with_capacity(n),
        reversed: vec![false; n],
    };
    let mut at = start;
    while let Some(e) = grid.nearest(at) {
        let (c, side) = (e / 2, e % 2);
        grid.remove_curve(c);
        ordering.order.push(c);
        ordering.reversed[c] = side == 1;
        at = endpoints[c][1 - side];
    }
    ordering
}

/// Uniform grid over the endpoints of a set of curves, for nearest-neighbour queries.
#[derive(Debug, Clone)]
pub struct EndpointGrid {
    points: Vec<[f64; 2]>,
    origin: [f64; 2],
    cell_mm: f64,
    columns: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
    cell_of: Vec<u32>,
    live: usize,
}

impl EndpointGrid {
    /// Indexes all `2 * endpoints.len()` endpoints, about two per cell.
    pub fn new(endpoints: &[[[f64; 2]; 2]]) -> Self {
        let points: Vec<[f64; 2]> = endpoints.iter().flatten().copied().collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if points.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let (w, h) = ((hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9));
        let target_cells = (points.len() / 2).max(1) as f64;
        let cell_mm = (w * h / target_cells).sqrt().max(w.max(h) / 4096.0);
        let columns = ((w / cell_mm).floor() as usize + 1).max(1);
        let rows = ((h / cell_mm).floor() as usize + 1).max(1);
        let mut grid = EndpointGrid {
            origin: lo,
            cell_mm,
            columns,
            rows,
            cells: vec![Vec::new(); columns * rows],
            cell_of: vec![0; points.len()],
            live: points.len(),
            points,
        };
        for e in 0..grid.points.len() {
            let (i, j) = grid.cell_coords(grid.points[e]);
            let cell = j * columns + i;
            grid.cells[cell].push(e as u32);
            grid.cell_of[e] = cell as u32;
        }
        grid
    }

    /// Number of endpoints still indexed.
    pub fn live_count(&self) -> usize {
        self.live
    }

    fn cell_coords(&self, p: [f64; 2]) -> (usize, usize) {
        let fx = ((p[0] - self.origin[0]) / self.cell_mm).floor();
        let fy = ((p[1] - self.origin[1]) / self.cell_mm).floor();
        let i = fx.clamp(0.0, (self.columns - 1) as f64) as usize;
        let j = fy.clamp(0.0, (self.rows - 1) as f64) as usize;
        (i, j)
    }

    /// Removes both endpoints of curve `c` from the index.
    pub fn remove_curve(&mut self, c: usize) {
        for e in [2 * c, 2 * c + 1] {
            let cell = &mut self.cells[self.cell_of[e] as usize];
            if let Some(k) = cell.iter().position(|&x| x as usize == e) {
                cell.swap_remove(k);
                self.live -= 1;
            }
        }
    }

    /// The indexed endpoint nearest to `p` (ties to the lowest id), if any is left.
    pub fn nearest(&self, p: [f64; 2]) -> Option<usize> {
        self.k_nearest(p, 1, usize::MAX).first().copied()
    }

    /// Up to `k` indexed endpoints nearest to `p`, nearest first, skipping the endpoints of
    /// curve `skip_curve` (pass `usize::MAX` to skip none).
    pub fn k_nearest(&self, p: [f64; 2], k: usize, skip_curve: usize) -> Vec<usize> {
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        if k == 0 || self.live == 0 {
            return Vec::new();
        }
        let (ci, cj) = self.cell_coords(p);
        let max_ring = self.columns.max(self.rows);
        for ring in 0..=max_ring {
            self.visit_ring(ci, cj, ring, |e| {
                if e / 2 == skip_curve {
                    return;
                }
                let d = dist(p, self.points[e]);
                if best.len() < k || (d, e) < best[best.len() - 1] {
                    let at = best.partition_point(|&x| x < (d, e));
                    best.insert(at, (d, e));
                    best.truncate(k);
                }
            });
            // Endpoints in later rings are at least `ring` cells away from `p`'s cell.
            if best.len() == k && best[k - 1].0 <= ring as f64 * self.cell_mm {
                break;
            }
        }
        best.into_iter().map(|(_, e)| e).collect()
    }

    /// Calls `f` on every endpoint in the cells at Chebyshev distance `ring` from `(ci, cj)`.
    fn visit_ring(&self, ci: usize, cj: usize, ring: usize, mut f: impl FnMut(usize)) {
        let (ci, cj, r) = (ci as i64, cj as i64, ring as i64);
        let (cols, rows) = (self.columns as i64, self.rows as i64);
        let mut visit_cell = |i: i64, j: i64| {
            if i >= 0 && j >= 0 && i < cols && j < rows {
                for &e in &self.cells[(j * cols + i) as usize] {
                    f(e as usize);
                }
            }
        };
        if r == 0 {
            visit_cell(ci, cj);
            return;
        }
        for i in (ci - r)..=(ci + r) {
            visit_cell(i, cj - r);
            visit_cell(i, cj + r);
        }
        for j in (cj - r + 1)..=(cj + r - 1) {
            visit_cell(ci - r, j);
            visit_cell(ci + r, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn grid_nearest_matches_brute_force() {
        let mut seed = 7;
        let endpoints: Vec<[[f64; 2]; 2]> = (0..300)
            .map(|_| {
                [
                    [100.0 * lcg(&mut seed), 30.0 * lcg(&mut seed)],
                    [100.0 * lcg(&mut seed), 30.0 * lcg(&mut seed)],
                ]
            })
            .collect();
        let mut grid = EndpointGrid::new(&endpoints);
        for c in (0..300).step_by(3) {
            grid.remove_curve(c);
        }
        for _ in 0..200 {
            // Queries also from outside the indexed box.
            let q = [140.0 * lcg(&mut seed) - 20.0, 70.0 * lcg(&mut seed) - 20.0];
            let mut brute: Vec<(f64, usize)> = (0..600)
                .filter(|e| (e / 2) % 3 != 0 && e / 2 != 5)
                .map(|e| (dist(q, endpoints[e / 2][e % 2]), e))
                .collect();
            brute.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let want: Vec<usize> = brute.iter().take(6).map(|x| x.1).collect();
            assert_eq!(grid.k_nearest(q, 6, 5), want);
        }
    }

    #[test]
    fn greedy_enters_each_curve_at_its_nearest_endpoint() {
        // Three horizontal segments stacked; starting at the left, greedy serpentines.
        let endpoints = vec![
            [[0.0, 2.0], [10.0, 2.0]],
            [[0.0, 0.0], [10.0, 0.0]],
            [[0.0, 1.0], [10.0, 1.0]],
        ];
        let ordering = greedy_ordering(&endpoints, [-1.0, 0.0]);
        assert_eq!(ordering.order, vec![1, 2, 0]);
        assert_eq!(ordering.reversed, vec![false, false, true]);
        assert!((travel_mm(&endpoints, [-1.0, 0.0], &ordering) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn options_and_non_finite_points_are_refused() {
        let offsets = [0, 2];
        let points = [[0.0, 0.0], [f64::NAN, 1.0]];
        let request = OrderingRequest {
            offsets: &offsets,
            points: &points,
            start: [0.0, 0.0],
            options: "",
            seed: 0,
        };
        assert!(order(&request)
            .unwrap_err()
            .to_string()
            .contains("non-finite"));
        let points = [[0.0, 0.0], [1.0, 1.0]];
        let request = OrderingRequest {
            points: &points,
            options: "k=3",
            ..request
        };
        assert!(order(&request)
            .unwrap_err()
            .to_string()
            .contains("unknown option"));
    }
}
