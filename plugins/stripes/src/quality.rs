//! Quality of one layer's toolpaths against the plate and its field (METHOD.md §6, the
//! targets of the stripes issue): alignment with the field, spacing between neighbouring
//! curves, coverage of the plate and points outside it.
//!
//! Exact definitions (all lengths in mm, `s` = spacing):
//! - *alignment*: curves are sampled every [`ALIGNMENT_STEP_MM`] along each segment; each
//!   sample weighs its length and measures the line angle between the segment and the
//!   field at the sample (vertex field: doubled angles interpolated in the triangle; face
//!   field: the face's angle; face plus vertex: the face's angle plus the vertex offsets
//!   interpolated linearly). Reported: weighted mean and weighted 95th percentile.
//! - *spacing*: samples every [`SPACING_STEP_MM`] of arc length, kept when more than
//!   [`SPACING_BOUNDARY_MM`] from the plate outline (holes included); for each, the distance
//!   to the nearest point of another curve, or of the same curve more than
//!   [`SAME_CURVE_ARC_FACTOR`]·s away along it (so a curve folding back on itself counts).
//!   Reported: the fraction within [0.75 s, 1.3 s] and the fraction below 0.5 s (overlap).
//! - *coverage*: points of a square lattice of step [`COVERAGE_STEP_MM`] that lie inside the
//!   plate at least [`COVERAGE_INSET_MM`] from its outline; the fraction of them within
//!   [`COVERAGE_RADIUS_MM`] of a curve.
//! - *points outside*: curve vertices farther than 1e-6 mm from every plate triangle.

use rayon::prelude::*;

use crate::field::{line_angle_difference, vertex_angles, AngleField};
use crate::isolines::point_segment_distance;
use crate::mesh::{validate_plate, PlateMesh};
use crate::spatial::{segment_box, BucketGrid};
use crate::StripeError;

/// Alignment samples are this far apart along a segment.
pub const ALIGNMENT_STEP_MM: f64 = 0.1;
/// Spacing samples are this far apart along a curve.
pub const SPACING_STEP_MM: f64 = 0.1;
/// Spacing samples closer than this to the outline are not counted.
pub const SPACING_BOUNDARY_MM: f64 = 1.0;
/// Parts of the same curve count as a neighbour beyond this many spacings of arc length.
pub const SAME_CURVE_ARC_FACTOR: f64 = 3.0;
/// Lattice step of the coverage points (deliberately not a divisor of 0.4 mm so the lattice
/// does not alias with regularly spaced stripes).
pub const COVERAGE_STEP_MM: f64 = 0.0917;
/// Coverage points must be at least this far inside the outline.
pub const COVERAGE_INSET_MM: f64 = 0.5;
/// A coverage point is covered when a curve passes within this distance.
pub const COVERAGE_RADIUS_MM: f64 = 0.3;

/// Quality measures of one layer; see the module documentation for the definitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Quality {
    /// Length-weighted mean angle between curves and field, degrees.
    pub alignment_mean_deg: f64,
    /// Length-weighted 95th percentile of that angle, degrees.
    pub alignment_p95_deg: f64,
    /// Number of spacing samples (those more than 1 mm from the outline).
    pub spacing_samples: usize,
    /// Fraction of spacing samples whose nearest neighbour is at 0.75–1.3 × spacing.
    pub spacing_in_range_fraction: f64,
    /// Fraction of spacing samples whose nearest neighbour is closer than 0.5 × spacing.
    pub overlap_fraction: f64,
    /// Number of coverage lattice points.
    pub coverage_samples: usize,
    /// Fraction of coverage points within 0.3 mm of a curve.
    pub coverage_fraction: f64,
    /// Curve vertices outside the plate.
    pub points_outside: usize,
    /// Number of curves.
    pub curve_count: usize,
    /// Total curve length, mm.
    pub total_length_mm: f64,
}

impl Quality {
    /// True when every target of the issue holds: alignment mean ≤ 2°, p95 ≤ 6°, spacing in
    /// range ≥ 97 %, overlaps ≤ 1 %, coverage ≥ 98 %, nothing outside.
    pub fn meets_targets(&self) -> bool {
        self.alignment_mean_deg <= 2.0
            && self.alignment_p95_deg <= 6.0
            && self.spacing_in_range_fraction >= 0.97
            && self.overlap_fraction <= 0.01
            && self.coverage_fraction >= 0.98
            && self.points_outside == 0
    }

