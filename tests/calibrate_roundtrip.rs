//! Calibration round trip (issue 9, item 3; METHOD.md "Calibration"): a material fitted
//! from synthetic bar measurements, simulated as a free 80 × 20 mm ribbon with its paths
//! along its length, must give back the measured length and width ratios and curvature.

use nalgebra::{Matrix3, Vector2, Vector3};
use shrink_morph::calibrate::fit::curvature_from_chord;
use shrink_morph::calibrate::{fit_material, Measurements, Sample};
use shrink_morph::mesh::shapes::rectangle;
use shrink_morph::mesh::Topology;
use shrink_morph::simulate::{perturbed_flat_start, solve_equilibrium, NewtonOptions, ShellModel};
use std::path::Path;

const LENGTH_MM: f64 = 80.0;
const WIDTH_MM: f64 = 20.0;

fn sample(length_after: f64, width_after: f64, thickness_after: f64) -> Sample {
    Sample {
        length_before_mm: LENGTH_MM,
        length_after_mm: length_after,
        width_before_mm: WIDTH_MM,
        width_after_mm: width_after,
        thickness_before_mm: 0.8,
        thickness_after_mm: thickness_after,
        curvature_per_mm: None,
        chord_mm: None,
        sagitta_mm: None,
    }
}

/// Chord and sagitta of an arc of length `arc_mm` and curvature `kappa`.
fn chord_and_sagitta(arc_mm: f64, kappa: f64) -> (f64, f64) {
    let (r, half_angle) = (1.0 / kappa, 0.5 * arc_mm * kappa);
    (2.0 * r * half_angle.sin(), r * (1.0 - half_angle.cos()))
}

/// Curvature of the circle best fitting `points` (which lie near a plane): the points are
/// projected onto their best plane (PCA), then an algebraic circle fit
/// x² + y² + D x + E y + F = 0 is solved by least squares.
fn fitted_circle_curvature(points: &[Vector3<f64>]) -> f64 {
    let n = points.len() as f64;
    let centre = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - centre;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (u, v) = (
        eig.eigenvectors.column(order[0]).into_owned(),
        eig.eigenvectors.column(order[1]).into_owned(),
    );
    let planar_residual = eig.eigenvalues[order[2]].abs().sqrt();
    assert!(
        planar_residual < 1e-3,
        "centre line not planar: {planar_residual}"
    );
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in points {
        let d = p - centre;
        let (x, y) = (d.dot(&u), d.dot(&v));
        let row = Vector3::new(x, y, 1.0);
        ata += row * row.transpose();
        atb += row * -(x * x + y * y);
    }
    let c = ata.lu().solve(&atb).expect("circle fit is well posed");
    let radius = (0.25 * (c[0] * c[0] + c[1] * c[1]) - c[2]).sqrt();
    1.0 / radius
}

/// Position of a lattice row (vertices sorted by plate x) at plate abscissa `x`, by linear
/// interpolation between its neighbouring vertices.
fn row_at(row: &[usize], plate: &[Vector2<f64>], pos: &[Vector3<f64>], x: f64) -> Vector3<f64> {
    let k = row
        .windows(2)
        .position(|w| plate[w[0]].x <= x && x <= plate[w[1]].x)
        .expect("x inside the row");
    let (a, b) = (row[k], row[k + 1]);
    let t = (x - plate[a].x) / (plate[b].x - plate[a].x);
    pos[a] * (1.0 - t) + pos[b] * t
}

