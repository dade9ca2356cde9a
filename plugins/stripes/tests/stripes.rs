//! End-to-end tests of the stripes plugin on synthetic plates: the curves must meet the
//! issue's quality targets (alignment, spacing, overlap, coverage, nothing outside) for
//! regular, singular and layered fields, and bad input must give errors, not panics.

use std::f64::consts::FRAC_PI_2;

use shrink_morph_stripes::synthetic::{annulus, disc, rectangle, Plate};
use shrink_morph_stripes::{
    layer_angle, layer_quality, polyline_length, stripe_curves, stripe_layers, AngleField, Quality,
    StripeOptions, StripeRequest, StripeResult, StripeSolver,
};

const SPACING: f64 = 0.4;

fn request<'a>(
    vertices: &'a [[f64; 2]],
    faces: &'a [[usize; 3]],
    field: AngleField<'a>,
) -> StripeRequest<'a> {
    StripeRequest {
        vertices,
        faces,
        field,
        spacing_mm: SPACING,
        warm_start: None,
        options: StripeOptions::default(),
    }
}

/// Stripes for one field on `plate` with default options, and their quality.
fn solve_and_measure(plate: &Plate, field: AngleField<'_>) -> (StripeResult, Quality) {
    let result = stripe_curves(&request(&plate.vertices, &plate.faces, field)).unwrap();
    let quality = layer_quality(
        &plate.vertices,
        &plate.faces,
        field,
        &result.curves,
        SPACING,
    )
    .unwrap();
    (result, quality)
}

#[test]
fn uniform_field_gives_straight_lines_at_the_spacing() {
    let plate = rectangle(30.0, 20.0, 2.0);
    let theta = 0.5f64;
    let field = vec![theta; plate.vertices.len()];
    let (result, q) = solve_and_measure(&plate, AngleField::PerVertex(&field));
    assert_eq!(result.stats.zero_faces, 0);
    // Every curve is a straight chord along θ: RDP leaves only its two ends.
    for c in &result.curves {
        assert_eq!(c.len(), 2, "curve with {} points", c.len());
        let angle = (c[1][1] - c[0][1]).atan2(c[1][0] - c[0][0]);
        assert!(shrink_morph_stripes::line_angle_difference(angle, theta).abs() < 1e-6);
    }
    // Offsets across the field are multiples of the spacing.
    let normal = [-theta.sin(), theta.cos()];
    let offsets: Vec<f64> = result
        .curves
        .iter()
        .map(|c| c[0][0] * normal[0] + c[0][1] * normal[1])
        .collect();
    let base = offsets[0];
    for o in &offsets {
        let k = (o - base) / SPACING;
        assert!(
            (k - k.round()).abs() < 1e-6,
            "offset {o} not on the lattice"
        );
    }
    assert!(q.meets_targets(), "{}", q.summary());
    // The plate is covered: total length ≈ area / spacing.
    assert!((q.total_length_mm - 600.0 / SPACING).abs() < 0.02 * 600.0 / SPACING);
}

#[test]
fn concentric_field_with_central_singularity_meets_targets() {
    let plate = disc(15.0, 2.0);
    let field: Vec<f64> = plate
        .vertices
        .iter()
        .map(|p| p[1].atan2(p[0]) + FRAC_PI_2)
        .collect();
    let (result, q) = solve_and_measure(&plate, AngleField::PerVertex(&field));
    assert!(q.meets_targets(), "{}", q.summary());
    // Most curves are closed circles around the centre.
    let closed = result
        .curves
        .iter()
        .filter(|c| c.len() > 2 && c.first() == c.last())
        .count();
    assert!(
        closed * 10 >= result.curves.len() * 8,
        "{closed} of {}",
        result.curves.len()
    );
}

