//! Plane geometry of the G-code stage: bounding boxes, the convex hull of a plate and its
//! rounded offsets, which make the skirt loops around the plate (METHOD.md §8).

/// Axis-aligned bounding box in mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingBox {
    /// Lowest x and y.
    pub min: [f64; 2],
    /// Highest x and y.
    pub max: [f64; 2],
}

impl BoundingBox {
    /// The box of `points`, `None` when there are none.
    pub fn of_points<'a>(points: impl IntoIterator<Item = &'a [f64; 2]>) -> Option<Self> {
        let mut bbox: Option<BoundingBox> = None;
        for p in points {
            bbox = Some(match bbox {
                None => BoundingBox { min: *p, max: *p },
                Some(b) => BoundingBox {
                    min: [b.min[0].min(p[0]), b.min[1].min(p[1])],
                    max: [b.max[0].max(p[0]), b.max[1].max(p[1])],
                },
            });
        }
        bbox
    }

    /// Width and depth (mm).
    pub fn size(&self) -> [f64; 2] {
        [self.max[0] - self.min[0], self.max[1] - self.min[1]]
    }

    /// Centre point.
    pub fn center(&self) -> [f64; 2] {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
        ]
    }
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull of `points`, counter-clockwise, without collinear vertices (monotone chain).
/// One point gives one vertex; collinear points give the two extremes.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut sorted: Vec<[f64; 2]> = points.to_vec();
    sorted.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    sorted.dedup();
    if sorted.len() <= 2 {
        return sorted;
    }
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * sorted.len());
    // Lower chain left to right, then upper chain right to left.
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(sorted.iter())
        } else {
            Box::new(sorted.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        // The last point of each chain starts the other one.
        hull.pop();
    }
    hull
}

/// The closed curve at distance `distance_mm` outside a convex counter-clockwise polygon
/// (as [`convex_hull`] returns): its edges pushed out, joined by circular arcs at the
/// vertices, so every point is exactly `distance_mm` from the polygon. Arc pieces span at
/// most 10°. The result is closed (first point repeated at the end).
pub fn offset_convex(hull: &[[f64; 2]], distance_mm: f64) -> Vec<[f64; 2]> {
    let max_step = std::f64::consts::PI / 18.0;
    let mut out: Vec<[f64; 2]> = Vec::new();
    let mut push = |p: [f64; 2]| {
        if out
            .last()
            .is_none_or(|q: &[f64; 2]| (q[0] - p[0]).hypot(q[1] - p[1]) > 1e-9)
        {
            out.push(p);
        }
    };
    let n = hull.len();
    let arc = |center: [f64; 2], from: f64, sweep: f64, push: &mut dyn FnMut([f64; 2])| {
        let pieces = (sweep / max_step).ceil().max(1.0) as usize;
        for k in 0..=pieces {
            let angle = from + sweep * (k as f64) / (pieces as f64);
            push([
                center[0] + distance_mm * angle.cos(),
                center[1] + distance_mm * angle.sin(),
            ]);
        }
    };
    match n {
        0 => return out,
        1 => arc(hull[0], 0.0, 2.0 * std::f64::consts::PI, &mut push),
        _ => {
            // Outward normal angle of the edge i → i+1 of a counter-clockwise polygon.
            let normal_angle = |i: usize| {
                let (a, b) = (hull[i], hull[(i + 1) % n]);
                (-(b[0] - a[0])).atan2(b[1] - a[1])
            };
            for (i, &vertex) in hull.iter().enumerate() {
                let from = normal_angle((i + n - 1) % n);
                let to = normal_angle(i);
                let sweep = (to - from).rem_euclid(2.0 * std::f64::consts::PI);
                arc(vertex, from, sweep, &mut push);
            }
        }
    }
    if let Some(&first) = out.first() {
        out.push(first);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_drops_interior_and_collinear_points() {
        let points = [
            [0.0, 0.0],
            [2.0, 0.0],
            [1.0, 0.0],
            [2.0, 2.0],
            [1.0, 1.0],
            [0.0, 2.0],
            [0.0, 1.0],
        ];
        let hull = convex_hull(&points);
        assert_eq!(hull, vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]);
    }

    #[test]
    fn offset_is_at_the_distance_and_closed() {
        let hull = convex_hull(&[[0.0, 0.0], [20.0, 0.0], [20.0, 10.0], [0.0, 10.0]]);
        let loop_ = offset_convex(&hull, 3.0);
        assert_eq!(loop_.first(), loop_.last());
        let bbox = BoundingBox::of_points(&loop_).unwrap();
        assert!((bbox.min[0] + 3.0).abs() < 1e-9 && (bbox.max[0] - 23.0).abs() < 1e-9);
        assert!((bbox.min[1] + 3.0).abs() < 1e-9 && (bbox.max[1] - 13.0).abs() < 1e-9);
        // Every offset point is 3 mm from the rectangle.
        for p in &loop_ {
            let dx = (0.0 - p[0]).max(p[0] - 20.0).max(0.0);
            let dy = (0.0 - p[1]).max(p[1] - 10.0).max(0.0);
            assert!((dx.hypot(dy) - 3.0).abs() < 1e-9, "{p:?}");
        }
        // Counter-clockwise: positive signed area, close to the rounded rectangle's.
        let area: f64 = loop_
            .windows(2)
            .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
            .sum::<f64>()
            / 2.0;
        let exact = 20.0 * 10.0 + 2.0 * 3.0 * (20.0 + 10.0) + std::f64::consts::PI * 9.0;
        assert!(area > 0.0 && (area - exact).abs() < 0.01 * exact, "{area}");
    }

    #[test]
    fn degenerate_hulls_give_a_circle_or_a_stadium() {
        let circle = offset_convex(&convex_hull(&[[1.0, 1.0]]), 2.0);
        assert!(circle.len() > 30);
        for p in &circle {
            assert!(((p[0] - 1.0).hypot(p[1] - 1.0) - 2.0).abs() < 1e-9);
        }
        let stadium = offset_convex(&convex_hull(&[[0.0, 0.0], [5.0, 0.0], [2.0, 0.0]]), 1.0);
        let bbox = BoundingBox::of_points(&stadium).unwrap();
        assert!((bbox.size()[0] - 7.0).abs() < 1e-9 && (bbox.size()[1] - 2.0).abs() < 1e-9);
    }
}
