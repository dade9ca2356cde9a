//! Uniform bucket grid over boxes in the plate plane, for the quality measures of
//! METHOD.md §6 (nearest curve, distance to the outline, which triangle holds a point).

/// Items (by index) bucketed by the grid cells their bounding boxes overlap.
pub(crate) struct BucketGrid {
    origin: [f64; 2],
    cell_mm: f64,
    columns: usize,
    rows: usize,
    cell_start: Vec<usize>,
    items: Vec<usize>,
}

impl BucketGrid {
    /// Buckets boxes `[min_x, min_y, max_x, max_y]` into cells of `cell_mm`.
    pub fn new(boxes: &[[f64; 4]], cell_mm: f64) -> Self {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for b in boxes {
            lo = [lo[0].min(b[0]), lo[1].min(b[1])];
            hi = [hi[0].max(b[2]), hi[1].max(b[3])];
        }
        if boxes.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        // Keep the cell count bounded whatever the caller's sizes.
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-9);
        let cell_mm = cell_mm.max(extent / 4096.0);
        let columns = ((hi[0] - lo[0]) / cell_mm).floor() as usize + 1;
        let rows = ((hi[1] - lo[1]) / cell_mm).floor() as usize + 1;
        let mut grid = BucketGrid {
            origin: lo,
            cell_mm,
            columns,
            rows,
            cell_start: vec![0; columns * rows + 1],
            items: Vec::new(),
        };
        for b in boxes {
            let (c0, r0, c1, r1) = grid.cell_range(b);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    grid.cell_start[r * columns + c + 1] += 1;
                }
            }
        }
        for i in 0..columns * rows {
            grid.cell_start[i + 1] += grid.cell_start[i];
        }
        let mut fill = grid.cell_start.clone();
        grid.items = vec![0; grid.cell_start[columns * rows]];
        for (index, b) in boxes.iter().enumerate() {
            let (c0, r0, c1, r1) = grid.cell_range(b);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let cell = r * columns + c;
                    grid.items[fill[cell]] = index;
                    fill[cell] += 1;
                }
            }
        }
        grid
    }

    fn cell_of(&self, x: f64, axis: usize, count: usize) -> usize {
        let v = ((x - self.origin[axis]) / self.cell_mm).floor();
        if v <= 0.0 {
            0
        } else {
            (v as usize).min(count - 1)
        }
    }

    fn cell_range(&self, b: &[f64; 4]) -> (usize, usize, usize, usize) {
        (
            self.cell_of(b[0], 0, self.columns),
            self.cell_of(b[1], 1, self.rows),
            self.cell_of(b[2], 0, self.columns),
            self.cell_of(b[3], 1, self.rows),
        )
    }

    /// Calls `visit` for every item whose box may intersect the square of half-size `radius`
    /// around `p` (items can repeat when their box spans several cells).
    pub fn for_each_near(&self, p: [f64; 2], radius: f64, mut visit: impl FnMut(usize)) {
        let b = [p[0] - radius, p[1] - radius, p[0] + radius, p[1] + radius];
        if b[2] < self.origin[0]
            || b[3] < self.origin[1]
            || b[0] > self.origin[0] + self.cell_mm * self.columns as f64
            || b[1] > self.origin[1] + self.cell_mm * self.rows as f64
        {
            return;
        }
        let (c0, r0, c1, r1) = self.cell_range(&b);
        for r in r0..=r1 {
            for c in c0..=c1 {
                let cell = r * self.columns + c;
                for &item in &self.items[self.cell_start[cell]..self.cell_start[cell + 1]] {
                    visit(item);
                }
            }
        }
    }
}

/// Bounding box of a segment.
pub(crate) fn segment_box(a: [f64; 2], b: [f64; 2]) -> [f64; 4] {
    [
        a[0].min(b[0]),
        a[1].min(b[1]),
        a[0].max(b[0]),
        a[1].max(b[1]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_every_box_within_radius() {
        let boxes: Vec<[f64; 4]> = (0..200)
            .map(|i| {
                let x = (i * 37 % 101) as f64 * 0.5;
                let y = (i * 53 % 97) as f64 * 0.3;
                [x, y, x + 0.2, y + 0.1]
            })
            .collect();
        let grid = BucketGrid::new(&boxes, 1.0);
        let p = [20.0, 12.0];
        let radius = 2.5;
        let mut found = vec![false; boxes.len()];
        grid.for_each_near(p, radius, |i| found[i] = true);
        for (i, b) in boxes.iter().enumerate() {
            let overlaps = b[0] <= p[0] + radius
                && b[2] >= p[0] - radius
                && b[1] <= p[1] + radius
                && b[3] >= p[1] - radius;
            if overlaps {
                assert!(found[i], "box {i} missed");
            }
        }
        assert!(found.iter().filter(|&&f| f).count() < boxes.len());
    }
}