#[test]
fn plate_with_a_hole_and_per_face_field() {
    let plate = annulus(6.0, 16.0, 2.0);
    let face_field: Vec<f64> = plate
        .faces
        .iter()
        .map(|f| {
            let c = f.iter().fold([0.0, 0.0], |acc, &v| {
                [
                    acc[0] + plate.vertices[v][0] / 3.0,
                    acc[1] + plate.vertices[v][1] / 3.0,
                ]
            });
            0.3 * (c[0] / 8.0).sin() + 0.1 * c[1] / 16.0
        })
        .collect();
    let (result, q) = solve_and_measure(&plate, AngleField::PerFace(&face_field));
    assert!(q.meets_targets(), "{}", q.summary());
    // Nothing crosses the hole (a 19-gon inscribed in the 6 mm circle).
    let inner_polygon_radius = 6.0 * (std::f64::consts::PI / 19.0).cos();
    for c in &result.curves {
        for p in c {
            assert!(
                p[0].hypot(p[1]) > inner_polygon_radius - 1e-6,
                "point {p:?} in the hole"
            );
        }
    }
}

#[test]
fn layered_field_meets_targets_on_every_layer_and_warm_starts() {
    let plate = rectangle(30.0, 18.0, 2.0);
    let layers = 4;
    let fields: Vec<Vec<f64>> = (1..=layers)
        .map(|k| {
            plate
                .vertices
                .iter()
                .map(|p| {
                    let theta1 = 0.3 * (p[0] / 10.0).sin() + 0.2 * p[1] / 18.0;
                    let theta2 = 0.5 * (p[0].hypot(p[1]) / 12.0).cos();
                    layer_angle(theta1, theta2, k, layers)
                })
                .collect()
        })
        .collect();
    let views: Vec<AngleField> = fields.iter().map(|f| AngleField::PerVertex(f)).collect();
    let results = stripe_layers(
        &plate.vertices,
        &plate.faces,
        &views,
        SPACING,
        StripeOptions::default(),
    )
    .unwrap();
    assert_eq!(results.len(), layers);
    assert!(!results[0].stats.warm_started);
    for (k, (result, field)) in results.iter().zip(&views).enumerate() {
        assert_eq!(result.stats.warm_started, k > 0);
        let q = layer_quality(
            &plate.vertices,
            &plate.faces,
            *field,
            &result.curves,
            SPACING,
        )
        .unwrap();
        assert!(q.meets_targets(), "layer {}: {}", k + 1, q.summary());
    }
    // Consecutive layers differ (the field turns through the thickness).
    let first = polyline_length(&results[0].curves[0]);
    let last = polyline_length(&results[layers - 1].curves[0]);
    assert!((first - last).abs() > 1e-6);

    // The per-layer API accepts the previous solution as a warm start when it fits.
    let mut single = request(&plate.vertices, &plate.faces, views[1]);
    single.warm_start = Some(&results[0].solution);
    let warm = stripe_curves(&single).unwrap();
    assert_eq!(
        warm.stats.warm_started,
        warm.stats.refined_vertices * 2 == results[0].solution.len()
    );
    // A warm start of the wrong size is ignored, not an error.
    single.warm_start = Some(&[1.0, 0.0]);
    assert!(!stripe_curves(&single).unwrap().stats.warm_started);
}

#[test]
fn coarse_triangles_hold_several_stripes() {
    // With the default resolution, the refined plate has edges up to 4 spacings, so a
    // triangle holds several stripes: far fewer triangles than the reference's
    // edge-below-spacing rule would need.
    let plate = disc(10.0, 2.0);
    let field = vec![0.2; plate.vertices.len()];
    let solver = StripeSolver::new(
        &plate.vertices,
        &plate.faces,
        SPACING,
        &[AngleField::PerVertex(&field)],
        StripeOptions::default(),
    )
    .unwrap();
    let (v, f) = solver.refined_plate();
    let area = std::f64::consts::PI * 100.0;
    let reference_faces = area / (SPACING * SPACING * 3f64.sqrt() / 4.0);
    assert!(
        (f.len() as f64) < 0.25 * reference_faces,
        "{} faces",
        f.len()
    );
    let longest = f
        .iter()
        .flat_map(|t| (0..3).map(move |k| [t[k], t[(k + 1) % 3]]))
        .map(|[a, b]| (v[a][0] - v[b][0]).hypot(v[a][1] - v[b][1]))
        .fold(0.0, f64::max);
    assert!(longest <= StripeOptions::default().max_edge_spacings * SPACING + 1e-9);
}