    /// One line: `align 0.42/1.10° spacing 99.1% overlap 0.2% coverage 99.6% outside 0`.
    pub fn summary(&self) -> String {
        format!(
            "align {:.2}/{:.2}° spacing {:.1}% overlap {:.2}% coverage {:.2}% outside {} ({} curves, {:.0} mm)",
            self.alignment_mean_deg,
            self.alignment_p95_deg,
            100.0 * self.spacing_in_range_fraction,
            100.0 * self.overlap_fraction,
            100.0 * self.coverage_fraction,
            self.points_outside,
            self.curve_count,
            self.total_length_mm
        )
    }
}

/// The plate prepared for queries: triangles and outline edges in bucket grids.
struct PlateIndex<'a> {
    vertices: &'a [[f64; 2]],
    faces: &'a [[usize; 3]],
    face_grid: BucketGrid,
    outline: Vec<[[f64; 2]; 2]>,
    outline_grid: BucketGrid,
}

impl<'a> PlateIndex<'a> {
    fn new(vertices: &'a [[f64; 2]], faces: &'a [[usize; 3]]) -> Result<Self, StripeError> {
        let mesh = PlateMesh::new(vertices.to_vec(), faces.to_vec())?;
        let boxes: Vec<[f64; 4]> = faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| vertices[v]);
                [
                    a[0].min(b[0]).min(c[0]),
                    a[1].min(b[1]).min(c[1]),
                    a[0].max(b[0]).max(c[0]),
                    a[1].max(b[1]).max(c[1]),
                ]
            })
            .collect();
        let mean_edge = (0..mesh.edges.len())
            .map(|e| mesh.edge_length(e))
            .sum::<f64>()
            / mesh.edges.len().max(1) as f64;
        let face_grid = BucketGrid::new(&boxes, 2.0 * mean_edge);
        let outline: Vec<[[f64; 2]; 2]> = (0..mesh.edges.len())
            .filter(|&e| mesh.is_boundary_edge(e))
            .map(|e| mesh.edges[e].map(|v| vertices[v]))
            .collect();
        let outline_boxes: Vec<[f64; 4]> =
            outline.iter().map(|s| segment_box(s[0], s[1])).collect();
        let outline_grid = BucketGrid::new(&outline_boxes, 1.0);
        Ok(PlateIndex {
            vertices,
            faces,
            face_grid,
            outline,
            outline_grid,
        })
    }

    /// The face holding `p` (within `tolerance_mm`) and barycentric coordinates in it.
    fn locate(&self, p: [f64; 2], tolerance_mm: f64) -> Option<(usize, [f64; 3])> {
        let mut best: Option<(usize, [f64; 3], f64)> = None;
        self.face_grid.for_each_near(p, tolerance_mm, |f| {
            let [a, b, c] = self.faces[f].map(|v| self.vertices[v]);
            let det = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            let l1 = ((p[0] - a[0]) * (c[1] - a[1]) - (p[1] - a[1]) * (c[0] - a[0])) / det;
            let l2 = ((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])) / det;
            let bary = [1.0 - l1 - l2, l1, l2];
            let outside = if bary.iter().all(|&l| l >= 0.0) {
                0.0
            } else {
                point_segment_distance(p, a, b)
                    .min(point_segment_distance(p, b, c))
                    .min(point_segment_distance(p, c, a))
            };
            if outside <= tolerance_mm && best.is_none_or(|(_, _, d)| outside < d) {
                best = Some((f, bary.map(|l| l.clamp(0.0, 1.0)), outside));
            }
        });
        best.map(|(f, bary, _)| (f, bary))
    }

    /// Distance to the outline, or `limit` when it is farther than `limit`.
    fn outline_distance(&self, p: [f64; 2], limit: f64) -> f64 {
        let mut nearest = limit;
        self.outline_grid.for_each_near(p, limit, |i| {
            let [a, b] = self.outline[i];
            nearest = nearest.min(point_segment_distance(p, a, b));
        });
        nearest
    }
}