#[test]
fn a_fitted_material_gives_back_the_measured_ribbon() {
    // Three bars around λ1 = 0.58, λ2 = 1.08, λ3 = 1.52, κ = 0.032/mm; the last one's
    // curvature given as chord and sagitta, as measured on a real bar.
    let mut samples = vec![
        sample(46.0, 21.5, 1.200),
        sample(46.4, 21.6, 1.216),
        sample(46.8, 21.7, 1.232),
    ];
    samples[0].curvature_per_mm = Some(0.031);
    samples[1].curvature_per_mm = Some(0.032);
    let (chord, sagitta) = chord_and_sagitta(46.8, 0.033);
    samples[2].chord_mm = Some(chord);
    samples[2].sagitta_mm = Some(sagitta);
    let measured_length_ratio = samples
        .iter()
        .map(|s| s.length_after_mm / s.length_before_mm)
        .sum::<f64>()
        / 3.0;
    let measured_width_ratio = samples
        .iter()
        .map(|s| s.width_after_mm / s.width_before_mm)
        .sum::<f64>()
        / 3.0;
    let measured_kappa = (0.031 + 0.032 + curvature_from_chord(chord, sagitta)) / 3.0;
    assert!((measured_kappa - 0.032).abs() < 1e-9);
    let measurements = Measurements {
        printed_thickness_mm: 0.8,
        name: Some("Round trip".into()),
        base_material: None,
        samples,
    };
    let fitted = fit_material(&measurements, Path::new("synthetic.toml")).unwrap();
    assert!(fitted.warnings.is_empty(), "{:?}", fitted.warnings);
    let material = fitted.material;

    // The free ribbon: an 80 × 20 mm plate, paths along its length in every layer.
    let mesh = rectangle(LENGTH_MM, WIDTH_MM, 40).unwrap();
    let plate: Vec<Vector2<f64>> = mesh.positions.iter().map(|p| p.xy()).collect();
    let faces = mesh.faces.clone();
    assert!((800..1400).contains(&faces.len()), "{} faces", faces.len());
    let topology = Topology::build(plate.len(), &faces).unwrap();
    let theta1 = vec![0.0; faces.len()];
    let theta2 = vec![0.0; plate.len()];
    let model = ShellModel::new(&plate, &faces, &topology, &theta1, &material).unwrap();
    let start = perturbed_flat_start(&model);
    let eq = solve_equilibrium(&model, &theta2, &start, &NewtonOptions::default()).unwrap();
    assert!(eq.converged, "decrement {}", eq.decrement);
    let x = &eq.positions;

    // Lattice rows of the plate, each sorted along x.
    let mut rows: Vec<(f64, Vec<usize>)> = Vec::new();
    for (i, p) in plate.iter().enumerate() {
        match rows.iter_mut().find(|(y, _)| (y - p.y).abs() < 1e-9) {
            Some((_, row)) => row.push(i),
            None => rows.push((p.y, vec![i])),
        }
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, row) in &mut rows {
        row.sort_by(|&a, &b| plate[a].x.total_cmp(&plate[b].x));
    }
    let centre_row = &rows
        .iter()
        .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
        .unwrap()
        .1;

    // Length: the arc length of the centre row over its plate length.
    let arc: f64 = centre_row
        .windows(2)
        .map(|w| (x[w[1]] - x[w[0]]).norm())
        .sum();
    let span = plate[*centre_row.last().unwrap()].x - plate[centre_row[0]].x;
    let length_ratio = arc / span;
    // Width: distance between the two long edges, across the ribbon, at three stations.
    let (bottom, top) = (&rows[0].1, &rows[rows.len() - 1].1);
    let plate_width = rows[rows.len() - 1].0 - rows[0].0;
    let width_ratio = [-20.0, 0.0, 20.0]
        .iter()
        .map(|&s| (row_at(top, &plate, x, s) - row_at(bottom, &plate, x, s)).norm())
        .sum::<f64>()
        / (3.0 * plate_width);
    // Curvature: a circle fitted to the centre row, and chord and sagitta of the same row.
    let centre_points: Vec<Vector3<f64>> = centre_row.iter().map(|&v| x[v]).collect();
    let kappa_circle = fitted_circle_curvature(&centre_points);
    let (a, b) = (centre_points[0], *centre_points.last().unwrap());
    let chord_dir = (b - a).normalize();
    let sagitta = centre_points
        .iter()
        .map(|p| ((p - a) - chord_dir * (p - a).dot(&chord_dir)).norm())
        .fold(0.0, f64::max);
    let kappa_chord = curvature_from_chord((b - a).norm(), sagitta);

    eprintln!(
        "{} faces, {} Newton iterations: length ratio {length_ratio:.5} (measured \
         {measured_length_ratio:.5}), width ratio {width_ratio:.5} (measured \
         {measured_width_ratio:.5}), curvature circle {kappa_circle:.6} chord {kappa_chord:.6} \
         (measured {measured_kappa:.6})",
        faces.len(),
        eq.iterations
    );
    for (what, got, want) in [
        ("length ratio", length_ratio, measured_length_ratio),
        ("width ratio", width_ratio, measured_width_ratio),
        ("curvature (circle fit)", kappa_circle, measured_kappa),
        ("curvature (chord and sagitta)", kappa_chord, measured_kappa),
    ] {
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "{what}: simulated {got}, measured {want} ({:+.2} %)",
            100.0 * (got / want - 1.0)
        );
    }
}