#[test]
fn bad_input_is_an_error() {
    let plate = rectangle(4.0, 3.0, 1.0);
    let field = vec![0.0; plate.vertices.len()];
    let ok = request(&plate.vertices, &plate.faces, AngleField::PerVertex(&field));
    assert!(stripe_curves(&ok).is_ok());

    let mut bad = ok.clone();
    bad.spacing_mm = -1.0;
    assert!(stripe_curves(&bad).is_err());

    let short = vec![0.0; 3];
    let bad = request(&plate.vertices, &plate.faces, AngleField::PerVertex(&short));
    assert!(stripe_curves(&bad)
        .unwrap_err()
        .to_string()
        .contains("vertex angles"));

    let nan = vec![f64::NAN; plate.vertices.len()];
    let bad = request(&plate.vertices, &plate.faces, AngleField::PerVertex(&nan));
    assert!(stripe_curves(&bad).is_err());

    let faces = vec![[0, 1, 1]];
    let bad = request(&plate.vertices, &faces, AngleField::PerVertex(&field));
    assert!(stripe_curves(&bad).is_err());

    let faces = vec![[0, 1, 1000]];
    let bad = request(&plate.vertices, &faces, AngleField::PerVertex(&field));
    assert!(stripe_curves(&bad).is_err());

    let mut bad = ok.clone();
    bad.options.max_edge_spacings = 0.0;
    assert!(stripe_curves(&bad).is_err());

    for energy_tolerance in [-1e-5, f64::NAN] {
        let mut bad = ok.clone();
        bad.options.energy_tolerance = energy_tolerance;
        assert!(stripe_curves(&bad)
            .unwrap_err()
            .to_string()
            .contains("tolerances"));
    }

    // A vertex that no face uses is harmless.
    let mut vertices = plate.vertices.clone();
    vertices.push([100.0, 100.0]);
    let field = vec![0.0; vertices.len()];
    let extra = request(&vertices, &plate.faces, AngleField::PerVertex(&field));
    assert!(!stripe_curves(&extra).unwrap().curves.is_empty());

    // Three faces on one edge.
    let vertices = vec![[0.0, 0.0], [1.0, 0.0], [0.5, 1.0], [0.5, -1.0], [1.5, 1.0]];
    let faces = vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]];
    let field = vec![0.0; 5];
    let bad = request(&vertices, &faces, AngleField::PerVertex(&field));
    assert!(stripe_curves(&bad).is_err());
}

/// The layers of a plate large enough for faer's parallel factorization to matter (a 100 mm
/// disc refined to over 40 000 vertices) are the same on one thread and on two.
#[test]
fn layers_side_by_side_do_not_depend_on_the_thread_count() {
    let plate = disc(50.0, 2.0);
    let fields: Vec<Vec<f64>> = (0..2)
        .map(|k| {
            plate
                .vertices
                .iter()
                .map(|p| 0.8 * (p[0] * p[1] / 2500.0).tanh() + 0.3 * f64::from(k))
                .collect()
        })
        .collect();
    let fields: Vec<AngleField> = fields.iter().map(|f| AngleField::PerVertex(f)).collect();
    let on_threads = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                shrink_morph_stripes::stripe_layers_from_scratch(
                    &plate.vertices,
                    &plate.faces,
                    &fields,
                    SPACING,
                    StripeOptions {
                        max_edge_spacings: 1.5,
                        ..StripeOptions::default()
                    },
                )
            })
            .unwrap()
    };
    let one = on_threads(1);
    assert!(one[0].stats.refined_vertices > 40_000, "{:?}", one[0].stats);
    let two = on_threads(2);
    for (a, b) in one.iter().zip(&two) {
        assert_eq!(a.curves, b.curves);
    }
}