/// One curve segment with its place along its curve.
struct CurveSegment {
    a: [f64; 2],
    b: [f64; 2],
    curve: usize,
    arc_start_mm: f64,
    arc_end_mm: f64,
}

/// Measures one layer's `curves` against the plate (`vertices`, `faces`) and its `field`
/// for stripes `spacing_mm` apart. Errors on an invalid plate or field.
pub fn layer_quality(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    field: AngleField<'_>,
    curves: &[Vec<[f64; 2]>],
    spacing_mm: f64,
) -> Result<Quality, StripeError> {
    validate_plate(vertices, faces)?;
    if !(spacing_mm.is_finite() && spacing_mm > 0.0) {
        return Err(StripeError::QualitySpacing(spacing_mm));
    }
    let vertex_field = vertex_angles(vertices, faces, field)?;
    let plate = PlateIndex::new(vertices, faces)?;
    let field_at = |face: usize, bary: [f64; 3]| field.at(faces, &vertex_field, face, bary);
    let layer = LayerCurves::new(curves, spacing_mm);

    let points_outside = curves
        .par_iter()
        .map(|c| {
            c.iter()
                .filter(|&&p| plate.locate(p, 1e-6).is_none())
                .count()
        })
        .sum();
    let (alignment_mean_deg, alignment_p95_deg) = alignment(&plate, &layer.segments, &field_at);
    let spacing = spacing_classes(&plate, &layer, spacing_mm);
    let spacing_samples = spacing.len();
    let fraction = |class: SpacingClass| {
        if spacing_samples == 0 {
            0.0
        } else {
            spacing.iter().filter(|&&c| c == class).count() as f64 / spacing_samples as f64
        }
    };
    let (coverage_samples, covered) = coverage(&plate, &layer);

    Ok(Quality {
        alignment_mean_deg,
        alignment_p95_deg,
        spacing_samples,
        spacing_in_range_fraction: fraction(SpacingClass::InRange),
        overlap_fraction: fraction(SpacingClass::Overlap),
        coverage_samples,
        coverage_fraction: if coverage_samples == 0 {
            0.0
        } else {
            covered as f64 / coverage_samples as f64
        },
        points_outside,
        curve_count: curves.len(),
        total_length_mm: layer.curve_lengths.iter().sum(),
    })
}

/// A layer's curves cut into segments, with their lengths and a grid for proximity queries.
struct LayerCurves<'a> {
    curves: &'a [Vec<[f64; 2]>],
    segments: Vec<CurveSegment>,
    /// Arc length of each curve, mm.
    curve_lengths: Vec<f64>,
    /// The segments' bounding boxes, bucketed by the spacing.
    grid: BucketGrid,
}

impl<'a> LayerCurves<'a> {
    fn new(curves: &'a [Vec<[f64; 2]>], spacing_mm: f64) -> Self {
        let mut segments = Vec::new();
        let mut curve_lengths = Vec::with_capacity(curves.len());
        for (curve, points) in curves.iter().enumerate() {
            let mut arc = 0.0;
            for w in points.windows(2) {
                let length = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
                segments.push(CurveSegment {
                    a: w[0],
                    b: w[1],
                    curve,
                    arc_start_mm: arc,
                    arc_end_mm: arc + length,
                });
                arc += length;
            }
            curve_lengths.push(arc);
        }
        let boxes: Vec<[f64; 4]> = segments.iter().map(|s| segment_box(s.a, s.b)).collect();
        let grid = BucketGrid::new(&boxes, spacing_mm);
        LayerCurves {
            curves,
            segments,
            curve_lengths,
            grid,
        }
    }
}

/// Length-weighted mean and 95th percentile (degrees) of the angle between the segments
/// and the field (`field_at(face, barycentric)`), sampled every [`ALIGNMENT_STEP_MM`].
fn alignment(
    plate: &PlateIndex<'_>,
    segments: &[CurveSegment],
    field_at: &(impl Fn(usize, [f64; 3]) -> f64 + Sync),
) -> (f64, f64) {
    // (angle, weight) samples.
    let mut samples: Vec<(f64, f64)> = segments
        .par_iter()
        .flat_map_iter(|s| {
            let (dx, dy) = (s.b[0] - s.a[0], s.b[1] - s.a[1]);
            let length = dx.hypot(dy);
            let pieces = (length / ALIGNMENT_STEP_MM).ceil().max(1.0) as usize;
            let direction = dy.atan2(dx);
            (0..pieces).filter_map(move |i| {
                if length == 0.0 {
                    return None;
                }
                let t = (i as f64 + 0.5) / pieces as f64;
                let p = [s.a[0] + t * dx, s.a[1] + t * dy];
                let (face, bary) = plate.locate(p, 1e-6)?;
                let angle = line_angle_difference(direction, field_at(face, bary)).abs();
                Some((angle.to_degrees(), length / pieces as f64))
            })
        })
        .collect();
    let weight_total: f64 = samples.iter().map(|a| a.1).sum();
    let mean_deg = if weight_total > 0.0 {
        samples.iter().map(|(a, w)| a * w).sum::<f64>() / weight_total
    } else {
        0.0
    };
    samples.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut accumulated = 0.0;
    let mut p95_deg = samples.last().map_or(0.0, |a| a.0);
    for (angle, w) in &samples {
        accumulated += w;
        if accumulated >= 0.95 * weight_total {
            p95_deg = *angle;
            break;
        }
    }
    (mean_deg, p95_deg)
}

/// How far a spacing sample's nearest neighbouring curve is, in spacings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SpacingClass {
    /// Closer than 0.5.
    Overlap,
    /// From 0.5 to 0.75.
    Short,
    /// From 0.75 to 1.3.
    InRange,
    /// Beyond 1.3 (or none found).
    Far,
}

/// The class of every spacing sample (see the module docs) of the layer's curves.
fn spacing_classes(
    plate: &PlateIndex<'_>,
    layer: &LayerCurves<'_>,
    spacing_mm: f64,
) -> Vec<SpacingClass> {
    layer
        .curves
        .par_iter()
        .enumerate()
        .flat_map_iter(|(curve, points)| {
            let closed = points.len() > 2 && points.first() == points.last();
            along_curve(points, SPACING_STEP_MM)
                .into_iter()
                .filter_map(move |(p, arc)| {
                    if plate.outline_distance(p, SPACING_BOUNDARY_MM) < SPACING_BOUNDARY_MM {
                        return None;
                    }
                    let ratio =
                        nearest_neighbour(layer, spacing_mm, curve, closed, p, arc) / spacing_mm;
                    Some(if ratio < 0.5 {
                        SpacingClass::Overlap
                    } else if ratio < 0.75 {
                        SpacingClass::Short
                    } else if ratio <= 1.3 {
                        SpacingClass::InRange
                    } else {
                        SpacingClass::Far
                    })
                })
        })
        .collect()
}

/// Distance from `p`, at arc length `arc` on `curve` (`closed` when it is a loop), to the
/// nearest segment of another curve or of the same curve more than
/// [`SAME_CURVE_ARC_FACTOR`] spacings away along it; infinite when none is within
/// 1.3 spacings.
fn nearest_neighbour(
    layer: &LayerCurves<'_>,
    spacing_mm: f64,
    curve: usize,
    closed: bool,
    p: [f64; 2],
    arc: f64,
) -> f64 {
    let search = 1.3 * spacing_mm * 1.001;
    let same_curve_gap = SAME_CURVE_ARC_FACTOR * spacing_mm;
    let curve_length = layer.curve_lengths[curve];
    let mut nearest = f64::INFINITY;
    layer.grid.for_each_near(p, search, |i| {
        let s = &layer.segments[i];
        if s.curve == curve {
            let mut gap = if arc < s.arc_start_mm {
                s.arc_start_mm - arc
            } else if arc > s.arc_end_mm {
                arc - s.arc_end_mm
            } else {
                0.0
            };
            if closed {
                gap = gap.min(curve_length - gap);
            }
            if gap <= same_curve_gap {
                return;
            }
        }
        nearest = nearest.min(point_segment_distance(p, s.a, s.b));
    });
    nearest
}

/// Coverage lattice points inside the plate (see the module docs) and how many of them a
/// curve passes within [`COVERAGE_RADIUS_MM`] of.
fn coverage(plate: &PlateIndex<'_>, layer: &LayerCurves<'_>) -> (usize, usize) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in plate.vertices {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let columns = ((hi[0] - lo[0]) / COVERAGE_STEP_MM).floor() as usize + 1;
    let rows = ((hi[1] - lo[1]) / COVERAGE_STEP_MM).floor() as usize + 1;
    (0..rows)
        .into_par_iter()
        .map(|r| {
            let mut counted = (0usize, 0usize);
            for c in 0..columns {
                let p = [
                    lo[0] + (c as f64 + 0.5) * COVERAGE_STEP_MM,
                    lo[1] + (r as f64 + 0.5) * COVERAGE_STEP_MM,
                ];
                if plate.locate(p, 0.0).is_none()
                    || plate.outline_distance(p, COVERAGE_INSET_MM) < COVERAGE_INSET_MM
                {
                    continue;
                }
                counted.0 += 1;
                let mut hit = false;
                layer.grid.for_each_near(p, COVERAGE_RADIUS_MM, |i| {
                    if !hit {
                        let s = &layer.segments[i];
                        hit = point_segment_distance(p, s.a, s.b) <= COVERAGE_RADIUS_MM;
                    }
                });
                counted.1 += usize::from(hit);
            }
            counted
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// Points every `step_mm` of arc length along a polyline (from half a step in), with their
/// arc length.
fn along_curve(points: &[[f64; 2]], step_mm: f64) -> Vec<([f64; 2], f64)> {
    let mut out = Vec::new();
    let mut arc = 0.0;
    let mut next = 0.5 * step_mm;
    for w in points.windows(2) {
        let length = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        while next <= arc + length && length > 0.0 {
            let t = (next - arc) / length;
            out.push((
                [
                    w[0][0] + t * (w[1][0] - w[0][0]),
                    w[0][1] + t * (w[1][1] - w[0][1]),
                ],
                next,
            ));
            next += step_mm;
        }
        arc += length;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rectangle(width: f64, height: f64, n: usize) -> (Vec<[f64; 2]>, Vec<[usize; 3]>) {
        let plate = crate::synthetic::grid(n, n, width / n as f64, height / n as f64);
        (plate.vertices, plate.faces)
    }

    fn horizontal_lines(width: f64, height: f64, spacing: f64, tilt: f64) -> Vec<Vec<[f64; 2]>> {
        let mut curves = Vec::new();
        let mut y = 0.5 * spacing;
        while y < height {
            let dy = tilt * width;
            if y + dy < height {
                curves.push(vec![[0.0, y], [width, y + dy]]);
            }
            y += spacing;
        }
        curves
    }

    #[test]
    fn perfect_parallel_lines_meet_every_target() {
        let (v, f) = rectangle(20.0, 10.0, 10);
        let field = vec![0.0; v.len()];
        let curves = horizontal_lines(20.0, 10.0, 0.4, 0.0);
        let q = layer_quality(&v, &f, AngleField::PerVertex(&field), &curves, 0.4).unwrap();
        assert!(q.alignment_mean_deg < 1e-9 && q.alignment_p95_deg < 1e-9);
        assert!(q.spacing_in_range_fraction > 0.999, "{}", q.summary());
        assert_eq!(q.overlap_fraction, 0.0);
        assert!(q.coverage_fraction > 0.999, "{}", q.summary());
        assert_eq!(q.points_outside, 0);
        assert!(q.meets_targets());
        assert!((q.total_length_mm - 20.0 * curves.len() as f64).abs() < 1e-9);
    }

    #[test]
    fn each_measure_detects_its_defect() {
        let (v, f) = rectangle(20.0, 10.0, 10);
        let spacing = 0.4;
        // Misaligned: field at 5°, lines horizontal.
        let tilted = vec![5f64.to_radians(); v.len()];
        let curves = horizontal_lines(20.0, 10.0, spacing, 0.0);
        let q = layer_quality(&v, &f, AngleField::PerVertex(&tilted), &curves, spacing).unwrap();
        assert!((q.alignment_mean_deg - 5.0).abs() < 1e-9);
        assert!((q.alignment_p95_deg - 5.0).abs() < 1e-9);
        // Per-face field gives the same.
        let tilted_faces = vec![5f64.to_radians(); f.len()];
        let qf =
            layer_quality(&v, &f, AngleField::PerFace(&tilted_faces), &curves, spacing).unwrap();
        assert!((qf.alignment_mean_deg - 5.0).abs() < 1e-9);
        // Face 2° plus vertex offsets of 3° gives the same; offsets growing with x (0 at the
        // left, 10° at the right) average 5° with a 95th percentile near 9.5°.
        let two = vec![2f64.to_radians(); f.len()];
        let three = vec![3f64.to_radians(); v.len()];
        let mixed = AngleField::FacePlusVertex {
            face: &two,
            vertex: &three,
        };
        let qm = layer_quality(&v, &f, mixed, &curves, spacing).unwrap();
        assert!((qm.alignment_mean_deg - 5.0).abs() < 1e-9);
        let zero = vec![0.0; f.len()];
        let ramp: Vec<f64> = v.iter().map(|p| (p[0] / 2.0).to_radians()).collect();
        let ramped = AngleField::FacePlusVertex {
            face: &zero,
            vertex: &ramp,
        };
        let qr = layer_quality(&v, &f, ramped, &curves, spacing).unwrap();
        assert!(
            (qr.alignment_mean_deg - 5.0).abs() < 0.01,
            "{}",
            qr.alignment_mean_deg
        );
        assert!(
            (qr.alignment_p95_deg - 9.5).abs() < 0.05,
            "{}",
            qr.alignment_p95_deg
        );

        // Too sparse: lines 0.8 apart leave gaps (coverage) and fail spacing.
        let field = vec![0.0; v.len()];
        let sparse = horizontal_lines(20.0, 10.0, 0.8, 0.0);
        let q = layer_quality(&v, &f, AngleField::PerVertex(&field), &sparse, spacing).unwrap();
        assert!(q.spacing_in_range_fraction < 0.01);
        assert!(q.coverage_fraction < 0.9 && q.coverage_fraction > 0.6);

        // Doubled lines overlap.
        let mut doubled = horizontal_lines(20.0, 10.0, spacing, 0.0);
        let copies: Vec<Vec<[f64; 2]>> = doubled
            .iter()
            .map(|c| c.iter().map(|p| [p[0], p[1] + 0.05]).collect())
            .collect();
        doubled.extend(copies);
        let q = layer_quality(&v, &f, AngleField::PerVertex(&field), &doubled, spacing).unwrap();
        assert!(q.overlap_fraction > 0.99);
        assert!(!q.meets_targets());

        // A point outside the plate is counted.
        let outside = vec![vec![[1.0, 1.0], [1.0, -0.5]]];
        let q = layer_quality(&v, &f, AngleField::PerVertex(&field), &outside, spacing).unwrap();
        assert_eq!(q.points_outside, 1);
    }

    #[test]
    fn a_curve_folding_back_counts_as_its_own_neighbour() {
        let (v, f) = rectangle(20.0, 10.0, 10);
        let field = vec![0.0; v.len()];
        // A hairpin: two horizontal legs 0.4 apart joined at the right.
        let hairpin = vec![vec![[1.0, 5.0], [18.0, 5.0], [18.0, 5.4], [1.0, 5.4]]];
        let q = layer_quality(&v, &f, AngleField::PerVertex(&field), &hairpin, 0.4).unwrap();
        assert!(q.spacing_in_range_fraction > 0.9, "{}", q.summary());
    }

    #[test]
    fn rejects_bad_input() {
        let (v, f) = rectangle(2.0, 1.0, 2);
        assert!(layer_quality(&v, &f, AngleField::PerVertex(&[0.0]), &[], 0.4).is_err());
        let field = vec![0.0; v.len()];
        assert!(layer_quality(&v, &f, AngleField::PerVertex(&field), &[], 0.0).is_err());
        let bad_faces = vec![[0, 1, 99]];
        assert!(layer_quality(&v, &bad_faces, AngleField::PerVertex(&field), &[], 0.4).is_err());
    }
}
